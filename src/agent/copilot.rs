//! The copilot: a double-DQN on `[observation; embedding of the pilot's action]` that shares
//! control with the pilot through equation 3.
//!
//! Contract: `act` returns the executed action at the alpha the caller passes (the copilot
//! owns no alpha: the page lowers it to 0 while no key is held, evaluations use the
//! evaluating pilot's); with alpha = 0 the copilot explores epsilon-greedily (control sharing
//! does not explore there), with alpha > 0 the sharing rule itself is the exploration. `record` stores the step in
//! replay; `train_after_episode` runs the NFQI updates (as many as the episode had steps).

use super::dqn::{Dqn, DqnConfig};
use super::replay::Transition;
use super::sharing::SharingRule;
use crate::sim::ActionSpace;

/// What the copilot sees of the pilot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PilotInput {
    /// The raw action embedding: a one-hot of the pilot's action (the paper's default).
    OneHot,
    /// Nothing: the solo copilot.
    None,
    /// The private goal itself instead of the pilot's action: what the optimal pilot is
    /// trained on, and the slot a decoded goal fills.
    Goal { dim: usize },
}

impl PilotInput {
    /// The name saved in weight records.
    pub fn name(self) -> &'static str {
        match self {
            PilotInput::OneHot => "one_hot",
            PilotInput::None => "none",
            PilotInput::Goal { .. } => "goal",
        }
    }

    /// Values appended to the observation.
    pub fn width(self, n_actions: usize) -> usize {
        match self {
            PilotInput::OneHot => n_actions,
            PilotInput::None => 0,
            PilotInput::Goal { dim } => dim,
        }
    }

    /// Whether the network sees the goal, and so may learn from the goal's shaping reward.
    pub fn sees_goal(self) -> bool {
        matches!(self, PilotInput::Goal { .. })
    }
}

pub struct Copilot {
    pub dqn: Dqn,
    pub space: &'static ActionSpace,
    pub input_mode: PilotInput,
    /// How control is shared (equation 3 unless a preset says otherwise).
    pub sharing: SharingRule,
    obs_dim: usize,
}

impl Copilot {
    pub fn new(
        obs_dim: usize,
        space: &'static ActionSpace,
        input_mode: PilotInput,
        cfg: DqnConfig,
        seed: u64,
    ) -> Self {
        let input_dim = obs_dim + input_mode.width(space.len());
        Copilot {
            dqn: Dqn::new(input_dim, space.len(), cfg, seed),
            space,
            input_mode,
            sharing: SharingRule::Equation3,
            obs_dim,
        }
    }

    /// The same copilot sharing control by another rule.
    pub fn with_sharing(mut self, rule: SharingRule) -> Self {
        self.sharing = rule;
        self
    }

    /// The network's input for this observation, pilot action and goal (the goal is read
    /// only in [`PilotInput::Goal`] mode).
    pub fn input(&self, obs: &[f32], pilot: usize, goal: &[f32]) -> Vec<f32> {
        debug_assert_eq!(obs.len(), self.obs_dim);
        let mut v = obs.to_vec();
        match self.input_mode {
            PilotInput::OneHot => {
                v.extend((0..self.space.len()).map(|a| if a == pilot { 1.0 } else { 0.0 }))
            }
            PilotInput::None => {}
            PilotInput::Goal { dim } => {
                debug_assert_eq!(goal.len(), dim);
                v.extend_from_slice(goal)
            }
        }
        v
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The action to execute while learning, control shared at `alpha`.
    pub fn act(&mut self, input: &[f32], pilot: usize, alpha: f32) -> usize {
        if alpha <= 0.0 {
            self.dqn.act_epsilon_greedy(input)
        } else if let Some(a) = self.dqn.sharing_exploration() {
            a
        } else {
            let q = self.dqn.q_values(input);
            self.sharing.choose(&q, pilot, alpha, self.space)
        }
    }

    /// The action without exploration, for evaluation.
    pub fn act_greedy(&mut self, input: &[f32], pilot: usize, alpha: f32) -> usize {
        let q = self.dqn.q_values(input);
        self.sharing.choose(&q, pilot, alpha, self.space)
    }

    pub fn record(
        &mut self,
        input: Vec<f32>,
        action: usize,
        reward: f32,
        next: Vec<f32>,
        done: bool,
    ) {
        self.dqn.observe(Transition {
            input,
            action: action as u32,
            reward,
            next_input: next,
            done,
        });
    }

    pub fn train_after_episode(&mut self, episode_steps: usize) -> Option<f32> {
        self.dqn.train(episode_steps)
    }
}
