//! The pace a study's sessions kept, per condition: the page's measured share of real time,
//! the pauses between episodes and the waits for the copilot's training, as the report's
//! "Pace" section prints them.
//!
//! Contract: only counted episodes (replayed and checked); a figure no episode recorded is
//! `None`, never 0.

use serde::Serialize;

use super::definition::Condition;
use super::record::EpisodeLog;
use sa_sim::Outcome;

/// How a condition's counted episodes ran on the participants' machines.
#[derive(Clone, Debug, Serialize)]
pub struct Timing {
    pub condition: Condition,
    pub episodes: usize,
    /// The page's measured share of real time (1 = the clock kept up), where recorded.
    pub realtime_mean: Option<f64>,
    pub realtime_min: Option<f64>,
    /// Seconds from an episode's end to the next one's start within a block.
    pub pause_mean_s: Option<f64>,
    /// How long episodes waited for the copilot's training after the pause (ms).
    pub learner_wait_mean_ms: Option<f64>,
    pub learner_wait_max_ms: Option<f64>,
}

/// The pace of each of `compared` over every session's counted episodes.
pub fn timing(compared: &[Condition], episodes: &[Vec<(&EpisodeLog, Outcome)>]) -> Vec<Timing> {
    let some = |xs: Vec<f64>| (!xs.is_empty()).then(|| sa_stats::mean(&xs));
    let top = |xs: &[f64]| xs.iter().copied().reduce(f64::max);
    compared
        .iter()
        .map(|&c| {
            let mut pauses = Vec::new();
            let mut eps: Vec<&EpisodeLog> = Vec::new();
            for session in episodes {
                let mine: Vec<&EpisodeLog> = session
                    .iter()
                    .map(|(e, _)| *e)
                    .filter(|e| e.condition == c)
                    .collect();
                for w in mine.windows(2) {
                    if w[1].block == w[0].block && w[1].episode == w[0].episode + 1 {
                        pauses.push((w[1].started_at_ms - w[0].ended_at_ms) / 1000.0);
                    }
                }
                eps.extend(mine);
            }
            let realtime: Vec<f64> = eps.iter().filter_map(|e| e.realtime).collect();
            let waits: Vec<f64> = eps.iter().filter_map(|e| e.learner_wait_ms).collect();
            Timing {
                condition: c,
                episodes: eps.len(),
                realtime_min: realtime.iter().copied().reduce(f64::min),
                realtime_mean: some(realtime),
                pause_mean_s: some(pauses),
                learner_wait_max_ms: top(&waits),
                learner_wait_mean_ms: some(waits),
            }
        })
        .collect()
}
