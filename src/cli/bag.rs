//! `softmanip bag ...`: inspect and repair recorded runs (MCAP, ROS 2 profile).

use std::path::PathBuf;

use clap::{Args, Subcommand};
use softmanip_recorder::{recover, Bag, WriterOptions};

use super::CliResult;

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Topics, types, message counts and duration of a bag, like `ros2 bag info` (from its
    /// summary); `--verify` reads every chunk.
    Info(InfoArgs),
    /// Finish a bag whose recorder was killed, or repair a damaged one: keep every chunk that
    /// checks out, report what is left out, keep the original beside it as NAME_0.mcap.orig, and
    /// write the summary and (in a bag directory) `metadata.yaml`.
    Recover(BagPath),
    /// Publish a bag's topics again: at the recorded pace, --fast, or --lockstep with a live agent.
    Play(softmanip_recorder_node::PlayArgs),
    /// Recompute a recorded run's intrinsic rewards offline and compare them with the recorded ones.
    #[cfg(feature = "learning")]
    Rewards(softmanip_learning_bridge::RewardsArgs),
}

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// The bag directory (`bags/NAME`) or its `.mcap` file.
    bag: PathBuf,
    /// Read every chunk, as `mcap doctor` does: check its CRC, decompress it, count the messages
    /// that can be read (per topic, against the summary's counts) and name each damaged chunk
    /// (byte offset and why). Exits with status 2 when anything is damaged.
    #[arg(long)]
    verify: bool,
}

#[derive(Debug, Args)]
pub struct BagPath {
    /// The bag directory (`bags/NAME`) or its `.mcap` file.
    bag: PathBuf,
}

pub fn run(cmd: BagCommand) -> CliResult {
    match cmd {
        BagCommand::Info(args) => {
            super::exit_quietly_on_closed_pipe();
            let bag = Bag::open(&args.bag)?;
            if !args.verify {
                let info = bag.info()?;
                print!("{info}");
                println!("Checked:           {}", bag.info_coverage(&info));
                return Ok(());
            }
            // The summary's view first, when there is one to show; then what the chunks hold.
            match bag.info() {
                Ok(info) => print!("{info}"),
                Err(err) => println!("Summary:           not shown: {err}"),
            }
            let report = bag.verify();
            print!("{report}");
            if let Some(problem) = report.problem() {
                return Err(problem.into());
            }
        }
        BagCommand::Recover(args) => {
            println!("{}", recover(&args.bag, &WriterOptions::default())?);
        }
        BagCommand::Play(args) => {
            softmanip_recorder_node::run_bag_play(args).map_err(|e| format!("{e:#}"))?
        }
        #[cfg(feature = "learning")]
        BagCommand::Rewards(args) => {
            softmanip_learning_bridge::run_bag_rewards(args).map_err(|e| format!("{e:#}"))?
        }
    }
    Ok(())
}
