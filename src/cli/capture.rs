//! `gonio capture`: Capture a plan into a run file. Thin: parses arguments and calls the library.
//! (Skeleton: not built yet.)

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gonio capture` is not built yet")
}
