//! `gonio daemon`: Run the gonio daemon. Thin: parses arguments and calls the library.
//! (Skeleton: not built yet.)

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gonio daemon` is not built yet")
}
