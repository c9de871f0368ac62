//! `gonio scan`: broadcast-Ping a bus at one or more baud rates and list every device (ID,
//! model, firmware) — the first thing to do with a new rig. Thin: the bus client does the work.
//! `--port sim` scans the built-in simulated rig.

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
        let mut total = 0;
        for &baud in &bauds {
            let port = SerialTransport::open(&args.port, baud)
                .with_context(|| format!("opening {} at {baud} baud", args.port))?;
            let timing = BusTiming {
                baud,
                adapter_latency: Duration::from_millis(args.latency_ms),
                ..BusTiming::default()
            };
            let mut bus = BusClient::new(port, timing);
            let found = bus
                .broadcast_ping()
                .await
                .with_context(|| format!("broadcast ping on {} at {baud} baud", args.port))?;
            total += found.len();
            print_devices(baud, &found);
        }
        if total == 0 {
            println!(
                "no devices answered: check power, wiring (A/B or TTL), the adapter and the baud rate"
            );
        }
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
