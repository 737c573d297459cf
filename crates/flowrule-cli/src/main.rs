//! `flowrule`: the command line on top of the stages
//! (scene → dem → coarse-graining → fit → export).
//!
//! Each subcommand lives in its own file under `cmd/`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod cmd;

#[derive(Parser)]
#[command(name = "flowrule", version, about = "Numerical rheometer for weakly wet sand: DEM → flow rule → OpenFOAM")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the analytic DEM validation cases and print measured vs expected.
    Validate(cmd::validate::Args),
    /// Throughput benchmarks (particle-steps per second, against peers).
    Bench(cmd::bench::Args),
    /// Run the DEM stage of a scene (fill, shear, coarse-grain).
    Simulate(cmd::simulate::Args),
    /// Fit piecewise power-law flow rules to a samples table.
    Fit(cmd::fit::Args),
    /// Export a fit report as OpenFOAM dictionaries and tables.
    Export(cmd::export::Args),
    /// Run the whole pipeline of a scene: DEM, coarse-graining, fit, export, report.
    Run(cmd::run::Args),
    /// Speed against error: run variants of a scene at several costs and compare their fits.
    Study(cmd::study::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Validate(a) => cmd::validate::run(a),
        Command::Bench(a) => cmd::bench::run(a),
        Command::Simulate(a) => cmd::simulate::run(a),
        Command::Fit(a) => cmd::fit::run(a),
        Command::Export(a) => cmd::export::run(a),
        Command::Run(a) => cmd::run::run(a),
        Command::Study(a) => cmd::study::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
