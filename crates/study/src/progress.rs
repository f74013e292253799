//! What the study page shows and stores, without the page: the progress line, the keys a
//! session's parts are stored under, and the session header stored beside its episodes.
//!
//! Contract: pure functions of the plan, the stage and the save state, tested natively; the
//! page (wasm32) only puts their results on screen and into IndexedDB. The storage-key
//! scheme is part of the stored data's format: a session `S` is the record `S|meta` (its
//! header), one `S|ep|BBB|EEEEE` per episode, one `S|snap|BBB` per copilot snapshot, and
//! `S|copilot` (the copilot to resume with), so every prefix scan returns parts in order.

use super::plan::{BlockKind, Plan, Stage};
use super::record::{EpisodeLog, Session};

/// Where a session's part is stored.
pub fn storage_key(session_id: &str, part: &str) -> String {
    format!("{session_id}|{part}")
}

pub fn meta_key(session_id: &str) -> String {
    storage_key(session_id, "meta")
}

/// The copilot's whole learner after the last episode's training
/// (`game::protocol::StoredLearner`), so a reopened page continues it bit for bit.
pub fn learner_key(session_id: &str) -> String {
    storage_key(session_id, "learner")
}

pub fn episode_key(session_id: &str, e: &EpisodeLog) -> String {
    storage_key(session_id, &format!("ep|{:03}|{:05}", e.block, e.episode))
}

pub fn snapshot_key(session_id: &str, block: usize) -> String {
    storage_key(session_id, &format!("snap|{block:03}"))
}

/// The prefix of every episode record of a session.
pub fn episodes_prefix(session_id: &str) -> String {
    storage_key(session_id, "ep|")
}

pub fn snapshots_prefix(session_id: &str) -> String {
    storage_key(session_id, "snap|")
}

/// The session id of a header's key, for listing every stored session.
pub fn session_of_meta_key(key: &str) -> Option<&str> {
    key.strip_suffix("|meta")
}

/// Writes in flight and their outcome: what the progress line says about saving.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SaveState {
    pub pending: u32,
    pub saved: u32,
    pub failed: Option<String>,
    /// With an incremental upload: the pieces the receiver has not confirmed yet (`None`:
    /// nothing is sent as the study goes).
    pub unsent: Option<u32>,
    /// The browser has no storage for the study (only allowed when it is sent as it goes).
    pub no_local_store: bool,
}

impl SaveState {
    fn suffix(&self) -> &'static str {
        if self.failed.is_some() {
            " · NOT SAVED"
        } else if self.pending > 0 {
            " · saving…"
        } else if self.no_local_store {
            match self.unsent {
                Some(0) => " · sent",
                _ => " · NOT SAVED yet, sending…",
            }
        } else {
            match self.unsent {
                None => " · saved",
                Some(0) => " · saved and sent",
                Some(_) => " · saved here, sending…",
            }
        }
    }
}

/// The line above the game: which block and episode, and whether the data is saved.
pub fn progress_text(plan: &Plan, stage: Stage, save: &SaveState) -> String {
    let saved = save.suffix();
    match stage {
        Stage::Block { block, episode } => {
            let b = &plan.blocks[block];
            let shown = (episode + 1).min(b.episodes);
            match b.kind {
                BlockKind::Practice => {
                    format!("Practice · episode {shown} of {}{saved}", b.episodes)
                }
                BlockKind::Test => {
                    let nth = plan.blocks[..=block]
                        .iter()
                        .filter(|x| x.kind == BlockKind::Test)
                        .count();
                    format!(
                        "Block {nth} of {} ({}) · episode {shown} of {}{saved}",
                        plan.test_blocks(),
                        b.condition.label(&plan.copilot_name),
                        b.episodes
                    )
                }
            }
        }
        Stage::Complete => format!("Done{saved}"),
        _ => String::new(),
    }
}

impl Session {
    /// The stage the session is at in `plan`, from what it has recorded: resuming is just
    /// reading the record back.
    pub fn stage(&self, plan: &Plan, final_questions: bool) -> Stage {
        let s = self;
        if s.consented_at.is_none() {
            return Stage::Consent;
        }
        if s.instructed_at.is_none() {
            return Stage::Instructions;
        }
        for b in &plan.blocks {
            let done = s.episodes.iter().filter(|e| e.block == b.index).count() as u32;
            if done < b.episodes {
                return Stage::Block {
                    block: b.index,
                    episode: done,
                };
            }
            if b.questionnaire && !s.answers.iter().any(|a| a.after_block == Some(b.index)) {
                return Stage::Questionnaire {
                    after_block: Some(b.index),
                };
            }
        }
        if final_questions && !s.answers.iter().any(|a| a.after_block.is_none()) {
            return Stage::Questionnaire { after_block: None };
        }
        Stage::Complete
    }

    /// The session without its episodes and copilot snapshots: what `S|meta` holds (those
    /// are stored one per record). Every other field is copied; the destructuring makes a
    /// new field a compile error here until it is decided where it is stored.
    pub fn header(&self) -> Session {
        let Session {
            schema_version,
            app_version,
            session_id,
            study,
            participant,
            participant_number,
            platform,
            counterbalance,
            order,
            started_at,
            consented_at,
            instructed_at,
            completed_at,
            visits,
            number_source,
            pilot_run,
            preview,
            rehearsal,
            token,
            environment,
            episodes: _,
            answers,
            copilots: _,
        } = self;
        Session {
            schema_version: *schema_version,
            app_version: app_version.clone(),
            session_id: session_id.clone(),
            study: study.clone(),
            participant: participant.clone(),
            participant_number: *participant_number,
            platform: platform.clone(),
            counterbalance: *counterbalance,
            order: order.clone(),
            started_at: started_at.clone(),
            consented_at: consented_at.clone(),
            instructed_at: instructed_at.clone(),
            completed_at: completed_at.clone(),
            visits: *visits,
            number_source: number_source.clone(),
            pilot_run: *pilot_run,
            preview: *preview,
            rehearsal: rehearsal.clone(),
            token: token.clone(),
            environment: environment.clone(),
            episodes: Vec::new(),
            answers: answers.clone(),
            copilots: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::StudyDef;
    use crate::record::Platform;

    fn plan_and_session() -> (Plan, Session) {
        let def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        let s = Session::new(
            def.clone(),
            "P2".into(),
            2,
            Platform::default(),
            "2026-12-14T10:00:00Z".into(),
        );
        (Plan::new(&def, 2), s)
    }

    #[test]
    fn progress_names_the_block_the_episode_and_the_save_state() {
        let (plan, _) = plan_and_session();
        let saving = SaveState {
            pending: 1,
            ..SaveState::default()
        };
        let practice = progress_text(
            &plan,
            Stage::Block {
                block: 0,
                episode: 4,
            },
            &saving,
        );
        assert_eq!(practice, "Practice · episode 5 of 20 · saving…");
        let test = progress_text(
            &plan,
            Stage::Block {
                block: 2,
                episode: 0,
            },
            &SaveState::default(),
        );
        assert!(test.starts_with("Block 2 of 2 ("), "{test}");
        assert!(test.ends_with("episode 1 of 30 · saved"), "{test}");
        let failed = SaveState {
            failed: Some("quota".into()),
            ..SaveState::default()
        };
        assert_eq!(
            progress_text(&plan, Stage::Complete, &failed),
            "Done · NOT SAVED"
        );
        // With pieces sent as the study goes, "sent" only once the receiver confirmed them.
        let sending = SaveState {
            unsent: Some(2),
            ..SaveState::default()
        };
        assert_eq!(
            progress_text(&plan, Stage::Complete, &sending),
            "Done · saved here, sending…"
        );
        let sent = SaveState {
            unsent: Some(0),
            ..SaveState::default()
        };
        assert_eq!(
            progress_text(&plan, Stage::Complete, &sent),
            "Done · saved and sent"
        );
        assert_eq!(
            progress_text(&plan, Stage::Consent, &SaveState::default()),
            ""
        );
    }

    #[test]
    fn the_header_is_the_session_without_its_parts() {
        let (_, mut s) = plan_and_session();
        s.consented_at = Some("t".into());
        s.copilots.push(crate::record::CopilotSnapshot {
            block: 1,
            updates: 3,
            safetensors_base64: String::new(),
        });
        let h = s.header();
        assert!(h.episodes.is_empty() && h.copilots.is_empty());
        let mut back = h.clone();
        back.copilots = s.copilots.clone();
        assert_eq!(back, s);
    }

    #[test]
    fn keys_sort_a_session_s_parts_in_order_and_name_it_back() {
        let sid = "lander-paper/P2";
        assert_eq!(meta_key(sid), "lander-paper/P2|meta");
        assert_eq!(session_of_meta_key(&meta_key(sid)), Some(sid));
        assert_eq!(snapshot_key(sid, 3), "lander-paper/P2|snap|003");
        assert!(snapshot_key(sid, 3).starts_with(&snapshots_prefix(sid)));
        assert!(learner_key(sid) != meta_key(sid));
        assert_eq!(episodes_prefix(sid), "lander-paper/P2|ep|");
    }
}
