//! `softmanip bag ...`: inspect and repair recorded runs (MCAP, ROS 2 profile).

use std::path::PathBuf;

use clap::{Args, Subcommand};
use softmanip_recorder::{bag_info, recover, WriterOptions};

use super::CliResult;

#[derive(Debug, Subcommand)]
pub enum BagCommand {
    /// Topics, types, message counts and duration of a bag, like `ros2 bag info`.
    Info(BagPath),
    /// Finish a bag whose recorder was killed: keep every complete chunk, write the summary and
    /// `metadata.yaml`.
    Recover(BagPath),
}

#[derive(Debug, Args)]
pub struct BagPath {
    /// The bag directory (`bags/NAME`) or its `.mcap` file.
    bag: PathBuf,
}

pub fn run(cmd: BagCommand) -> CliResult {
    match cmd {
        BagCommand::Info(args) => {
            print!("{}", bag_info(&args.bag)?);
        }
        BagCommand::Recover(args) => {
            println!("{}", recover(&args.bag, &WriterOptions::default())?);
        }
    }
    Ok(())
}
