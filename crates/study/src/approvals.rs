//! The approvals table a researcher works through on a recruitment platform (Prolific's
//! submissions page): one row per platform id, saying whether its participant finished,
//! whether what they recorded replays, whether anything looks flown by a program, and what
//! that suggests.
//!
//! Contract: a row is keyed by the Prolific id the link carried (`PROLIFIC_PID`), or by
//! the participant id for a session without one; every session of that id counts (a
//! participant who opened the link twice has two). `complete` is the best of its sessions:
//! one that reached the end of its plan. `verified` is that session's replay: every episode
//! it recorded, practice included, passes [`super::verify::verify_episodes`]. `suspect`
//! is any of its sessions' [`super::screen`] signs. The decision is a suggestion, never
//! made for the researcher: `approve` when complete, verified and unsuspected; `review`
//! (with the reasons) when complete but not verified or suspect; `incomplete` otherwise. Ids
//! come from links and are written as CSV cells, quoted by the `csv` crate.

use std::collections::BTreeMap;

use serde::Serialize;

use super::plan::{Plan, Stage};
use super::record::Session;
use super::screen::Suspect;
use super::verify::{Blocks, verify_episodes};

/// One platform id's row.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Approval {
    /// The Prolific id, or "" when the link carried none.
    pub prolific_pid: String,
    pub participant: String,
    pub study: String,
    pub sessions: usize,
    pub complete: bool,
    pub verified: bool,
    pub suspect: bool,
    pub decision: Decision,
    /// Why, in the report's words: what failed the replay, and each sign.
    pub reasons: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Decision {
    Approve,
    Review,
    Incomplete,
}

impl Decision {
    pub fn name(self) -> &'static str {
        match self {
            Decision::Approve => "approve",
            Decision::Review => "review",
            Decision::Incomplete => "incomplete",
        }
    }
}

fn complete(s: &Session) -> bool {
    let plan = Plan::new(&s.study, s.participant_number);
    s.completed_at.is_some()
        && s.stage(&plan, !s.study.final_questions.is_empty()) == Stage::Complete
}

/// Why a session's record does not replay, if it does not.
fn unverified(s: &Session) -> Option<String> {
    let v = verify_episodes(s, Blocks::All, false);
    let first = v.problems.first().map(ToString::to_string).or_else(|| {
        v.mismatches
            .first()
            .map(|m| format!("{m}: the replay did not reproduce the record"))
    })?;
    let more = v.problems.len() + v.mismatches.len() - 1;
    Some(if more > 0 {
        format!("{first} (and {more} more)")
    } else {
        first
    })
}

/// The table for `sessions` (one copy of each) and the suspects [`super::screen::screen`]
/// found among them, ordered by study and id.
pub fn approvals(sessions: &[Session], suspects: &[Suspect]) -> Vec<Approval> {
    let mut by_id: BTreeMap<(String, String), Vec<&Session>> = BTreeMap::new();
    for s in sessions {
        let id = s
            .platform
            .prolific_pid
            .clone()
            .unwrap_or_else(|| s.participant.clone());
        by_id.entry((s.study.id.clone(), id)).or_default().push(s);
    }
    by_id
        .into_iter()
        .map(|((study, _), group)| {
            let best = group
                .iter()
                .copied()
                .max_by_key(|s| (complete(s), s.episodes.len()))
                .expect("a group has a session");
            let is_complete = complete(best);
            let failed = unverified(best);
            let mut reasons: Vec<String> = failed.iter().cloned().collect();
            let mut suspect = false;
            for s in &group {
                if let Some(x) = suspects.iter().find(|x| x.session_id == s.session_id) {
                    suspect = true;
                    reasons.extend(x.signs.iter().map(ToString::to_string));
                }
            }
            let verified = failed.is_none();
            let decision = match (is_complete, verified && !suspect) {
                (false, _) => Decision::Incomplete,
                (true, true) => Decision::Approve,
                (true, false) => Decision::Review,
            };
            Approval {
                prolific_pid: best.platform.prolific_pid.clone().unwrap_or_default(),
                participant: best.participant.clone(),
                study,
                sessions: group.len(),
                complete: is_complete,
                verified,
                suspect,
                decision,
                reasons: reasons.join("; "),
            }
        })
        .collect()
}

/// The table as CSV, a header row first.
pub fn csv(rows: &[Approval]) -> String {
    let mut out = csv::Writer::from_writer(Vec::new());
    let yes = |b: bool| if b { "yes" } else { "no" };
    out.write_record([
        "prolific_pid",
        "participant",
        "study",
        "sessions",
        "complete",
        "verified",
        "suspect",
        "decision",
        "reasons",
    ])
    .expect("writing to memory");
    for r in rows {
        out.write_record([
            r.prolific_pid.as_str(),
            &r.participant,
            &r.study,
            &r.sessions.to_string(),
            yes(r.complete),
            yes(r.verified),
            yes(r.suspect),
            r.decision.name(),
            &r.reasons,
        ])
        .expect("writing to memory");
    }
    String::from_utf8(out.into_inner().expect("writing to memory")).expect("CSV of UTF-8 cells")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::finished;
    use crate::screen::Sign;

    #[test]
    fn each_platform_id_gets_one_row_with_its_decision_and_reasons() {
        let mut honest = finished("P1");
        honest.platform.prolific_pid = Some("5f0a".into());
        let mut forged = finished("P2");
        forged.platform.prolific_pid = Some("5f0b".into());
        let e = forged.episodes.iter_mut().find(|e| !e.success).unwrap();
        (e.success, e.crash) = (true, false);
        let mut bot = finished("P3");
        bot.platform.prolific_pid = Some("5f0c".into());
        let mut dropout = finished("P4");
        dropout.completed_at = None;
        // The same Prolific id opened the link twice: one row, its finished session decides.
        let mut twice = finished("P1-again");
        twice.platform.prolific_pid = Some("5f0a".into());
        twice.episodes.truncate(1);
        twice.completed_at = None;
        let suspects = [Suspect {
            session_id: bot.session_id.clone(),
            study: bot.study.id.clone(),
            participant: bot.participant.clone(),
            signs: vec![Sign::NoEnvironment],
        }];
        let rows = approvals(&[honest, forged, bot, dropout, twice], &suspects);
        let row = |pid: &str| rows.iter().find(|r| r.prolific_pid == pid).unwrap();
        assert_eq!(rows.len(), 4);
        assert_eq!(row("5f0a").decision, Decision::Approve);
        assert_eq!(row("5f0a").sessions, 2);
        assert_eq!(row("5f0a").participant, "P1");
        assert_eq!(row("5f0b").decision, Decision::Review);
        assert!(!row("5f0b").verified);
        assert!(
            row("5f0b").reasons.contains("success"),
            "{}",
            row("5f0b").reasons
        );
        assert_eq!(row("5f0c").decision, Decision::Review);
        assert!(row("5f0c").reasons.contains("describes no browser"));
        let p4 = rows.iter().find(|r| r.participant == "P4").unwrap();
        assert_eq!(
            (p4.prolific_pid.as_str(), p4.decision),
            ("", Decision::Incomplete)
        );
        let table = csv(&rows);
        assert!(table.starts_with("prolific_pid,participant,study,sessions,complete"));
        assert_eq!(table.lines().count(), 5);
        assert!(table.contains(",review,"), "{table}");
    }
}
