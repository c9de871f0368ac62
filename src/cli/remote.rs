//! The daemon client verbs — `gonio submit`, `jobs`, `watch`, `pause`, `resume`, `abort`,
//! `continue`, `estop` — over `gonio::client`. Thin: parses arguments, calls the API, prints; `watch` draws
//! an indicatif progress bar from the job's server-sent events.

use std::path::PathBuf;

use anyhow::{bail, Context};
use serde_json::Value;

use gonio::client::{Client, ControlVerb, DEFAULT_URL};
use gonio::daemon::{default_state_dir, JobRequest, JobState, JobView, TOKEN_FILE};

/// How to reach the daemon (every remote verb takes these).
#[derive(Debug, Clone, clap::Args)]
pub struct Conn {
    /// The daemon's URL.
    #[arg(long, default_value = DEFAULT_URL)]
    pub daemon: String,
    /// The daemon's token file [default: `token` in the default state directory:
    /// $GONIO_STATE, $XDG_STATE_HOME/gonio or ~/.local/state/gonio].
    #[arg(long)]
    pub token_file: Option<PathBuf>,
}

impl Conn {
    fn client(&self) -> anyhow::Result<Client> {
        let path = match &self.token_file {
            Some(p) => p.clone(),
            None => default_state_dir()
                .context("no default state directory ($GONIO_STATE, $XDG_STATE_HOME and $HOME are unset); pass --token-file")?
                .join(TOKEN_FILE),
        };
        Ok(Client::with_token_file(&self.daemon, &path)?)
    }
}

/// `gonio submit`: queue a capture job on the daemon.
#[derive(Debug, clap::Args)]
pub struct SubmitArgs {
    #[command(flatten)]
    pub conn: Conn,
    /// A plan document (`gonio plan … --out plan.json`, or a JSON list of poses).
    #[arg(long, required_unless_present = "strategy", conflicts_with = "strategy")]
    pub plan: Option<PathBuf>,
    /// A strategy the daemon plans for its rig, with its defaults (see `gonio plan --help`).
    #[arg(long, value_enum)]
    pub strategy: Option<super::plan::Strategy>,
    /// A strategy parameter as KEY=VALUE (VALUE is JSON, e.g. theta_i_step_deg=20,
    /// in_plane=true); repeatable. Keys are the plan file's strategy fields.
    #[arg(long = "param", value_name = "KEY=VALUE", requires = "strategy")]
    pub params: Vec<String>,
    /// Output name: the run is `<state>/runs/NAME.gonio` on the daemon's machine.
    #[arg(long)]
    pub name: String,
    /// Material label stored in the run [default: the name].
    #[arg(long)]
    pub label: Option<String>,
    /// A stored calibration (`gonio calibrate --out FILE`) for the job instead of measuring:
    /// the file is read here and sent (the daemon checks it against its rig).
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// Follow the job with a progress bar after submitting it (as `gonio watch`).
    #[arg(long)]
    pub watch: bool,
}

/// `gonio jobs`: list the daemon's jobs.
#[derive(Debug, clap::Args)]
pub struct JobsArgs {
    #[command(flatten)]
    pub conn: Conn,
    /// Print the JSON the daemon returns instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// A verb on one job (`watch`, `pause`, `resume`, `abort`).
#[derive(Debug, clap::Args)]
pub struct JobArgs {
    #[command(flatten)]
    pub conn: Conn,
    /// The job's id (see `gonio jobs`).
    pub id: String,
}

/// `gonio estop`: stop all motion now.
#[derive(Debug, clap::Args)]
pub struct EstopArgs {
    #[command(flatten)]
    pub conn: Conn,
}

/// The strategy spec for `--strategy` with `--param` overrides on its defaults.
fn strategy_spec(kind: super::plan::Strategy, params: &[String]) -> anyhow::Result<Value> {
    use super::plan::Strategy;
    use gonio::plan::{AdaptiveSpec, GridSpec, RusinkiewiczSpec, StrategySpec};
    let base = match kind {
        Strategy::Grid => StrategySpec::Grid(GridSpec::default()),
        Strategy::Rusinkiewicz => StrategySpec::Rusinkiewicz(RusinkiewiczSpec::default()),
        Strategy::Adaptive => StrategySpec::Adaptive(AdaptiveSpec::default()),
        Strategy::List => bail!(
            "the daemon does not read pose files on its machine; make a plan with \
             `gonio plan --strategy list --poses FILE --out plan.json` and submit --plan plan.json"
        ),
        Strategy::Rgl => bail!(
            "an rgl plan needs a fitted material: make it with `gonio plan --strategy rgl --fit \
             FIT --out plan.json` and submit --plan plan.json"
        ),
    };
    let mut spec = serde_json::to_value(base)?;
    for p in params {
        let (key, value) =
            p.split_once('=').with_context(|| format!("--param {p:?}: expected KEY=VALUE"))?;
        let value: Value =
            serde_json::from_str(value).unwrap_or_else(|_| Value::String(value.to_owned()));
        let obj = spec.as_object_mut().context("strategy spec is not an object")?; // ok: serialized struct
                                                                                   // Adaptive keeps its grid under `coarse`: route grid keys there.
        match obj.get_mut("coarse").and_then(Value::as_object_mut) {
            Some(coarse) if coarse.contains_key(key) => coarse.insert(key.to_owned(), value),
            _ => obj.insert(key.to_owned(), value),
        };
    }
    Ok(spec)
}

pub fn submit(args: SubmitArgs) -> anyhow::Result<()> {
    let client = args.conn.client()?;
    let (plan, strategy) = match (&args.plan, args.strategy) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            let v: Value = serde_json::from_str(&text)
                .with_context(|| format!("{} is not JSON", path.display()))?;
            (Some(v), None)
        }
        (None, Some(kind)) => (None, Some(strategy_spec(kind, &args.params)?)),
        (None, None) => bail!("give --plan FILE or --strategy S"),
    };
    let calibration = match &args.calibration {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("reading {}", path.display()))?;
            Some(
                serde_json::from_str(&text)
                    .with_context(|| format!("{} is not JSON", path.display()))?,
            )
        }
        None => None,
    };
    let req = JobRequest { name: args.name, label: args.label, plan, strategy, calibration };
    let job = client.submit(&req)?;
    println!(
        "job {} queued: {} ({} poses{})",
        job.id,
        job.name,
        job.total,
        job.estimate_rig_s.map(|s| format!(", about {s:.0} s of rig time")).unwrap_or_default()
    );
    if args.watch {
        watch_job(&client, &job.id)?;
    }
    Ok(())
}

pub fn jobs(args: JobsArgs) -> anyhow::Result<()> {
    let jobs = args.conn.client()?.jobs()?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&jobs)?);
        return Ok(());
    }
    println!("{:>5}  {:<11}  {:>11}  {:<24}  note", "id", "state", "done", "name");
    for j in &jobs {
        let note = match (&j.operator, &j.message, j.queue_position) {
            (Some(w), _, _) => {
                format!("operator: {}, then `gonio continue {}`", w.instruction, j.id)
            }
            (None, Some(m), _) => m.clone(),
            (None, None, Some(p)) => format!("queue position {}", p + 1),
            _ => String::new(),
        };
        println!(
            "{:>5}  {:<11}  {:>11}  {:<24}  {note}",
            j.id,
            j.state,
            format!("{}/{}", j.done, j.total),
            j.name
        );
    }
    if jobs.is_empty() {
        println!("(no jobs)");
    }
    Ok(())
}

/// Follows a job's events with a progress bar until it is final; errors unless it completed.
fn watch_job(client: &Client, id: &str) -> anyhow::Result<()> {
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} job {prefix} [{bar:40}] {pos}/{len} poses  {msg}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> "),
    );
    bar.set_prefix(id.to_owned());
    let mut last: Option<JobView> = None;
    for ev in client.events(id)? {
        let ev = ev?;
        let d = &ev.data;
        let num = |k: &str| d.get(k).and_then(Value::as_f64).unwrap_or(0.0);
        match ev.event.as_str() {
            "state" => {
                let job: JobView =
                    serde_json::from_value(d["job"].clone()).context("state event")?;
                bar.set_length(job.total as u64);
                bar.set_position(job.done as u64);
                bar.set_message(job.state.to_string());
                last = Some(job);
            }
            "started" | "progress" => {
                bar.set_length(num("total") as u64);
                bar.set_position(num("done") as u64);
                if ev.event == "progress" {
                    bar.set_message(format!(
                        "rig {:.1} s, eta {:.1} s",
                        num("rig_time_s"),
                        num("eta_rig_s")
                    ));
                }
            }
            "warning" => {
                bar.println(format!("warning: {}", d["message"].as_str().unwrap_or_default()))
            }
            "paused" => bar.set_message("paused"),
            "waiting_for_operator" => {
                bar.println(format!(
                    "operator: {} — then `gonio continue {id}`",
                    d["instruction"].as_str().unwrap_or_default()
                ));
                bar.set_message("waiting for the operator");
            }
            "finished" => bar.set_message(d["outcome"].as_str().unwrap_or_default().to_owned()),
            "lagged" => bar.println(format!("({} events skipped)", num("skipped"))),
            _ => {}
        }
    }
    bar.finish();
    let job = last.context("the event stream ended before the job's state was reported")?;
    if !job.state.is_final() {
        bar.abandon();
        bail!(
            "the daemon closed the event stream while job {id} was {} (daemon stopped?)",
            job.state
        );
    }
    let times = match (job.rig_time_s, job.wall_time_s) {
        (Some(r), Some(w)) => format!(", rig time {r:.1} s, wall time {w:.1} s"),
        _ => String::new(),
    };
    println!("job {} {}: {}/{} poses{times}", job.id, job.state, job.done, job.total);
    match job.state {
        JobState::Completed => Ok(()),
        s => {
            bail!("job {id} ended {s}{}", job.message.map(|m| format!(": {m}")).unwrap_or_default())
        }
    }
}

pub fn watch(args: JobArgs) -> anyhow::Result<()> {
    watch_job(&args.conn.client()?, &args.id)
}

fn control(args: JobArgs, verb: ControlVerb) -> anyhow::Result<()> {
    let job = args.conn.client()?.control(&args.id, verb)?;
    println!("job {}: {} requested (now {})", job.id, verb.as_str(), job.state);
    Ok(())
}

pub fn pause(args: JobArgs) -> anyhow::Result<()> {
    control(args, ControlVerb::Pause)
}

pub fn resume(args: JobArgs) -> anyhow::Result<()> {
    control(args, ControlVerb::Resume)
}

pub fn abort(args: JobArgs) -> anyhow::Result<()> {
    control(args, ControlVerb::Abort)
}

pub fn continue_job(args: JobArgs) -> anyhow::Result<()> {
    control(args, ControlVerb::Continue)
}

pub fn estop(args: EstopArgs) -> anyhow::Result<()> {
    let r = args.conn.client()?.estop()?;
    let job = r["stopped_job"].as_str().map(|j| format!("job {j} stopped; ")).unwrap_or_default();
    let held = r["held_jobs"].as_array().map_or(0, Vec::len);
    println!("e-stop: {job}{held} queued job(s) held; motion {}", motion_line(&r["motion"]));
    for a in r["motion"]["stopped"]["axes"].as_array().into_iter().flatten() {
        println!(
            "  {:<18} {:>9.3}°  goal {} present {} ticks{}",
            a["name"].as_str().unwrap_or("?"),
            a["position_deg"].as_f64().unwrap_or(f64::NAN),
            a["goal_ticks"],
            a["present_ticks"],
            if a["moving"] == true { "  STILL MOVING" } else { "" }
        );
    }
    if let Some(e) = r["motion"]["error"].as_str() {
        bail!("e-stop: {e}");
    }
    Ok(())
}

/// The e-stop answer's motion part in words: still (and how fast), still moving, or the error.
fn motion_line(m: &Value) -> String {
    let s = &m["stopped"];
    match (s["still"].as_bool(), m["error"].as_str()) {
        (Some(true), _) => match s["stop_ms"].as_f64() {
            Some(ms) => {
                format!("stopped: every axis still {ms:.1} ms (rig time) after the request")
            }
            None => "stopped: every axis still".to_owned(),
        },
        (Some(false), _) => "NOT confirmed still: an axis still moved at the last read".to_owned(),
        (None, Some(e)) => format!("error: {e}"),
        (None, None) => "unknown (no read-back in the answer)".to_owned(),
    }
}
