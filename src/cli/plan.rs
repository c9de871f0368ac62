//! `gonio plan`: Make or show a sampling plan. Thin: parses arguments and calls the library.
//! (Skeleton: not built yet.)

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gonio plan` is not built yet")
}
