//! The simulator node: one `softmanip_sim` environment stepped in lockstep with its commander.
//!
//! Protocol (one environment, one namespace):
//! - `robot/state` + `object/state` with `step = s` carry the observation the agent acts on at
//!   step s. After an episode ends at step s, two pairs carry `step = s + 1`: the final state of
//!   episode e (what the step reached, for bootstraps and intrinsic rewards), then the reset
//!   state of episode e + 1 (what the agent acts on next).
//! - `robot/command` with `step = s` is the action for step s; the node steps once per command,
//!   publishes `step/outcome` for s and the states for s + 1.
//! - While it waits, the node republishes the current states every `resend_period_s`: the first
//!   samples of a Volatile topic can go out before the peer matched, and a lost command would
//!   otherwise stall the lockstep forever.
//! - Unless the `markers` parameter is false, every state also goes out as `robot/markers`
//!   (a MarkerArray with the same header; see [`softmanip_bridge::markers`]), with the world's fixed
//!   geometry added to the first state of each episode and to every resend.
//!
//! Resets use `softmanip train`'s seed rule (`softmanip_seeds::reset_seed`, through
//! [`softmanip_bridge::sim_source::SimSource`]), so a lockstep DDS run replays an
//! in-process run with the same seed exactly.

pub mod lockstep;
mod params;

pub use lockstep::{run_bench_lockstep, LockstepBenchArgs, LockstepReport};
pub use params::params;

use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};
use futures::StreamExt;
use softmanip_msgs::topics;
use softmanip_msgs::{MarkerArray, ObjectState, RobotState, StepOutcome as StepOutcomeMsg};
use softmanip_render::Scene;
use softmanip_ros::qos;
use softmanip_ros::ros2_client::Publisher;
use softmanip_ros::{ros_drain, ros_drop_input, ros_info};
use softmanip_sim::Environment;

use softmanip_bridge::markers;
use softmanip_bridge::sim_source::{SimSource, StateMsgs};
use softmanip_ros::shell::{self, RosNode};

struct Publishers {
    robot: Publisher<RobotState>,
    object: Publisher<ObjectState>,
    outcome: Publisher<StepOutcomeMsg>,
    clock: Publisher<shell::Clock>,
    /// `robot/markers` and the geometry it draws, unless the `markers` parameter is off.
    markers: Option<(Publisher<MarkerArray>, Scene)>,
}

/// Publishes a state; `layout` adds the world's fixed geometry (for that layout) to the markers,
/// which the node sends with the first state of each episode and with every resend.
fn publish_state(
    publishers: &Publishers,
    state: &StateMsgs,
    layout: Option<[i64; 2]>,
) -> Result<()> {
    if let Some((publisher, scene)) = &publishers.markers {
        let array = markers::markers(
            scene,
            &state.robot.header,
            &state.robot.point_positions,
            &state.object.point_positions,
            layout,
        );
        publisher
            .publish(array)
            .map_err(|e| anyhow!("publishing robot/markers: {e:?}"))?;
    }
    publishers
        .robot
        .publish(state.robot.clone())
        .map_err(|e| anyhow!("publishing robot/state: {e:?}"))?;
    publishers
        .object
        .publish(state.object.clone())
        .map_err(|e| anyhow!("publishing object/state: {e:?}"))?;
    publishers
        .clock
        .publish(shell::Clock {
            clock: state.robot.header.stamp.into(),
        })
        .map_err(|e| anyhow!("publishing /clock: {e:?}"))
}

/// `softmanip node simulator --ros-args ...`
pub fn run(args: &[String]) -> Result<()> {
    shell::run_node(args, "simulator", params(), serve)
}

// One async task per node, as in ros2-client's examples: parameters, topics, then the select
// loop, read top to bottom (over ~100 lines on purpose; the engine it drives is a library).
async fn serve(mut node: RosNode) -> Result<()> {
    let task = node.string("task")?;
    let body = node.string("body")?;
    let seed = node.uint("seed")?;
    let env_index = usize::try_from(node.uint("env_index")?)
        .map_err(|_| anyhow!("parameter env_index is too large"))?;
    let max_steps = node.uint("max_steps")?;
    let resend = Duration::from_secs_f64(node.double("resend_period_s")?.max(0.001));
    let env = softmanip_sim::make(&task, &body).map_err(|e| anyhow!("{e}"))?;
    let layout = env.obs_layout().clone();
    let action_dim = env.action_dim();
    let frame_id = node.string("frame_id")?;
    let mut sim = SimSource::new(env, seed, env_index, frame_id, node.double("clock_step_s")?);
    let publishers = Publishers {
        robot: node.publisher_on("", topics::ROBOT_STATE, &qos::writer())?,
        object: node.publisher_on("", topics::OBJECT_STATE, &qos::writer())?,
        outcome: node.publisher_on("", topics::STEP_OUTCOME, &qos::writer())?,
        clock: node.publisher_named("/clock", shell::clock_type(), &qos::clock())?,
        markers: if node.boolean("markers")? {
            Some((
                node.publisher_on("", topics::ROBOT_MARKERS, &markers::qos())?,
                Scene::from_env(sim.env()),
            ))
        } else {
            None
        },
    };
    let commands = node.subscription_on("", topics::ROBOT_COMMAND, &qos::keep_all())?;
    ros_info!(
        node,
        "{task} with body {body}: {} observations ({} robot, {} object), {action_dim} actuators, seed {seed}, environment {env_index}",
        layout.dim,
        layout.robot_indices().len(),
        layout.object_indices().len()
    );

    let mut current = sim.start();
    publish_state(&publishers, &current, Some(sim.env().layout_offset()))?;
    let mut last_sent = Instant::now();
    let stream = commands.async_stream();
    futures::pin_mut!(stream);
    let shutdown = shell::shutdown_signal();
    tokio::pin!(shutdown);
    let mut ticker = tokio::time::interval(resend / 2);
    let started_at = Instant::now();
    loop {
        let step = sim.step;
        if max_steps > 0 && step >= max_steps {
            break;
        }
        tokio::select! {
            r = &mut shutdown => { r?; ros_info!(node, "interrupted"); break; }
            _ = ticker.tick() => {
                ros_drain!(node);
                if last_sent.elapsed() >= resend {
                    publish_state(&publishers, &current, Some(sim.env().layout_offset()))?;
                    last_sent = Instant::now();
                }
            }
            item = stream.next() => {
                let Some(item) = item else { break };
                let command = match item {
                    Ok((command, _info)) => command,
                    Err(e) => { ros_drop_input!(node, "undecodable command", &format!("{e:?}")); continue; }
                };
                if command.step < step {
                    // A duplicate answer to a resent state: already applied.
                    continue;
                }
                if command.step > step {
                    ros_drop_input!(node, "command for a future step", &format!("step {} while at {step}", command.step));
                    continue;
                }
                if let Err(e) = command.validate_for(action_dim) {
                    ros_drop_input!(node, "bad command", &e.to_string());
                    continue;
                }
                let applied = match sim.apply(&command.targets) {
                    Ok(applied) => applied,
                    Err(e) => { ros_drop_input!(node, "bad command", &e.to_string()); continue; }
                };
                publishers.outcome.publish(applied.outcome)
                    .map_err(|e| anyhow!("publishing step/outcome: {e:?}"))?;
                publish_state(&publishers, &applied.reached, None)?;
                current = applied.reached;
                if let Some(first) = applied.reset {
                    current = first;
                    publish_state(&publishers, &current, Some(sim.env().layout_offset()))?;
                }
                last_sent = Instant::now();
            }
        }
    }
    let elapsed = started_at.elapsed().as_secs_f64();
    ros_info!(
        node,
        "stopping after {} steps ({} episodes finished, {:.0} steps/s); {}",
        sim.step,
        sim.episode,
        sim.step as f64 / elapsed.max(1e-9),
        node.counters.summary()
    );
    shell::linger().await;
    Ok(())
}
