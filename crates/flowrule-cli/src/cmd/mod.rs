//! One module per subcommand; each exposes `Args` (clap) and `run`.
pub mod bench;
pub mod export;
pub mod fit;
pub mod run;
pub mod simulate;
pub mod study;
pub mod validate;
