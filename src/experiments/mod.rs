//! Episodes of pilot, copilot and scene, for the experiments and the page alike.
//!
//! Contract: data flows one way, observation -> pilot action -> copilot -> scene step; the
//! copilot learns from the general and feedback rewards only (never the goal shaping), and
//! trains after the episode (NFQI) when asked to.

use serde::Serialize;

use crate::agent::copilot::Copilot;
use crate::pilots::Pilot;
use crate::sim::{Env, Outcome};

#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct EpisodeRecord {
    pub episode: u32,
    pub seed: u64,
    pub outcome: Outcome,
    pub success: bool,
    pub crash: bool,
    pub steps: u32,
    /// Return split as the scene splits it.
    pub return_general: f64,
    pub return_feedback: f64,
    pub return_goal_shaping: f64,
    /// Ticks where the executed action differed from the pilot's.
    pub overrides: u32,
    /// Mean training loss after the episode, if the copilot trained.
    pub loss: Option<f32>,
}

/// Plays one episode from `seed`. Without a copilot the pilot's actions are executed; with
/// one, the copilot's (and with `train`, the copilot stores the transitions and trains at
/// the end).
pub fn run_episode(
    env: &mut dyn Env,
    pilot: &mut dyn Pilot,
    mut copilot: Option<&mut Copilot>,
    episode: u32,
    seed: u64,
    train: bool,
) -> EpisodeRecord {
    let space = env.action_space();
    let mut obs = env.reset(seed);
    pilot.reset(seed);
    let (mut general, mut feedback, mut shaping) = (0.0f64, 0.0f64, 0.0f64);
    let mut overrides = 0;
    // The pilot is asked once per tick; its answer for the next observation is also what
    // the copilot's stored transition pairs with that observation.
    let mut pilot_action = pilot.act(&obs, &env.goal(), space);
    let outcome = loop {
        let (action, input) = match copilot.as_deref_mut() {
            Some(c) => {
                let input = c.input(&obs, pilot_action);
                let action = if train {
                    c.act(&input, pilot_action).0
                } else {
                    c.act_greedy(&input, pilot_action)
                };
                (action, Some(input))
            }
            None => (pilot_action, None),
        };
        overrides += u32::from(action != pilot_action);
        let step = env.step(action);
        general += step.reward.general as f64;
        feedback += step.reward.feedback as f64;
        shaping += step.reward.goal_shaping as f64;
        let next_pilot = if step.outcome.is_some() {
            // Terminal transitions do not bootstrap; any embedding will do.
            pilot_action
        } else {
            pilot.act(&step.obs, &env.goal(), space)
        };
        if train && let (Some(c), Some(input)) = (copilot.as_deref_mut(), input) {
            let next = c.input(&step.obs, next_pilot);
            c.record(
                input,
                action,
                step.reward.general + step.reward.feedback,
                next,
                step.outcome.is_some(),
            );
        }
        pilot_action = next_pilot;
        obs = step.obs;
        if let Some(o) = step.outcome {
            break o;
        }
    };
    let loss = match (train, copilot) {
        (true, Some(c)) => c.train_after_episode(env.steps() as usize),
        _ => None,
    };
    EpisodeRecord {
        episode,
        seed,
        outcome,
        success: outcome == Outcome::Success,
        crash: outcome.is_crash(),
        steps: env.steps(),
        return_general: general,
        return_feedback: feedback,
        return_goal_shaping: shaping,
        overrides,
        loss,
    }
}
