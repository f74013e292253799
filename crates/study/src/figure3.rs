//! The data of the paper's Figure 3 beyond the rates: each participant's success against
//! crash, solo and assisted (with the solo copilot's point, drawn by the CLI from the
//! analysis); how often the executed action changes from one step to the next (histograms);
//! and how often the participant holds a key over normalised episode time.
//!
//! Contract: computed only from episodes that pass `verify::verify_episodes` (test blocks),
//! so an upload cannot bend a figure without failing its replay; pure and deterministic.

use serde::Serialize;

use super::definition::Condition;
use super::record::Session;
use super::verify::{Blocks, verify_episodes};

/// Histogram bins of the action-change fraction: [0, 0.05), [0.05, 0.10), ... [0.45, 1].
pub const CHANGE_BINS: usize = 10;
const CHANGE_BIN_WIDTH: f64 = 0.05;
/// Points of normalised episode time the input frequency is read at.
pub const TIME_BINS: usize = 10;

/// One participant in one condition: success against crash.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Point {
    pub participant: String,
    pub condition: Condition,
    pub success: f64,
    pub crash: f64,
}

/// One condition's histogram and input-frequency curve.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ConditionCurves {
    pub condition: Condition,
    pub episodes: usize,
    /// Share of episodes whose fraction of changed actions falls in each bin.
    pub change_histogram: Vec<f64>,
    /// Share of steps, at each tenth of the episode, with a key held.
    pub input_frequency: Vec<f64>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Figure3 {
    pub points: Vec<Point>,
    pub curves: Vec<ConditionCurves>,
}

/// Figure 3's data for a group of sessions of one study.
pub fn figure3(sessions: &[&Session]) -> Figure3 {
    let mut f = Figure3::default();
    // Per condition: each episode's one-hot change bin and its input curve.
    type Rows = (Condition, Vec<[f64; CHANGE_BINS]>, Vec<[f64; TIME_BINS]>);
    let mut per: Vec<Rows> = Vec::new();
    for s in sessions {
        let v = verify_episodes(s, Blocks::Test, false);
        for c in [
            Condition::Pilot,
            Condition::PilotCopilot,
            Condition::Copilot,
        ] {
            let eps: Vec<_> = v
                .counted
                .iter()
                .filter(|e| e.episode.condition == c)
                .collect();
            if eps.is_empty() {
                continue;
            }
            let n = eps.len() as f64;
            f.points.push(Point {
                participant: s.participant.clone(),
                condition: c,
                success: eps
                    .iter()
                    .filter(|e| e.outcome == sa_sim::Outcome::Success)
                    .count() as f64
                    / n,
                crash: eps.iter().filter(|e| e.outcome.is_crash()).count() as f64 / n,
            });
            let slot = match per.iter().position(|(k, _, _)| *k == c) {
                Some(i) => i,
                None => {
                    per.push((c, Vec::new(), Vec::new()));
                    per.len() - 1
                }
            };
            for e in eps {
                let t = &e.episode.trajectory;
                let steps = t.len();
                if steps < 2 {
                    continue;
                }
                let share = f64::from(t.action_changes()) / (steps - 1) as f64;
                let mut h = [0.0; CHANGE_BINS];
                h[((share / CHANGE_BIN_WIDTH) as usize).min(CHANGE_BINS - 1)] = 1.0;
                per[slot].1.push(h);
                let mut held = [0.0; TIME_BINS];
                let mut count = [0.0; TIME_BINS];
                for (i, k) in t.keys.iter().enumerate() {
                    let b = (i * TIME_BINS / steps).min(TIME_BINS - 1);
                    count[b] += 1.0;
                    held[b] += f64::from(u8::from(*k != 0));
                }
                for b in 0..TIME_BINS {
                    held[b] = if count[b] > 0.0 {
                        held[b] / count[b]
                    } else {
                        0.0
                    };
                }
                per[slot].2.push(held);
            }
        }
    }
    per.sort_by_key(|(c, _, _)| Condition::ALL.iter().position(|k| k == c));
    for (c, hists, inputs) in per {
        let n = hists.len().max(1) as f64;
        let mean = |rows: &[[f64; 10]]| -> Vec<f64> {
            (0..10)
                .map(|b| rows.iter().map(|r| r[b]).sum::<f64>() / n)
                .collect()
        };
        f.curves.push(ConditionCurves {
            condition: c,
            episodes: hists.len(),
            change_histogram: mean(&hists),
            input_frequency: mean(&inputs),
        });
    }
    f
}

/// The lower edge of each change bin, for the figure's labels.
pub fn change_bin_labels() -> Vec<String> {
    (0..CHANGE_BINS)
        .map(|b| match b + 1 == CHANGE_BINS {
            true => format!("≥{:.2}", b as f64 * CHANGE_BIN_WIDTH),
            false => format!("{:.2}", b as f64 * CHANGE_BIN_WIDTH),
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::session;

    #[test]
    fn figure3_reads_every_participant_and_condition() {
        let (a, b) = (session("S1", 1, 3), session("S2", 2, 3));
        let f = figure3(&[&a, &b]);
        let conditions: Vec<Condition> = f.curves.iter().map(|c| c.condition).collect();
        assert!(conditions.contains(&Condition::Pilot), "{conditions:?}");
        for c in &f.curves {
            let total: f64 = c.change_histogram.iter().sum();
            assert!(
                (total - 1.0).abs() < 1e-9,
                "a histogram of shares sums to 1: {total}"
            );
            assert!(c.input_frequency.iter().all(|x| (0.0..=1.0).contains(x)));
        }
        assert_eq!(
            f.points.iter().filter(|p| p.participant == "S1").count(),
            f.points.iter().filter(|p| p.participant == "S2").count()
        );
        // A forged episode counts in no figure.
        let mut forged = a.clone();
        for e in &mut forged.episodes {
            e.trajectory.action.iter_mut().for_each(|x| *x = 0);
        }
        let g = figure3(&[&forged]);
        assert!(g.points.is_empty(), "{:?}", g.points);
    }
}
