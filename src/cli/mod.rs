//! Command-line interface: one module per subcommand.

mod bag;
mod bench;
mod results;
mod sim;

use clap::{Parser, Subcommand};

/// Soft-robot manipulation with decomposed intrinsic rewards: an EvoGym-compatible simulator,
/// PPO with (decomposed) RND, and ROS 2 nodes.
#[derive(Debug, Parser)]
#[command(name = "softmanip", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Simulator tools: roll out an action sequence, describe a task.
    #[command(subcommand)]
    Sim(sim::SimCommand),
    /// Train PPO (plain, with RND, or with decomposed RND) in one process, no messages.
    Train(softmanip_ppo::TrainArgs),
    /// Evaluate a trained run: deterministic actions, extrinsic reward only.
    Eval(softmanip_ppo::EvalArgs),
    /// Aggregate finished runs into a results table and learning-curve plots.
    Results(results::ResultsArgs),
    /// Recorded runs: inspect and repair MCAP bags.
    #[command(subcommand)]
    Bag(bag::BagCommand),
    /// Benchmarks that print figures.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// A failure the user can act on: printed on one line, exit code 2.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;

pub fn run(cli: Cli) -> CliResult {
    match cli.command {
        Command::Sim(cmd) => sim::run(cmd),
        Command::Bench(cmd) => bench::run(cmd),
        Command::Bag(cmd) => bag::run(cmd),
        Command::Results(args) => results::run(args),
        // anyhow's alternate form keeps the cause chain on the one error line.
        Command::Train(args) => softmanip_ppo::run_train(args)
            .map(|_| ())
            .map_err(|e| format!("{e:#}").into()),
        Command::Eval(args) => softmanip_ppo::run_eval(args)
            .map(|_| ())
            .map_err(|e| format!("{e:#}").into()),
    }
}
