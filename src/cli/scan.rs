//! `gonio scan`: broadcast-Ping a bus at one or more baud rates (one open port, its rate
//! changed) and list every device (ID, model, firmware) with the baud it answered at — the
//! first thing to do with a new rig. Exits 1 when nobody answered. Thin: the bus client does
//! the work. `--port sim` scans the built-in simulated rig.

use anyhow::Context;
use gonio::bus::{BusClient, BusTiming, PingInfo, SerialTransport};
use std::time::Duration;

/// Baud rates tried when none are given: the servos' factory default and gonio's usual rate.
pub const DEFAULT_BAUDS: [u32; 2] = [57_600, 1_000_000];

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Serial device of the bus adapter (e.g. /dev/ttyUSB0), or `sim` for the built-in
    /// simulated rig.
    #[arg(long)]
    pub port: String,
    /// Baud rates to try, in order (repeat the flag or separate with commas).
    /// Default: 57600 and 1000000.
    #[arg(long = "baud", value_delimiter = ',')]
    pub bauds: Vec<u32>,
    /// USB adapter latency in milliseconds (FTDI default 16; 1 when tuned).
    #[arg(long, default_value_t = 16)]
    pub latency_ms: u64,
}

fn print_devices(baud: u32, found: &[PingInfo]) {
    match found.len() {
        0 => println!("baud {baud}: no devices"),
        n => {
            println!("baud {baud}: {n} device{}", if n == 1 { "" } else { "s" });
            for p in found {
                println!("  {p}");
            }
        }
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let bauds = if args.bauds.is_empty() { DEFAULT_BAUDS.to_vec() } else { args.bauds.clone() };
    if let Some(b) = bauds.iter().find(|&&b| b == 0) {
        anyhow::bail!("--baud {b}: a baud rate must be positive");
    }
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .context("starting the async runtime")?;
    rt.block_on(async {
        if args.port == "sim" {
            return scan_sim().await;
        }
        println!("scanning {}", args.port);
        // One open port for every rate: reopening would race the previous handle's lock.
        let port = SerialTransport::open(&args.port, bauds[0])
            .with_context(|| format!("opening {} at {} baud", args.port, bauds[0]))?;
        for w in port.warnings() {
            eprintln!("warning: {w}");
        }
        let timing = BusTiming {
            baud: bauds[0],
            adapter_latency: Duration::from_millis(args.latency_ms),
            ..BusTiming::default()
        };
        let mut bus = BusClient::new(port, timing);
        let mut answered: Vec<(u32, PingInfo)> = Vec::new();
        for &baud in &bauds {
            bus.set_baud(baud).with_context(|| format!("setting {} to {baud} baud", args.port))?;
            let found = bus
                .broadcast_ping()
                .await
                .with_context(|| format!("broadcast ping on {} at {baud} baud", args.port))?;
            print_devices(baud, &found);
            answered.extend(found.into_iter().map(|p| (baud, p)));
        }
        if answered.is_empty() {
            anyhow::bail!(
                "no devices answered on {} at {}: check power, wiring (A/B or TTL), the adapter \
                 and the baud rate",
                args.port,
                bauds.iter().map(|b| format!("{b} baud")).collect::<Vec<_>>().join(", ")
            );
        }
        let list: Vec<String> =
            answered.iter().map(|(b, p)| format!("ID {} at {b} baud", p.id)).collect();
        println!("found {}: {}", answered.len(), list.join(", "));
        Ok(())
    })
}

/// Scans the built-in simulated rig (its bus runs at the rig spec's baud rate).
async fn scan_sim() -> anyhow::Result<()> {
    let spec = gonio_sim::RigSpec::default_rig();
    let baud = spec.baud;
    let sim = gonio_sim::SimRig::start(spec).context("starting the simulated rig")?;
    println!("scanning the built-in simulated rig (its bus runs at {baud} baud)");
    let timing = BusTiming { baud, adapter_latency: Duration::ZERO, ..BusTiming::default() };
    let mut bus = BusClient::new(sim.connect(), timing);
    let found = bus.broadcast_ping().await.context("broadcast ping on the simulated bus")?;
    print_devices(baud, &found);
    sim.shutdown();
    Ok(())
}
