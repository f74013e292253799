//! The sessions as a set, before and beside the statistics: copies of one session made one,
//! and the report's account of the sessions (dropouts against their plan, pilot runs,
//! previews, sessions that ran slower than real time).
//!
//! Contract: copies are keyed by (study, participant, session token) and merged when they
//! agree, else the most complete is kept and the disagreement named; nothing here counts or
//! drops an episode (the analysis does, after its checks); every id it prints is
//! Markdown-escaped.

use std::collections::BTreeMap;

use super::record::Session;

/// Several copies of one session (the pieces the receiver merged, a final upload, a
/// download), keyed by (study, participant, session token), become one: merged when they agree ([`super::merge`]), else the most complete
/// copy is kept. Says what was done with each.
pub fn dedupe(sessions: Vec<Session>) -> (Vec<Session>, Vec<String>) {
    type Key = (String, String, Option<String>);
    let mut by_id: BTreeMap<Key, Session> = BTreeMap::new();
    let mut notes = Vec::new();
    for s in sessions {
        match by_id.get_mut(&s.key()) {
            Some(prev) => {
                let size =
                    |s: &Session| (s.episodes.len(), s.answers.len(), s.completed_at.is_some());
                let mut merged = prev.clone();
                match super::merge::merge(&mut merged, s.clone()) {
                    Ok(m) => {
                        notes.push(format!(
                            "{} appears more than once; the copies agree and were merged ({} episodes, {} added by a later copy)",
                            s.session_id,
                            merged.episodes.len(),
                            m.episodes_added
                        ));
                        *prev = merged;
                    }
                    Err(e) => {
                        let keep_new = size(&s) > size(prev);
                        notes.push(format!(
                            "{} appears more than once and the copies disagree ({e}); kept the copy with {} episodes",
                            s.session_id,
                            if keep_new { s.episodes.len() } else { prev.episodes.len() }
                        ));
                        if keep_new {
                            *prev = s;
                        }
                    }
                }
            }
            None => {
                by_id.insert(s.key(), s);
            }
        }
    }
    (by_id.into_values().collect(), notes)
}

/// A session whose episodes ran below this share of real time, on average, is named.
pub const SLOW: f64 = 0.95;

/// The sessions section of the report: who dropped out (with what they recorded against what
/// their plan asked) and which sessions were pilot runs (`pilot=1`) or previews (`preview=1`),
/// left out of the analysis.
pub fn sessions_section(sessions: &[Session]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    let dropouts: Vec<&Session> = sessions
        .iter()
        .filter(|s| s.completed_at.is_none())
        .collect();
    let pilots: Vec<&Session> = sessions.iter().filter(|s| s.pilot_run).collect();
    let previews: Vec<&Session> = sessions.iter().filter(|s| s.preview).collect();
    let _ = writeln!(
        out,
        "
## Sessions
"
    );
    let _ = writeln!(
        out,
        "{} sessions: {} complete, {} dropped out, {} pilot runs and {} previews (not analysed).
",
        sessions.len(),
        sessions.len() - dropouts.len(),
        dropouts.len(),
        pilots.len(),
        previews.len()
    );
    for s in dropouts {
        let plan = super::plan::Plan::new(&s.study, s.participant_number);
        let planned: u32 = plan.blocks.iter().map(|b| b.episodes).sum();
        let _ = writeln!(
            out,
            "- {} dropped out (at {:?}): {} of {} episodes and {} questionnaires recorded (analysed as far as they go)",
            super::markdown::md(&s.session_id),
            s.stage(&plan, !s.study.final_questions.is_empty()),
            s.episodes.len(),
            planned,
            s.answers.len()
        );
    }
    for s in pilots {
        let _ = writeln!(
            out,
            "- {} is a pilot run (pilot=1 in its link): not analysed",
            super::markdown::md(&s.session_id)
        );
    }
    for s in sessions {
        let factors: Vec<f64> = s.episodes.iter().filter_map(|e| e.realtime).collect();
        if factors.is_empty() {
            continue;
        }
        let mean = factors.iter().sum::<f64>() / factors.len() as f64;
        if mean < SLOW {
            let _ = writeln!(
                out,
                "- {} ran at {mean:.3} of real time on average over {} episodes (below {SLOW}: \
                 its display dropped more frames than the clock caught up); analysed as recorded",
                super::markdown::md(&s.session_id),
                factors.len()
            );
        }
    }
    for s in previews {
        let _ = writeln!(
            out,
            "- {} is a preview (preview=1 in its link): refused, not analysed",
            super::markdown::md(&s.session_id)
        );
    }
    out
}
