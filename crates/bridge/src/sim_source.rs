//! The simulator as a state source, without ROS: the environment with its step and episode
//! counters and reset seeds, each state and step outcome as the suite's messages. The simulator
//! node publishes what this returns; another state source (a real robot's perception) would
//! build the same messages from its own measurements.

use softmanip_msgs::{Header, ObjectState, RobotState, StepOutcome as StepOutcomeMsg, Time};
use softmanip_seeds::reset_seed;
use softmanip_sim::{BodyState, Env, Environment, SimError};

/// The messages describing one state of the environment.
#[derive(Clone)]
pub struct StateMsgs {
    pub robot: RobotState,
    pub object: ObjectState,
}

/// What one applied command gave.
pub struct Applied {
    /// The step's reward and episode end, stamped like the state it reached.
    pub outcome: StepOutcomeMsg,
    /// The state the step reached (`episode_end` set when the episode ended there).
    pub reached: StateMsgs,
    /// The first state of the next episode, when this step ended one.
    pub reset: Option<StateMsgs>,
}

/// One environment of a run (its `env_index`), reset with the run's derived seeds.
pub struct SimSource {
    env: Env,
    robot_indices: Vec<usize>,
    object_indices: Vec<usize>,
    frame_id: String,
    clock_step_s: f64,
    seed: u64,
    env_index: usize,
    /// The step the next command is for.
    pub step: u64,
    /// The current episode (episodes finished so far).
    pub episode: u32,
}

fn interleave(points: &[[f64; 2]]) -> Vec<f64> {
    points.iter().flat_map(|p| [p[0], p[1]]).collect()
}

impl SimSource {
    /// States carry `frame_id` and a stamp of `step × clock_step_s` seconds.
    pub fn new(env: Env, seed: u64, env_index: usize, frame_id: String, clock_step_s: f64) -> Self {
        let layout = env.obs_layout();
        SimSource {
            robot_indices: layout.robot_indices(),
            object_indices: layout.object_indices(),
            env,
            frame_id,
            clock_step_s,
            seed,
            env_index,
            step: 0,
            episode: 0,
        }
    }

    pub fn env(&self) -> &Env {
        &self.env
    }

    /// Resets into the first episode; returns its first state.
    pub fn start(&mut self) -> StateMsgs {
        let obs = self
            .env
            .reset(Some(reset_seed(self.seed, self.env_index, 0)));
        self.state(&obs, false)
    }

    /// Steps with `targets`; at an episode end, resets into the next episode with its seed.
    pub fn apply(&mut self, targets: &[f64]) -> Result<Applied, SimError> {
        let outcome = self.env.step(targets)?;
        let done = outcome.terminated || outcome.truncated;
        let step = self.step;
        self.step += 1;
        let reached = self.state(&outcome.obs, done);
        let outcome_msg = StepOutcomeMsg {
            header: reached.robot.header.clone(),
            step,
            episode: self.episode,
            reward: outcome.reward,
            terminated: outcome.terminated,
            truncated: outcome.truncated,
            success: outcome.info.success,
            unstable: outcome.info.unstable,
        };
        let reset = done.then(|| {
            self.episode += 1;
            let seed = reset_seed(self.seed, self.env_index, u64::from(self.episode));
            let obs = self.env.reset(Some(seed));
            self.state(&obs, false)
        });
        Ok(Applied {
            outcome: outcome_msg,
            reached,
            reset,
        })
    }

    /// The current state at `self.step` as messages; `episode_end`: this is the final state of
    /// its episode (a reset state follows).
    fn state(&self, obs: &[f64], episode_end: bool) -> StateMsgs {
        let (step, episode) = (self.step, self.episode);
        let header = Header::new(
            Time::from_secs_f64(step as f64 * self.clock_step_s),
            self.frame_id.clone(),
        );
        let robot: BodyState = self.env.robot_state();
        let object: BodyState = self.env.object_state();
        StateMsgs {
            robot: RobotState {
                header: header.clone(),
                step,
                episode,
                point_positions: interleave(&robot.positions),
                point_velocities: interleave(&robot.velocities),
                center_of_mass: robot.com,
                center_of_mass_velocity: robot.com_velocity,
                features: self.robot_indices.iter().map(|&i| obs[i]).collect(),
                episode_end,
            },
            object: ObjectState {
                header,
                step,
                episode,
                point_positions: interleave(&object.positions),
                point_velocities: interleave(&object.velocities),
                center_of_mass: object.com,
                center_of_mass_velocity: object.com_velocity,
                orientation: object.orientation,
                // BodyState has no angular velocity; EvoGym does not observe it either.
                angular_velocity: 0.0,
                features: self.object_indices.iter().map(|&i| obs[i]).collect(),
                episode_end,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The counters, stamps and episode ends a state source publishes, against the environment
    /// stepped by hand with the same reset seeds.
    #[test]
    fn states_and_outcomes_follow_the_environment_and_its_episodes() {
        let env = softmanip_sim::make("Pusher-v0", "pusher_bot").unwrap();
        let mut reference = env.clone();
        let mut source = SimSource::new(env, 7, 2, "world".into(), 0.01);
        let first = source.start();
        let obs = reference.reset(Some(reset_seed(7, 2, 0)));
        let robot_indices = reference.obs_layout().robot_indices();
        let features: Vec<f64> = robot_indices.iter().map(|&i| obs[i]).collect();
        assert_eq!(first.robot.features, features);
        assert_eq!((first.robot.step, first.robot.episode), (0, 0));
        assert_eq!(first.robot.header.frame_id, "world");
        let action = vec![1.0; reference.action_dim()];
        let (mut steps, mut resets) = (0u64, 0u32);
        while resets < 1 {
            let applied = source.apply(&action).unwrap();
            let outcome = reference.step(&action).unwrap();
            assert_eq!(applied.outcome.step, steps);
            assert_eq!(applied.outcome.reward, outcome.reward);
            steps += 1;
            assert_eq!(applied.reached.robot.step, steps);
            assert_eq!(
                applied.reached.robot.header.stamp,
                Time::from_secs_f64(steps as f64 * 0.01)
            );
            let done = outcome.terminated || outcome.truncated;
            assert_eq!(applied.reached.object.episode_end, done);
            assert_eq!(applied.reset.is_some(), done);
            if let Some(next) = applied.reset {
                resets += 1;
                let obs = reference.reset(Some(reset_seed(7, 2, 1)));
                let features: Vec<f64> = robot_indices.iter().map(|&i| obs[i]).collect();
                assert_eq!(next.robot.features, features);
                assert_eq!((next.robot.step, next.robot.episode), (steps, 1));
                assert!(!next.robot.episode_end);
            }
        }
        assert_eq!((source.step, source.episode), (steps, 1));
    }

    #[test]
    fn a_rejected_command_changes_nothing() {
        let env = softmanip_sim::make("Pusher-v0", "pusher_bot").unwrap();
        let mut source = SimSource::new(env, 0, 0, String::new(), 0.01);
        source.start();
        assert!(source.apply(&[0.5]).is_err(), "wrong length");
        assert!(source.apply(&[f64::NAN; 16]).is_err(), "NaN");
        assert_eq!((source.step, source.episode), (0, 0));
    }
}
