//! The `train` and `eval` subcommands on their own, wired the way the root binary wires them:
//! `cargo run --release -p softmanip-ppo --example softmanip_learn -- train --task Pusher-v0 ...`.

use clap::{Parser, Subcommand};
use softmanip_ppo::{run_eval, run_train, EvalArgs, TrainArgs};

#[derive(Parser)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train PPO (optionally with RND or decomposed RND) in process.
    Train(TrainArgs),
    /// Evaluate a trained run with deterministic actions on the extrinsic reward.
    Eval(EvalArgs),
}

fn main() -> std::process::ExitCode {
    let result = match Cli::parse().command {
        Command::Train(args) => run_train(args).map(|_| ()),
        Command::Eval(args) => run_eval(args).map(|_| ()),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
