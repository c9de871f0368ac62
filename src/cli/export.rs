//! `gonio export`: Export a run. Thin: parses arguments and calls the library.
//! (Skeleton: not built yet.)

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gonio export` is not built yet")
}
