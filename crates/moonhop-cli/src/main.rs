//! `moonhop`: the command-line tool of moonhop.
//!
//! One module per subcommand (`propagate`, ...); each exposes an `Args` struct (clap derive)
//! and a `run(&Args) -> anyhow::Result<()>`. Errors end the process with one line
//! `error: ...` on stderr and an exit code from [`error::exit_code`]: 2 for bad input,
//! 1 for a failed computation.

mod chain;
mod db;
mod ephem;
mod error;
mod lowthrust;
mod propagate;
mod solve;
mod sweep;
mod tables;

use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// Solar-perturbed Moon-to-Moon transfers (planar Sun-Earth restricted three-body problem).
///
/// Units: km, km/s, days, degrees.
#[derive(Debug, Parser)]
#[command(name = "moonhop", version, about, long_about = None, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Propagate one departure from the Moon and report its final state and arrival.
    Propagate(propagate::Args),
    /// Find every transfer of one geometry (v-infinity, theta0, departure) up to a maximum TOF.
    Solve(solve::Args),
    /// Build the family database of a config (resumable; shardable with --shard K/N).
    Build(db::BuildArgs),
    /// Combine the shard files of one build into the full database.
    Merge(db::MergeArgs),
    /// Summarise a database: families x v-infinity levels, rows, theta0 coverage, TOF range.
    Info(db::InfoArgs),
    /// Print the rows of a database that pass the filters.
    Query(db::QueryArgs),
    /// Re-propagate every row at a tighter rtol and report miss and Jacobi-drift quantiles.
    Validate(db::ValidateArgs),
    /// Search chains of database legs linked by lunar flybys (ballistic, or powered within a budget).
    Chain(chain::ChainArgs),
    Phase(ephem::PhaseArgs),
    Windows(ephem::WindowsArgs),
    Flyby(ephem::FlybyArgs),
    /// A launch window: the best chain that flies (DE421, the Moon's gravity) from each date of
    /// a range, per objective (the best escape, the best capture).
    Sweep(sweep::Args),
    /// Low-thrust trajectories (SPEC §10): thrust arcs flown from a release in DE421.
    Lowthrust(lowthrust::Args),
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    match &cli.command {
        Command::Propagate(args) => propagate::run(args),
        Command::Solve(args) => solve::run(args),
        Command::Build(args) => db::run_build(args),
        Command::Merge(args) => db::run_merge(args),
        Command::Info(args) => db::run_info(args),
        Command::Query(args) => db::run_query(args),
        Command::Validate(args) => db::run_validate(args),
        Command::Chain(args) => chain::run_chain(args),
        Command::Phase(args) => ephem::run_phase(args),
        Command::Windows(args) => ephem::run_windows(args),
        Command::Flyby(args) => ephem::run_flyby(args),
        Command::Sweep(args) => sweep::run(args),
        Command::Lowthrust(args) => lowthrust::run(args),
    }
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        // Help and version go to stdout, exit 0; usage errors are one line, exit 2.
        Err(e) if !e.use_stderr() => e.exit(),
        Err(e) => {
            eprintln!("{}", error::usage_one_line(&e));
            return ExitCode::from(error::EXIT_INPUT);
        }
    };
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {}", error::one_line(&err));
            ExitCode::from(error::exit_code(&err))
        }
    }
}
