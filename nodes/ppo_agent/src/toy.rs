//! A tiny environment for tests and smoke runs: a 1-D robot that must push a block to a goal.
//!
//! It has the same shape as the simulator's tasks (a robot part and an object part of the
//! observation, actions in EvoGym's [0.6, 1.6] with 1.1 meaning "no force", a time limit), so the
//! trainer's whole path can be exercised in milliseconds.

use softmanip_sim::{Environment, ObsField, ObsLayout, SimError, StepInfo, StepOutcome};

#[derive(Debug, Clone)]
pub struct PushBlock {
    layout: ObsLayout,
    robot_x: f64,
    robot_v: f64,
    block_x: f64,
    step: usize,
    max_steps: usize,
    /// Start position noise, drawn from the reset seed so episodes differ but replay exactly.
    noise_state: u64,
}

const GOAL: f64 = 2.0;
const CONTACT: f64 = 0.2;
const DT: f64 = 0.1;

impl PushBlock {
    pub fn new(max_steps: usize) -> Self {
        PushBlock {
            layout: ObsLayout {
                dim: 4,
                robot: vec![ObsField {
                    name: "robot_state",
                    range: 0..2,
                }],
                object: vec![ObsField {
                    name: "block_state",
                    range: 2..4,
                }],
            },
            robot_x: 0.0,
            robot_v: 0.0,
            block_x: CONTACT,
            step: 0,
            max_steps,
            noise_state: 0,
        }
    }

    fn observation(&self) -> Vec<f64> {
        vec![
            self.robot_x,
            self.robot_v,
            self.block_x,
            GOAL - self.block_x,
        ]
    }
}

impl Environment for PushBlock {
    fn obs_layout(&self) -> &ObsLayout {
        &self.layout
    }

    fn action_dim(&self) -> usize {
        2
    }

    fn action_bounds(&self) -> (f64, f64) {
        (0.6, 1.6)
    }

    fn max_episode_steps(&self) -> usize {
        self.max_steps
    }

    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        if let Some(seed) = seed {
            self.noise_state = seed;
        }
        self.noise_state = softmanip_seeds::splitmix64(self.noise_state);
        let jitter = (self.noise_state >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
        self.robot_x = 0.1 * jitter;
        self.robot_v = 0.0;
        // The robot starts touching the block, so any push is rewarded at once.
        self.block_x = self.robot_x + CONTACT;
        self.step = 0;
        self.observation()
    }

    fn step(&mut self, action: &[f64]) -> Result<StepOutcome, SimError> {
        if action.len() != 2 || action.iter().any(|a| !a.is_finite()) {
            return Err(SimError::InvalidAction(format!("{action:?}")));
        }
        // The two actuators push together; 1.1 (the middle of the range) is no force.
        let force: f64 = action.iter().map(|a| a.clamp(0.6, 1.6) - 1.1).sum();
        self.robot_v = 0.9 * self.robot_v + force * DT;
        self.robot_x += self.robot_v * DT;
        let before = self.block_x;
        if self.robot_x > self.block_x - CONTACT {
            self.block_x = self.robot_x + CONTACT;
        }
        self.step += 1;
        let success = self.block_x >= GOAL;
        let reward = (self.block_x - before) + if success { 1.0 } else { 0.0 };
        Ok(StepOutcome {
            obs: self.observation(),
            reward,
            terminated: success,
            truncated: !success && self.step >= self.max_steps,
            info: StepInfo {
                episode_step: self.step,
                unstable: false,
                success,
            },
        })
    }
}
