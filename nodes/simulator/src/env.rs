//! The Gymnasium-like environment: a task, a robot body and the simulation between resets.

use crate::api::{Environment, ObsLayout, StepInfo, StepOutcome};
use crate::body::Body;
use crate::measure::{centre_of_mass, orientation, relative_positions};
use crate::physics::{ObjectSpec, Sim};
use crate::task::{ComPair, ObsParts, Task};
use crate::world::{shipped_world, World};
use crate::SimError;
use softmanip_seeds::SplitMix64;

/// Penalty and termination when the robot's self-collision test fires (EvoGym: −3).
const UNSTABLE_PENALTY: f64 = 3.0;

/// Positions, velocities and summaries of one body (the robot or the manipulated object).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BodyState {
    pub positions: Vec<[f64; 2]>,
    pub velocities: Vec<[f64; 2]>,
    pub com: [f64; 2],
    pub com_velocity: [f64; 2],
    /// Rotation since the episode's start, in [0, 2π), as EvoGym measures it.
    pub orientation: f64,
}

/// One EvoGym manipulation task with one robot. Cloning copies the whole state (a few tens of KB).
#[derive(Debug, Clone)]
pub struct Env {
    task: Task,
    world: World,
    body: Body,
    sim: Sim,
    /// The state after the last reset: a plain reset restores it instead of rebuilding.
    initial: Sim,
    robot: usize,
    package: usize,
    /// Points at the episode's start, which orientation compares with.
    robot_start: Vec<[f64; 2]>,
    package_start: Vec<[f64; 2]>,
    /// The state of the previous step, restored when a step goes unstable.
    previous_pos: Vec<[f64; 2]>,
    previous_vel: Vec<[f64; 2]>,
    layout: ObsLayout,
    action_dim: usize,
    clipped: Vec<f64>,
    episode_step: usize,
    rng: SplitMix64,
    /// Offsets of the current layout (Catcher), for reporting.
    offset: [i64; 2],
}

/// Action bounds of every EvoGym robot.
pub const ACTION_LOW: f64 = 0.6;
pub const ACTION_HIGH: f64 = 1.6;

/// Builds a task's environment with a shipped body name (`carry_bot`) or a body file path.
pub fn make(task: &str, body: &str) -> Result<Env, SimError> {
    let task = Task::from_name(task)?;
    Env::new(task, Body::load(body)?)
}

impl Env {
    /// Builds the environment on the task's shipped world.
    pub fn new(task: Task, body: Body) -> Result<Env, SimError> {
        Self::with_world(task, body, shipped_world(task.name())?)
    }

    /// Builds the environment on a given world (for other scenes of the same task).
    pub fn with_world(task: Task, body: Body, world: World) -> Result<Env, SimError> {
        body.validate_robot()?;
        if world.object("package").is_none() {
            return Err(SimError::InvalidWorld(format!(
                "{}: the world has no object named \"package\"",
                task.name()
            )));
        }
        let sim = build_sim(&world, &body, [0, 0]);
        let robot = sim.object_index("robot").expect("robot is always loaded");
        let package = sim.object_index("package").expect("checked above");
        let layout = task.obs_layout(sim.object_positions(robot).len());
        let action_dim = sim.num_actuators(robot);
        let mut env = Env {
            task,
            world,
            body,
            initial: sim.clone(),
            sim,
            robot,
            package,
            robot_start: Vec::new(),
            package_start: Vec::new(),
            previous_pos: Vec::new(),
            previous_vel: Vec::new(),
            layout,
            action_dim,
            clipped: vec![0.0; action_dim],
            episode_step: 0,
            rng: SplitMix64(0),
            offset: [0, 0],
        };
        env.reset(Some(0));
        Ok(env)
    }

    pub fn task(&self) -> Task {
        self.task
    }

    pub fn body(&self) -> &Body {
        &self.body
    }

    /// The scene the environment was built on (its fixed objects are drawn by renderers).
    pub fn world(&self) -> &World {
        &self.world
    }

    /// Object indices of the robot and the package in [`Env::sim`].
    pub fn robot_and_package(&self) -> (usize, usize) {
        (self.robot, self.package)
    }

    /// The underlying simulation (read-only), e.g. for point counts.
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    #[cfg(test)]
    pub(crate) fn sim_mut(&mut self) -> &mut Sim {
        &mut self.sim
    }

    /// Random offset of the current episode's layout (Catcher), `[0, 0]` otherwise.
    pub fn layout_offset(&self) -> [i64; 2] {
        self.offset
    }

    /// Steps taken in the current episode.
    pub fn episode_step(&self) -> usize {
        self.episode_step
    }

    pub fn robot_state(&self) -> BodyState {
        self.body_state(self.robot, &self.robot_start)
    }

    /// The manipulated object's state (the package).
    pub fn object_state(&self) -> BodyState {
        self.body_state(self.package, &self.package_start)
    }

    fn body_state(&self, object: usize, start: &[[f64; 2]]) -> BodyState {
        let positions = self.sim.object_positions(object).to_vec();
        let velocities = self.sim.object_velocities(object).to_vec();
        BodyState {
            com: centre_of_mass(&positions),
            com_velocity: centre_of_mass(&velocities),
            orientation: orientation(start, &positions),
            positions,
            velocities,
        }
    }

    /// The current observation.
    pub fn observation(&self) -> Vec<f64> {
        let mut out = Vec::with_capacity(self.layout.dim);
        self.write_observation(&mut out);
        out
    }

    fn write_observation(&self, out: &mut Vec<f64>) {
        let robot_pos = self.sim.object_positions(self.robot);
        let package_pos = self.sim.object_positions(self.package);
        let (robot_relative_x, robot_relative_y) = relative_positions(robot_pos);
        let parts = ObsParts {
            robot_com: centre_of_mass(robot_pos),
            robot_com_velocity: centre_of_mass(self.sim.object_velocities(self.robot)),
            package_com: centre_of_mass(package_pos),
            package_com_velocity: centre_of_mass(self.sim.object_velocities(self.package)),
            package_orientation: if self.task.observes_orientation() {
                orientation(&self.package_start, package_pos)
            } else {
                0.0
            },
            robot_relative_x,
            robot_relative_y,
        };
        self.task.write_obs(&parts, out);
    }

    fn coms(&self) -> ([f64; 2], [f64; 2]) {
        (
            centre_of_mass(self.sim.object_positions(self.robot)),
            centre_of_mass(self.sim.object_positions(self.package)),
        )
    }

    /// Checks an action: one finite entry per actuator.
    pub fn check_action(&self, action: &[f64]) -> Result<(), SimError> {
        if action.len() != self.action_dim {
            return Err(SimError::InvalidAction(format!(
                "expected {} entries (one per actuator), got {}",
                self.action_dim,
                action.len()
            )));
        }
        if let Some(i) = action.iter().position(|v| !v.is_finite()) {
            return Err(SimError::InvalidAction(format!(
                "entry {i} is {}",
                action[i]
            )));
        }
        Ok(())
    }
}

impl Environment for Env {
    fn obs_layout(&self) -> &ObsLayout {
        &self.layout
    }

    fn action_dim(&self) -> usize {
        self.action_dim
    }

    fn action_bounds(&self) -> (f64, f64) {
        (ACTION_LOW, ACTION_HIGH)
    }

    fn max_episode_steps(&self) -> usize {
        self.task.max_episode_steps()
    }

    fn reset(&mut self, seed: Option<u64>) -> Vec<f64> {
        if let Some(seed) = seed {
            self.rng = SplitMix64(seed);
        }
        match &self.world.random_offset {
            // Catcher: a new layout from the environment's own random source, every reset.
            Some(range) => {
                let ox = self.rng.uniform_inclusive(range.x[0], range.x[1]);
                let oy = self.rng.uniform_inclusive(range.y[0], range.y[1]);
                self.offset = [ox, oy];
                self.sim = build_sim(&self.world, &self.body, self.offset);
            }
            None => self.sim.clone_from(&self.initial),
        }
        self.robot_start = self.sim.object_positions(self.robot).to_vec();
        self.package_start = self.sim.object_positions(self.package).to_vec();
        self.episode_step = 0;
        self.observation()
    }

    fn step(&mut self, action: &[f64]) -> Result<StepOutcome, SimError> {
        self.check_action(action)?;
        for (c, &a) in self.clipped.iter_mut().zip(action) {
            *c = a.clamp(ACTION_LOW, ACTION_HIGH);
        }
        let (robot0, package0) = self.coms();
        self.sim
            .save_state(&mut self.previous_pos, &mut self.previous_vel);
        self.sim.set_action(self.robot, &self.clipped);
        let mut unstable = self.sim.step();
        if !unstable && !self.sim.state_is_finite() {
            // A blow-up the self-collision test missed ends the episode the same way, never with NaN.
            unstable = true;
        }
        self.episode_step += 1;
        let truncated = self.episode_step >= self.task.max_episode_steps();
        if unstable {
            // EvoGym aborts the step without a new snapshot: observations read the previous state.
            self.sim
                .restore_state(&self.previous_pos, &self.previous_vel);
            return Ok(StepOutcome {
                obs: self.observation(),
                reward: -UNSTABLE_PENALTY,
                terminated: true,
                truncated,
                info: StepInfo {
                    episode_step: self.episode_step,
                    unstable: true,
                    success: false,
                },
            });
        }
        let (robot1, package1) = self.coms();
        let (reward, success) = self.task.reward(&ComPair {
            robot0,
            robot1,
            package0,
            package1,
        });
        Ok(StepOutcome {
            obs: self.observation(),
            reward,
            terminated: success,
            truncated,
            info: StepInfo {
                episode_step: self.episode_step,
                unstable: false,
                success,
            },
        })
    }
}

fn build_sim(world: &World, body: &Body, offset: [i64; 2]) -> Sim {
    let shifted: Vec<[i64; 2]> = world
        .objects
        .iter()
        .map(|o| {
            let moves = world
                .random_offset
                .as_ref()
                .is_some_and(|r| r.objects.contains(&o.name));
            if moves {
                [o.position[0] + offset[0], o.position[1] + offset[1]]
            } else {
                o.position
            }
        })
        .collect();
    let mut specs = vec![ObjectSpec {
        name: "robot",
        body,
        position: world.robot_position,
        is_robot: true,
    }];
    for (o, &position) in world.objects.iter().zip(&shifted) {
        specs.push(ObjectSpec {
            name: &o.name,
            body: &o.body,
            position,
            is_robot: false,
        });
    }
    Sim::new(&specs)
}
