//! `gonio eval`: Evaluate a material's BRDF. Thin: parses arguments and calls the library.
//! (Skeleton: not built yet.)

#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("`gonio eval` is not built yet")
}
