//! One module per subcommand; each exposes `Args` (clap) and `run`.
pub mod bench;
pub mod export;
pub mod fit;
pub mod run;
pub mod simulate;
pub mod study;
pub mod validate;

use anyhow::Context;
use clap::Parser;
use std::path::Path;

/// Parses one stage's command line, as the `flowrule` binary would, so that
/// `run` and `study` call the stages exactly as a user does.
#[derive(Parser)]
#[command(no_binary_name = true)]
struct Stage<A: clap::Args> {
    #[command(flatten)]
    args: A,
}

pub(crate) fn stage<A: clap::Args>(argv: &[&str]) -> anyhow::Result<A> {
    Ok(Stage::<A>::try_parse_from(argv)?.args)
}

pub(crate) fn path_str(p: &Path) -> anyhow::Result<&str> {
    p.to_str().with_context(|| format!("{} is not valid UTF-8", p.display()))
}
