//! One environment's messages paired by step, as they arrive in any order: the state pair
//! (`RobotState` + `ObjectState`) of each (step, episode), the `StepOutcome` and the
//! `ActuatorCommand` of each step (and, where the agent publishes them, its raw policy samples,
//! `ActuatorCommand`s on `agent/policy_action`). The agent's remote environments and the intrinsic-reward node
//! both read their transitions from here.
//!
//! A step that ends an episode is followed by two state pairs with the same step index: the final
//! state of episode e (its `episode_end` set), then the reset state of episode e + 1; the episode
//! field tells them apart. So the states alone say which state each step acted on and where
//! episodes end, for a consumer whose source publishes no `StepOutcome`.

use std::collections::BTreeMap;

use crate::{ActuatorCommand, ObjectState, RobotState, StepOutcome};

#[derive(Debug, Default, Clone)]
struct Pair {
    robot: Option<Vec<f64>>,
    object: Option<Vec<f64>>,
    /// Either half said this is its episode's final state.
    episode_end: bool,
}

/// The feature blocks of one state: (robot, object).
pub type Features<'a> = (&'a [f64], &'a [f64]);

/// One environment's messages by step.
#[derive(Debug, Default, Clone)]
pub struct StepPairs {
    states: BTreeMap<(u64, u32), Pair>,
    outcomes: BTreeMap<u64, StepOutcome>,
    commands: BTreeMap<u64, Vec<f64>>,
    /// The agent's raw policy samples (`agent/policy_action`), where it publishes them.
    policy_actions: BTreeMap<u64, Vec<f64>>,
    /// Whether any `StepOutcome` ever arrived (the source publishes them).
    outcomes_heard: bool,
}

impl StepPairs {
    pub fn robot(&mut self, m: RobotState) {
        let pair = self.states.entry((m.step, m.episode)).or_default();
        pair.robot = Some(m.features);
        pair.episode_end |= m.episode_end;
    }

    pub fn object(&mut self, m: ObjectState) {
        let pair = self.states.entry((m.step, m.episode)).or_default();
        pair.object = Some(m.features);
        pair.episode_end |= m.episode_end;
    }

    pub fn outcome(&mut self, m: StepOutcome) {
        self.outcomes_heard = true;
        self.outcomes.insert(m.step, m);
    }

    /// Whether this environment's source publishes `StepOutcome`s (one has arrived).
    pub fn outcomes_heard(&self) -> bool {
        self.outcomes_heard
    }

    pub fn command(&mut self, m: ActuatorCommand) {
        self.commands.insert(m.step, m.targets);
    }

    pub fn policy_action(&mut self, m: ActuatorCommand) {
        self.policy_actions.insert(m.step, m.targets);
    }

    pub fn policy_action_of(&self, step: u64) -> Option<&[f64]> {
        self.policy_actions.get(&step).map(Vec::as_slice)
    }

    /// Both halves of the state of `step` in `episode`, once both arrived.
    pub fn state(&self, step: u64, episode: u32) -> Option<Features<'_>> {
        let pair = self.states.get(&(step, episode))?;
        Some((pair.robot.as_deref()?, pair.object.as_deref()?))
    }

    /// From the states alone, the episode whose state `step` acted on: the state of `step` that
    /// does not end its episode (the reset state where an episode ended at `step`), once whole.
    pub fn acting_episode(&self, step: u64) -> Option<u32> {
        self.states
            .range((step, 0)..=(step, u32::MAX))
            .find(|(_, pair)| !pair.episode_end && pair.robot.is_some() && pair.object.is_some())
            .map(|(&(_, episode), _)| episode)
    }

    /// Whether the state of `step` in `episode` is that episode's final state (false when it has
    /// not arrived).
    pub fn ends_episode(&self, step: u64, episode: u32) -> bool {
        self.states
            .get(&(step, episode))
            .is_some_and(|pair| pair.episode_end)
    }

    pub fn outcome_of(&self, step: u64) -> Option<&StepOutcome> {
        self.outcomes.get(&step)
    }

    pub fn command_of(&self, step: u64) -> Option<&[f64]> {
        self.commands.get(&step).map(Vec::as_slice)
    }

    /// The state the agent acted on at `step` (the reset state when an episode began there).
    pub fn obs(&self, step: u64) -> Option<Features<'_>> {
        self.state(step, self.outcomes.get(&step)?.episode)
    }

    /// The state `step` reached: step + 1 in the same episode (the final state, not the reset
    /// state, when the episode ended).
    pub fn next_obs(&self, step: u64) -> Option<Features<'_>> {
        self.state(step + 1, self.outcomes.get(&step)?.episode)
    }

    /// Drops everything about steps before `step`.
    pub fn forget_before(&mut self, step: u64) {
        self.outcomes.retain(|k, _| *k >= step);
        self.commands.retain(|k, _| *k >= step);
        self.policy_actions.retain(|k, _| *k >= step);
        self.states.retain(|k, _| k.0 >= step);
    }

    /// Drops the state pairs of `step` in episodes before `episode` (an episode's final state,
    /// once the reset state that follows it is taken).
    pub fn forget_episodes_before(&mut self, step: u64, episode: u32) {
        self.states.retain(|k, _| *k >= (step, episode));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Header;

    fn robot(step: u64, episode: u32, x: f64) -> RobotState {
        final_robot(step, episode, x, false)
    }

    fn final_robot(step: u64, episode: u32, x: f64, episode_end: bool) -> RobotState {
        RobotState {
            header: Header::default(),
            step,
            episode,
            point_positions: vec![],
            point_velocities: vec![],
            center_of_mass: [0.0; 2],
            center_of_mass_velocity: [0.0; 2],
            features: vec![x],
            episode_end,
        }
    }

    fn object(step: u64, episode: u32, x: f64) -> ObjectState {
        final_object(step, episode, x, false)
    }

    fn final_object(step: u64, episode: u32, x: f64, episode_end: bool) -> ObjectState {
        ObjectState {
            header: Header::default(),
            step,
            episode,
            point_positions: vec![],
            point_velocities: vec![],
            center_of_mass: [0.0; 2],
            center_of_mass_velocity: [0.0; 2],
            orientation: 0.0,
            angular_velocity: 0.0,
            features: vec![x],
            episode_end,
        }
    }

    fn outcome(step: u64, episode: u32, done: bool) -> StepOutcome {
        StepOutcome {
            header: Header::default(),
            step,
            episode,
            reward: 1.0,
            terminated: done,
            truncated: false,
            success: false,
            unstable: false,
        }
    }

    #[test]
    fn an_episode_end_pairs_the_final_state_not_the_reset_state() {
        let mut pairs = StepPairs::default();
        // Step 1 ends episode 0: (2, 0) is its final state, (2, 1) the reset state.
        pairs.robot(robot(2, 1, 20.0));
        pairs.object(object(2, 1, 21.0));
        pairs.outcome(outcome(1, 0, true));
        assert_eq!(pairs.next_obs(1), None, "the final state has not arrived");
        pairs.object(object(2, 0, 11.0));
        pairs.robot(robot(2, 0, 10.0));
        assert_eq!(pairs.next_obs(1), Some((&[10.0][..], &[11.0][..])));
        pairs.outcome(outcome(2, 1, false));
        assert_eq!(pairs.obs(2), Some((&[20.0][..], &[21.0][..])));
        pairs.forget_before(2);
        assert_eq!(pairs.outcome_of(1), None);
        assert!(pairs.obs(2).is_some());
        pairs.forget_episodes_before(2, 1);
        assert_eq!(pairs.state(2, 0), None);
        assert!(pairs.state(2, 1).is_some());
    }

    #[test]
    fn states_alone_tell_the_acting_state_and_the_episode_ends() {
        let mut pairs = StepPairs::default();
        pairs.robot(robot(1, 0, 1.0));
        assert_eq!(pairs.acting_episode(1), None, "half a state is not a state");
        pairs.object(object(1, 0, 1.5));
        assert_eq!(pairs.acting_episode(1), Some(0));
        assert!(!pairs.ends_episode(1, 0));
        // Step 1 ends episode 0: its final state (2, 0), then the reset state (2, 1).
        pairs.robot(final_robot(2, 0, 2.0, true));
        pairs.object(final_object(2, 0, 2.5, true));
        assert!(pairs.ends_episode(2, 0));
        assert_eq!(
            pairs.acting_episode(2),
            None,
            "a final state is not acted on; the reset state has not come"
        );
        pairs.robot(robot(2, 1, 3.0));
        pairs.object(object(2, 1, 3.5));
        assert_eq!(pairs.acting_episode(2), Some(1));
        assert_eq!(pairs.state(2, 0), Some((&[2.0][..], &[2.5][..])));
        assert!(!pairs.outcomes_heard());
        pairs.outcome(outcome(1, 0, true));
        assert!(pairs.outcomes_heard());
        pairs.forget_before(3);
        assert!(pairs.outcomes_heard(), "hearing outcomes is not forgotten");
    }
}
