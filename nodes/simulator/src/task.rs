//! The five EvoGym manipulation tasks: episode length, observation layout and per-step reward.

use crate::api::{ObsField, ObsLayout};
use crate::SimError;

/// EvoGym's manipulation tasks, by their Gymnasium ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize)]
pub enum Task {
    Pusher,
    Carrier,
    Lifter,
    Catcher,
    Thrower,
}

/// Gymnasium ids of the tasks, in the paper's order of Table I.
pub const TASK_NAMES: [&str; 5] = [
    "Pusher-v0",
    "Carrier-v0",
    "Lifter-v0",
    "Catcher-v0",
    "Thrower-v0",
];

/// What the reward of one step reads: centres of mass before (0) and after (1) the step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ComPair {
    pub robot0: [f64; 2],
    pub robot1: [f64; 2],
    pub package0: [f64; 2],
    pub package1: [f64; 2],
}

/// Robot x beyond which Pusher and Carrier succeed (EvoGym hard-codes 99 voxels).
const GOAL_X: f64 = 99.0 * 0.1;

impl Task {
    pub fn from_name(name: &str) -> Result<Task, SimError> {
        Ok(match name {
            "Pusher-v0" => Task::Pusher,
            "Carrier-v0" => Task::Carrier,
            "Lifter-v0" => Task::Lifter,
            "Catcher-v0" => Task::Catcher,
            "Thrower-v0" => Task::Thrower,
            _ => return Err(SimError::UnknownTask(name.to_string())),
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Task::Pusher => "Pusher-v0",
            Task::Carrier => "Carrier-v0",
            Task::Lifter => "Lifter-v0",
            Task::Catcher => "Catcher-v0",
            Task::Thrower => "Thrower-v0",
        }
    }

    /// The Gymnasium TimeLimit of the task.
    pub fn max_episode_steps(self) -> usize {
        match self {
            Task::Pusher | Task::Carrier => 500,
            Task::Lifter | Task::Thrower => 300,
            Task::Catcher => 400,
        }
    }

    /// Lifter and Catcher observe the package's orientation.
    pub fn observes_orientation(self) -> bool {
        matches!(self, Task::Lifter | Task::Catcher)
    }

    /// EvoGym's observation layout for a robot of `n` points, with the robot/object split.
    pub fn obs_layout(self, n: usize) -> ObsLayout {
        let field = |name, start: usize, len: usize| ObsField {
            name,
            range: start..start + len,
        };
        let head = if self.observes_orientation() { 7 } else { 6 };
        let relative = [
            field("robot_relative_x", head, n),
            field("robot_relative_y", head + n, n),
        ];
        let (robot, object) = match self {
            Task::Catcher => (
                vec![field("robot_com_velocity", 2, 2)],
                vec![
                    field("package_minus_robot_com", 0, 2),
                    field("package_com_velocity", 4, 2),
                    field("package_orientation", 6, 1),
                ],
            ),
            _ => {
                let mut object = vec![
                    field("package_minus_robot_com", 2, 2),
                    field("package_com_velocity", 4, 2),
                ];
                if self == Task::Lifter {
                    object.push(field("package_orientation", 6, 1));
                }
                (vec![field("robot_com_velocity", 0, 2)], object)
            }
        };
        let robot = robot.into_iter().chain(relative).collect();
        ObsLayout {
            dim: head + 2 * n,
            robot,
            object,
        }
    }

    /// Writes the observation: COM velocities and difference, orientation, relative positions.
    pub fn write_obs(self, parts: &ObsParts, out: &mut Vec<f64>) {
        out.clear();
        let diff = [
            parts.package_com[0] - parts.robot_com[0],
            parts.package_com[1] - parts.robot_com[1],
        ];
        match self {
            Task::Catcher => {
                out.extend_from_slice(&diff);
                out.extend_from_slice(&parts.robot_com_velocity);
                out.extend_from_slice(&parts.package_com_velocity);
                out.push(parts.package_orientation);
            }
            _ => {
                out.extend_from_slice(&parts.robot_com_velocity);
                out.extend_from_slice(&diff);
                out.extend_from_slice(&parts.package_com_velocity);
                if self == Task::Lifter {
                    out.push(parts.package_orientation);
                }
            }
        }
        out.extend_from_slice(&parts.robot_relative_x);
        out.extend_from_slice(&parts.robot_relative_y);
    }

    /// The extrinsic reward of a step that completed (no instability) and whether the task succeeded.
    pub fn reward(self, c: &ComPair) -> (f64, bool) {
        let (xr0, xr1, xp0, xp1) = (c.robot0[0], c.robot1[0], c.package0[0], c.package1[0]);
        let (yr0, yr1, yp0, yp1) = (c.robot0[1], c.robot1[1], c.package0[1], c.package1[1]);
        match self {
            Task::Pusher => {
                let mut r = 0.75 * (xp1 - xp0)
                    + 0.5 * (xr1 - xr0)
                    + ((xr0 - xp0).abs() - (xr1 - xp1).abs());
                if yp1 < 0.0 {
                    r += 10.0 * (yp1 - yp0);
                }
                with_goal(r, xr1)
            }
            Task::Carrier => {
                let mut r = 0.5 * (xp1 - xp0) + 0.5 * (xr1 - xr0);
                if yp1 < 0.3 {
                    r += 10.0 * (yp1 - yp0);
                }
                with_goal(r, xr1)
            }
            Task::Lifter => {
                let mut r = 10.0 * (yp1 - yp0) + 10.0 * ((0.55 - xp0).abs() - (0.55 - xp1).abs());
                if yr1 < 0.3 {
                    r += 20.0 * (yr1 - yr0);
                }
                (r, false)
            }
            Task::Catcher => {
                let mut r = (xr0 - xp0).abs() - (xr1 - xp1).abs();
                if yp1 < 0.5 {
                    r += 10.0 * (yp1 - yp0);
                }
                (r, false)
            }
            Task::Thrower => {
                let mut m = 0.25 * (xr0 - xr1);
                if xr1 < 0.0 {
                    m = -m;
                }
                ((xp1 - xp0) + m, false)
            }
        }
    }
}

fn with_goal(reward: f64, robot_x: f64) -> (f64, bool) {
    if robot_x > GOAL_X {
        (reward + 1.0, true)
    } else {
        (reward, false)
    }
}

/// The measured quantities an observation is assembled from.
#[derive(Debug, Clone, Default)]
pub struct ObsParts {
    pub robot_com: [f64; 2],
    pub robot_com_velocity: [f64; 2],
    pub package_com: [f64; 2],
    pub package_com_velocity: [f64; 2],
    pub package_orientation: f64,
    pub robot_relative_x: Vec<f64>,
    pub robot_relative_y: Vec<f64>,
}
