//! Command-line interface: one module per subcommand.

mod bag;
mod bench;
mod node;
#[cfg(feature = "learning")]
mod render;
mod search;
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
    /// Simulator tools: roll out an action sequence, describe a task, search a gait.
    #[command(subcommand)]
    Sim(sim::SimCommand),
    /// Train PPO with one of the eight exploration methods (ppo, gsde, rnd, decomposed-rnd, e3b, pseudo-counts, disagreement, ngu) in one process, no messages.
    #[cfg(feature = "learning")]
    Train(softmanip_ppo::TrainArgs),
    /// Evaluate a trained run: deterministic actions, extrinsic reward only.
    #[cfg(feature = "learning")]
    Eval(softmanip_ppo::EvalArgs),
    /// Draw an episode (action file, trained run or bag) into an animated GIF or a PNG.
    #[cfg(feature = "learning")]
    Render(render::RenderArgs),
    /// The paper's grids (Table I, Table IV) or a TOML grid: plan, run, import and tabulate.
    #[command(subcommand)]
    #[cfg(feature = "learning")]
    Experiment(softmanip_experiment::ExperimentCommand),
    /// A grid's results table and plots from its committed summaries (= `experiment results`).
    #[cfg(feature = "learning")]
    Results(softmanip_experiment::ResultsArgs),
    /// Recorded runs: inspect and repair MCAP bags.
    #[command(subcommand)]
    Bag(bag::BagCommand),
    /// Benchmarks that print figures.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
    /// Run one ROS 2 node: simulator, intrinsic_reward, ppo_agent or recorder (`--ros-args ...`).
    Node(node::NodeArgs),
    /// Run a ROS 2 YAML launch file, each node in its own process.
    Launch(softmanip_launch::LaunchArgs),
}

/// A failure the user can act on: printed on one line, exit code 2.
pub type CliResult = Result<(), Box<dyn std::error::Error>>;

/// For commands that only print (tables, listings): a reader that closes the pipe early
/// (`| head`) ends the process quietly, as it ends `ls`, instead of a panic in `println!`. Not
/// for nodes, recorders or training, which must finish what they write.
pub fn exit_quietly_on_closed_pipe() {
    // SAFETY: restoring a signal's default disposition at start-up, before any thread exists
    // that could be writing.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

pub fn run(cli: Cli) -> CliResult {
    match cli.command {
        Command::Sim(cmd) => {
            exit_quietly_on_closed_pipe();
            sim::run(cmd)
        }
        Command::Bench(cmd) => bench::run(cmd),
        Command::Bag(cmd) => bag::run(cmd),
        #[cfg(feature = "learning")]
        Command::Results(args) => {
            exit_quietly_on_closed_pipe();
            softmanip_experiment::results_command(args).map_err(|e| format!("{e:#}").into())
        }
        #[cfg(feature = "learning")]
        Command::Experiment(cmd) => {
            if cmd.only_prints() {
                exit_quietly_on_closed_pipe();
            }
            softmanip_experiment::run_command(cmd).map_err(|e| format!("{e:#}").into())
        }
        // anyhow's alternate form keeps the cause chain on the one error line.
        #[cfg(feature = "learning")]
        Command::Train(args) => softmanip_ppo::run_train(args)
            .map(|_| ())
            .map_err(|e| format!("{e:#}").into()),
        #[cfg(feature = "learning")]
        Command::Eval(args) => render::eval(args),
        #[cfg(feature = "learning")]
        Command::Render(args) => render::run(args),
        Command::Node(args) => node::run(args).map_err(|e| format!("{e:#}").into()),
        // The launch exits with the status of the node that failed, as `ros2 launch` reports it.
        Command::Launch(args) => match softmanip_launch::run_launch(args) {
            Ok(0) => Ok(()),
            Ok(code) => std::process::exit(code),
            Err(e) => Err(format!("{e:#}").into()),
        },
    }
}
