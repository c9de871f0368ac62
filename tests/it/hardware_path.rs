//! The hardware path end to end, as a user with a rig runs it (DESIGN.md §4, issue 12): `gonio
//! sim --link` stands in for the USB bus adapter, the controller opens that pseudo-terminal as a
//! serial port, the camera is a `command` camera (`tests/camera/sim_camera.py`, which asks the
//! simulator's camera socket for a frame and writes 12-bit data right-aligned in a 16-bit PNG),
//! and an automated operator swaps the white reference and the sample — at a terminal for
//! `gonio calibrate` (a pty as its stdin, Enter when asked), through `continue` for a daemon job.
//! None of the in-process simulator's privileges is used: the controller only has the port, the
//! program and the operator. Truth: the mounted material evaluated at each sample's measured
//! angles, judged with the calibration's total σ, as the in-process end-to-end test does.

use std::io::{BufRead, BufReader, Write};
use std::os::fd::FromRawFd;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use gonio::config::{CameraBackend, RigConfig};
use gonio::daemon::JobState;
use gonio::measure::Calibration;
use gonio::plan::{GridSpec, Planner, StrategySpec};
use gonio::store::RunStore;
use gonio_brdf::{Brdf, Material};

use crate::daemon_support::{wait_job_within, Daemon};
use crate::sim_process::SimProcess;

/// Rig seconds per real second in `gonio sim` (motion and exposures). The controller on a serial
/// port cannot know the simulator runs fast (it sleeps through each move on the wall clock, as on
/// hardware), so the test's rig also has quick axes: see [`hardware_config`].
const TIME_SCALE: &str = "5";
/// How long one CLI step (calibrate, capture) may take: well above the ~1 min it needs loaded.
const PATIENCE: Duration = Duration::from_secs(600);
const MATERIAL: &str = "red-plastic";

/// The rig of the test: the default rig with a 5 mm patch (capture_e2e.rs says why), its bus
/// on `port` and a command camera reading `socket`, full scale `max_dn`. Its axes are five times
/// quicker than the default's (profile velocity and acceleration; settle ⅕): a run of a few dozen
/// poses then takes seconds of wall time, with every move still slept through and polled.
fn hardware_config(port: &Path, socket: &Path, max_dn: u16) -> RigConfig {
    hardware_rig(RigConfig::default_rig(), port, socket, max_dn)
}

/// [`hardware_config`] of another rig (`base`: e.g. the four-axis default).
fn hardware_rig(base: RigConfig, port: &Path, socket: &Path, max_dn: u16) -> RigConfig {
    let mut c = base;
    c.sample.size_mm = 5.0;
    for axis in &mut c.axes {
        axis.profile_velocity_deg_s *= 5.0;
        axis.profile_accel_deg_s2 *= 25.0;
        axis.settle_ms /= 5.0;
    }
    c.bus.port = port.display().to_string();
    c.camera.backend = CameraBackend::Command;
    let program = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/camera/sim_camera.py");
    c.camera.command = Some(format!(
        "python3 {} --socket {} --exposure-us {{exposure_us}} --out {{out}}",
        program.display(),
        socket.display()
    ));
    c.camera.device.max_dn = max_dn;
    c
}

fn write_config(dir: &Path, name: &str, c: &RigConfig) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, toml::to_string(c).unwrap()).unwrap();
    path
}

/// `gonio sim` simulating the test's rig (its 5 mm patch), `red-plastic` mounted.
fn start_sim(dir: &Path) -> SimProcess {
    start_sim_of(dir, RigConfig::default_rig(), MATERIAL)
}

/// `gonio sim` simulating the test's version of `base` with `material` mounted.
fn start_sim_of(dir: &Path, base: RigConfig, material: &str) -> SimProcess {
    // The simulator reads the rig's geometry from the config; its port is the pty it makes.
    let spec = hardware_rig(base, Path::new("unused"), Path::new("unused"), 4095);
    let cfg = write_config(dir, "sim.toml", &spec);
    let cfg = cfg.display().to_string();
    SimProcess::start(&["--config", &cfg, "--material", material, "--time-scale", TIME_SCALE])
}

/// One request on the simulator's camera socket (what a person does by hand: swap what is on
/// the stage).
fn mount(socket: &Path, what: &str) {
    let mut s = std::os::unix::net::UnixStream::connect(socket).unwrap();
    writeln!(s, "{}", serde_json::json!({ "mount": what })).unwrap();
    let mut line = String::new();
    BufReader::new(&s).read_line(&mut line).unwrap();
    assert!(line.contains("\"ok\":true"), "mount {what}: {line}");
}

/// A pseudo-terminal: the child's stdin is its slave (so `gonio` sees an operator at a
/// terminal), the test types Enter on its master.
struct Tty {
    master: std::fs::File,
    slave: Option<std::fs::File>,
}

fn open_tty() -> Tty {
    let (mut master, mut slave) = (0, 0);
    // SAFETY: openpty writes two descriptors it opened; both are owned by the Files below.
    let r = unsafe {
        libc::openpty(
            &mut master,
            &mut slave,
            std::ptr::null_mut(),
            std::ptr::null(),
            std::ptr::null(),
        )
    };
    assert_eq!(r, 0, "openpty: {}", std::io::Error::last_os_error());
    // SAFETY: fresh descriptors from openpty, each wrapped exactly once.
    unsafe {
        Tty {
            master: std::fs::File::from_raw_fd(master),
            slave: Some(std::fs::File::from_raw_fd(slave)),
        }
    }
}

/// Runs `gonio ARGS` with a terminal for stdin and plays the operator: when it asks for the
/// white reference or the sample (`MATERIAL`), mounts it through the camera socket and presses
/// Enter. Returns (success, stdout, stderr, the steps it was asked for).
fn run_with_operator(args: &[&str], socket: &Path) -> (bool, String, String, Vec<String>) {
    run_with_operator_of(args, socket, MATERIAL)
}

/// [`run_with_operator`] with `sample` as the sample the operator puts back.
fn run_with_operator_of(
    args: &[&str],
    socket: &Path,
    sample: &str,
) -> (bool, String, String, Vec<String>) {
    let mut tty = open_tty();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(args)
        .stdin(Stdio::from(tty.slave.take().unwrap()))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let out = std::thread::spawn(move || std::io::read_to_string(stdout).unwrap_or_default());
    let mut err = String::new();
    let mut steps = Vec::new();
    let t0 = Instant::now();
    for line in BufReader::new(child.stderr.take().unwrap()).lines().map_while(Result::ok) {
        assert!(t0.elapsed() < PATIENCE, "gonio {args:?} took over {PATIENCE:?}:\n{err}");
        let step = if line.contains("place the white reference") {
            Some(gonio::measure::white::WHITE_PRESET)
        } else if line.contains("put the sample back") {
            Some(sample)
        } else {
            None
        };
        if let Some(what) = step {
            mount(socket, what);
            steps.push(what.to_string());
            tty.master.write_all(b"\n").unwrap();
        }
        err.push_str(&line);
        err.push('\n');
    }
    let ok = child.wait().unwrap().success();
    (ok, out.join().unwrap(), err, steps)
}

/// The in-plane plan of the test (θ steps 30°/15°), written where `gonio capture` reads it.
fn write_plan(dir: &Path, config: &RigConfig) -> (PathBuf, usize) {
    let spec = StrategySpec::Grid(GridSpec {
        theta_i_step_deg: 30.0,
        theta_o_step_deg: 15.0,
        phi_d_step_deg: 180.0,
        in_plane: true,
        theta_max_deg: Some(75.0),
        phi_i_step_deg: None,
    });
    let plan = Planner::new(config).plan(&spec).unwrap();
    let path = dir.join("plan.json");
    std::fs::write(&path, plan.to_json()).unwrap();
    (path, plan.poses.len())
}

/// Every sample of `run` against the truth at its measured angles: (share within 3 total σ,
/// median relative error, unflagged samples more than 1 % off).
fn judge(run: &Path) -> (f64, f64, usize) {
    let store = RunStore::open(run).unwrap();
    let calibration: Calibration = store.calibration().unwrap().expect("the run's calibration");
    let truth = Material::preset(MATERIAL).unwrap();
    let (mut within, mut n, mut rel, mut wrong_unflagged) = (0, 0, Vec::new(), 0);
    for s in store.samples().unwrap() {
        let f = truth.eval(s.measured.wi(), s.measured.wo());
        let sigma = calibration.total_std(s.brdf, s.std);
        let mut off = false;
        for c in 0..3 {
            n += 1;
            let z = (s.brdf[c] - f[c]) / sigma[c];
            within += usize::from(z.abs() <= 3.0);
            let r = ((s.brdf[c] - f[c]) / f[c]).abs();
            off |= r > 0.01;
            rel.push(r);
            if z.abs() > 3.0 {
                eprintln!(
                    "index {} ch {c}: {} ± {} against {} (z = {z:.1}, flags {})",
                    s.plan_index, s.brdf[c], sigma[c], f[c], s.flags
                );
            }
        }
        wrong_unflagged += usize::from(off && s.flags == 0);
    }
    rel.sort_by(f64::total_cmp);
    (within as f64 / n.max(1) as f64, rel[rel.len() / 2], wrong_unflagged)
}

#[test]
fn calibrate_at_a_terminal_then_capture_over_the_serial_port_matches_the_truth() {
    let dir = tempfile::tempdir().unwrap();
    let sim = start_sim(dir.path());
    let config = hardware_config(&sim.link, &sim.socket, 4095);
    let cfg = write_config(dir.path(), "rig.toml", &config);
    let (plan, poses) = write_plan(dir.path(), &config);
    assert!(poses >= 15, "plan too small: {poses}");
    let white = dir.path().join("white.json");
    let cfg_s = cfg.display().to_string();
    let white_s = white.display().to_string();

    // The white reference, asked for at the terminal and swapped through the socket.
    let (ok, out, err, steps) =
        run_with_operator(&["calibrate", "--config", &cfg_s, "--out", &white_s], &sim.socket);
    assert!(ok, "gonio calibrate failed:\n{out}\n{err}");
    assert_eq!(steps, [gonio::measure::white::WHITE_PRESET, MATERIAL], "{err}");

    // The capture with the stored calibration: no operator step, (almost) no retries.
    let run = dir.path().join("run.gonio");
    let output = Command::new(env!("CARGO_BIN_EXE_gonio"))
        .args(["capture", "--quiet", "--config", &cfg_s, "--calibration", &white_s, "--plan"])
        .arg(&plan)
        .arg("--out")
        .arg(&run)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&output.stdout);
    let err = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "gonio capture failed:\n{text}\n{err}");
    // A clean link makes no retries; a host loaded by a parallel build (the proof of issue 13:
    // load 13 on 2 cores) can hold one reply past the 100 ms serial slack, and the retry then
    // recovers it. More than a few would be a fault of the path, not of the host.
    let retries = text
        .lines()
        .find_map(|l| l.strip_prefix("bus:")?.trim().split(' ').next()?.parse::<u32>().ok())
        .unwrap_or_else(|| panic!("no bus line in the report:\n{text}"));
    assert!(retries <= 2, "{retries} bus retries on a clean link:\n{text}");

    let (within, median, wrong) = judge(&run);
    eprintln!(
        "hardware path: {poses} poses, {:.1} % within 3σ, median |error| {:.3} %, {wrong} \
         unflagged > 1 % off",
        100.0 * within,
        100.0 * median
    );
    assert!(within >= 0.99, "only {:.1} % within 3σ", 100.0 * within);
    assert!(median < 0.002, "median relative error {:.3} %", 100.0 * median);
    assert_eq!(wrong, 0);
}

#[test]
fn a_wrong_full_scale_is_flagged_or_refused_never_silently_wrong() {
    // 12-bit data described as 16-bit: the clipped white reference must not calibrate the run
    // silently (the 523 % error of the issue).
    let dir = tempfile::tempdir().unwrap();
    let sim = start_sim(dir.path());
    let config = hardware_config(&sim.link, &sim.socket, u16::MAX);
    let cfg = write_config(dir.path(), "rig.toml", &config);
    let (plan, _) = write_plan(dir.path(), &config);
    let run = dir.path().join("run.gonio");
    let cfg_s = cfg.display().to_string();
    let plan_s = plan.display().to_string();
    let run_s = run.display().to_string();
    let (ok, out, err, _) = run_with_operator(
        &["capture", "--quiet", "--config", &cfg_s, "--plan", &plan_s, "--out", &run_s],
        &sim.socket,
    );
    if ok {
        let (_, _, wrong) = judge(&run);
        assert_eq!(wrong, 0, "samples more than 1 % off and unflagged:\n{out}\n{err}");
    } else {
        let said = err.to_lowercase();
        assert!(
            said.contains("clip") || said.contains("saturat") || said.contains("nonlinear"),
            "refused, but not for the clipping: {err}"
        );
    }
}

#[test]
fn a_daemon_job_on_the_serial_port_waits_for_the_operator_and_completes_after_continue() {
    let dir = tempfile::tempdir().unwrap();
    let sim = start_sim(dir.path());
    let config = hardware_config(&sim.link, &sim.socket, 4095);
    let cfg = write_config(dir.path(), "rig.toml", &config);
    let cfg_s = cfg.display().to_string();
    let state = dir.path().join("state");
    // The daemon's own temp dir: where its command camera's session directory goes.
    let tmp = dir.path().join("tmp");
    std::fs::create_dir(&tmp).unwrap();
    let d = Daemon::start_cmd(&state, &["--config", &cfg_s], |cmd| {
        cmd.env("TMPDIR", &tmp);
    });
    let c = d.client();
    let job = crate::daemon_support::submit_strategy(
        &c,
        "hardware",
        crate::daemon_support::in_plane_grid(30.0, 75.0),
    );
    for (step, what) in
        [("mount_white_reference", gonio::measure::white::WHITE_PRESET), ("mount_sample", MATERIAL)]
    {
        let j = wait_job_within(&c, &job.id, step, PATIENCE, |j| {
            j.state.is_final()
                || (j.state == JobState::WaitingForOperator
                    && j.operator.as_ref().is_some_and(|o| o.step.as_str() == step))
        });
        assert_eq!(j.state, JobState::WaitingForOperator, "{j:?}\n{}", d.log_text());
        mount(&sim.socket, what);
        let out = Command::new(env!("CARGO_BIN_EXE_gonio"))
            .args(["continue", &job.id, "--daemon", &d.url, "--token-file"])
            .arg(state.join("token"))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let end = wait_job_within(&c, &job.id, "ended", PATIENCE, |j| j.state.is_final());
    assert_eq!(end.state, JobState::Completed, "{end:?}\n{}", d.log_text());
    let run = state.join("runs/hardware.gonio");
    let (within, median, wrong) = judge(&run);
    eprintln!(
        "daemon on the hardware path: {:.1} % within 3σ, median |error| {:.3} %",
        100.0 * within,
        100.0 * median
    );
    assert!(within >= 0.99, "only {:.1} % within 3σ", 100.0 * within);
    assert!(median < 0.002, "median relative error {:.3} %", 100.0 * median);
    assert_eq!(wrong, 0);
    // Stopped as a lab stops it (SIGTERM), the daemon leaves no camera session directory,
    // though its rig thread (which holds the camera) is never joined.
    let (status, _) = d.terminate();
    assert!(status.success(), "daemon exit status after SIGTERM: {status}");
    let left: Vec<_> = std::fs::read_dir(&tmp).unwrap().map(|e| e.unwrap().file_name()).collect();
    assert!(
        !left.iter().any(|n| n.to_string_lossy().starts_with("gonio-camera-")),
        "left in the daemon's TMPDIR: {left:?}"
    );
}

/// Issue 18 on the hardware path: a four-axis rig (the sample rotation stage on ID 4) over the
/// serial port with the command camera and an operator at a terminal, `brushed-aluminium`
/// mounted, a hand-made plan whose poses turn the stage (`aniso::streak_plan_csv_at`: the light
/// at 40°, φi every 45°, the camera at the mirror direction and around it). Truth: the
/// preset at each usable sample's measured angles in the sample frame, judged with σ_total;
/// then the anisotropic fit of the run against the preset's (m_x, m_y, τ).
#[test]
fn a_four_axis_rig_on_the_serial_port_measures_a_brushed_metal() {
    use gonio::fit::{FitModel, ModelChoice};
    use gonio::plan::ListSpec;
    const METAL: &str = "brushed-aluminium";
    let dir = tempfile::tempdir().unwrap();
    let sim = start_sim_of(dir.path(), RigConfig::default_rig_four_axes(), METAL);
    let config = hardware_rig(RigConfig::default_rig_four_axes(), &sim.link, &sim.socket, 4095);
    let cfg = write_config(dir.path(), "rig.toml", &config);
    let list = dir.path().join("streak.csv");
    std::fs::write(&list, crate::aniso::streak_plan_csv_at(&[40.0])).unwrap();
    let spec = StrategySpec::List(ListSpec { path: list.display().to_string(), isotropic: false });
    let plan = Planner::new(&config).plan(&spec).unwrap();
    assert_eq!(plan.poses.len(), 36, "every pose reachable: {:?}", plan.rejected);
    let plan_path = dir.path().join("plan.json");
    std::fs::write(&plan_path, plan.to_json()).unwrap();
    let run = dir.path().join("run.gonio");
    let (cfg_s, plan_s, run_s) =
        (cfg.display().to_string(), plan_path.display().to_string(), run.display().to_string());
    let (ok, out, err, steps) = run_with_operator_of(
        &["capture", "--quiet", "--config", &cfg_s, "--plan", &plan_s, "--out", &run_s],
        &sim.socket,
        METAL,
    );
    assert!(ok, "gonio capture failed:\n{out}\n{err}");
    assert_eq!(steps, [gonio::measure::white::WHITE_PRESET, METAL], "{err}");

    let store = RunStore::open(&run).unwrap();
    let samples = store.samples().unwrap();
    let truth = Material::preset(METAL).unwrap();
    let crate::aniso::Judged { median, share, phi_i, .. } = crate::aniso::judge(&samples, &truth);
    let usable = samples.iter().filter(|s| s.flags == 0).count();
    let fit = gonio::fit::fit_run(&store, ModelChoice::Fixed(FitModel::CookTorranceAniso)).unwrap();
    let p = &fit.report.params;
    let (mx, my, tau) = (p["roughness_x"].value, p["roughness_y"].value, p["tangent_deg"].value);
    eprintln!(
        "four-axis hardware path, {METAL}: {} samples ({usable} usable), median |rel. error| \
         {:.4} %, {:.2} % within 3σ_total; fit m = ({mx:.5}, {my:.5}) τ = {tau:.3}°",
        samples.len(),
        100.0 * median,
        100.0 * share,
    );
    assert!(phi_i.len() >= 4, "φi on the sample: {phi_i:?}");
    assert!(usable * 10 >= samples.len() * 9, "{usable} of {} usable", samples.len());
    assert!(median <= 0.002, "median relative error {median}");
    assert!(share >= 0.99, "{:.2} % within 3σ", 100.0 * share);
    assert!((mx / 0.05 - 1.0).abs() <= 0.02, "m_x {mx}");
    assert!((my / 0.35 - 1.0).abs() <= 0.02, "m_y {my}");
    assert!(tau.abs() <= 1.0, "τ {tau}°");
}
