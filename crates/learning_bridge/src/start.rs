//! How the agent node starts or resumes its trainer over DDS environments, without ROS: a fresh
//! run or a resumed one (whose interrupted episodes restart, since no state source can replay
//! them), its bonuses computed in process or received from the intrinsic-reward node.

use std::path::Path;
use std::sync::atomic::AtomicBool;
use std::sync::{mpsc, Arc};
use std::time::Duration;

use anyhow::Result;
use softmanip_bridge::dds_env::DdsEnv;
use softmanip_msgs::IntrinsicReward as IntrinsicRewardMsg;
use softmanip_ppo::{ResumeEpisodes, Trainer};
use softmanip_run::RunConfig;
use softmanip_sim::Environment;

use crate::remote_intrinsic::RemoteIntrinsic;

/// The intrinsic-reward node's bonus topics, one per environment, and their validated messages
/// tagged with the environment's index.
pub struct RemoteBonuses {
    pub topics: Vec<String>,
    pub rx: mpsc::Receiver<(usize, IntrinsicRewardMsg)>,
    pub timeout: Duration,
    pub stop: Arc<AtomicBool>,
}

pub fn start_trainer(
    config: RunConfig,
    out: &Path,
    envs: Vec<DdsEnv>,
    bonuses: Option<RemoteBonuses>,
    resume: bool,
) -> Result<Trainer<DdsEnv>> {
    let Some(RemoteBonuses {
        topics,
        rx,
        timeout,
        stop,
    }) = bonuses
    else {
        return if resume {
            Trainer::resume_with_episodes(config, out, envs, ResumeEpisodes::Restart)
        } else {
            Trainer::new(config, out, envs)
        };
    };
    // The trainer warms up as it would for the run's own module.
    let template = &envs[0];
    let wants_warmup =
        softmanip_run::build_intrinsic(&config, template.obs_layout(), template.action_dim())?
            .is_some_and(|m| m.wants_warmup());
    let module: Box<dyn softmanip_intrinsic::IntrinsicReward> = Box::new(RemoteIntrinsic::new(
        config.method,
        envs.clone(),
        topics,
        rx,
        timeout,
        stop,
        wants_warmup,
        out,
    )?);
    if resume {
        Trainer::resume_with_intrinsic(config, out, envs, module, ResumeEpisodes::Restart)
    } else {
        Trainer::new_with_intrinsic(config, out, envs, module)
    }
}
