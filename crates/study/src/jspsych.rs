//! The jsPsych plugin's data: what one trial (one block of a study's plan) puts in jsPsych's
//! data, and the sessions read back from a jsPsych data export.
//!
//! Contract: a trial's data holds, under `sa_piece`, a piece of the session exactly as the
//! page sends the receiver one (the session's header with the block's episodes and its
//! copilot snapshot), as JSON text: JavaScript reads numbers as doubles, and an episode seed
//! past 2^53 came back from jsPsych's data another seed (its replay then failed). Beside it
//! are a few plain columns for jsPsych's own tools (`sa_block`,
//! `sa_condition`, counts). Reading an export ([`sessions`]) takes every trial of
//! [`TRIAL_TYPE`], merges the pieces of each session as the receiver merges pieces
//! (`merge`: a block's piece seen twice, as after a reload that re-ran the timeline, is the
//! same piece; two different records of one episode are refused), and checks each session
//! whole, so an export reads into the records the page would have exported. Every other
//! trial (consent, questionnaires) is left to the researcher's jsPsych analysis.

use serde::{Deserialize, Serialize};

use super::StudyError;
use super::merge::merge;
use super::plan::{BlockKind, Plan};
use super::record::Session;

/// The plugin's `info.name`, which jsPsych writes as each of its trials' `trial_type`.
pub const TRIAL_TYPE: &str = "shared-autonomy";

/// One trial's data (see the module contract).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialData {
    /// The block's piece of the session (header, episodes, snapshot), as JSON text.
    pub sa_piece: String,
    pub sa_session_id: String,
    pub sa_block: usize,
    /// `practice` or `test`.
    pub sa_block_kind: String,
    pub sa_condition: String,
    pub sa_episodes: usize,
    pub sa_successes: usize,
    pub sa_crashes: usize,
    /// The block was flown before a reload; this trial only read it back from the browser.
    pub sa_resumed: bool,
}

/// The data of the trial that flew `block` of `session`'s plan.
pub fn trial_data(session: &Session, plan: &Plan, block: usize, resumed: bool) -> TrialData {
    let mut piece = session.header();
    piece.episodes = session
        .episodes
        .iter()
        .filter(|e| e.block == block)
        .cloned()
        .collect();
    piece.copilots = session
        .copilots
        .iter()
        .filter(|c| c.block == block)
        .cloned()
        .collect();
    let b = &plan.blocks[block];
    let count =
        |f: fn(&super::record::EpisodeLog) -> bool| piece.episodes.iter().filter(|e| f(e)).count();
    TrialData {
        sa_session_id: session.session_id.clone(),
        sa_block: block,
        sa_block_kind: match b.kind {
            BlockKind::Practice => "practice",
            BlockKind::Test => "test",
        }
        .into(),
        sa_condition: b.condition.name().into(),
        sa_episodes: piece.episodes.len(),
        sa_successes: count(|e| e.success),
        sa_crashes: count(|e| e.crash),
        sa_resumed: resumed,
        sa_piece: serde_json::to_string(&piece).expect("a session serializes"),
    }
}

/// Whether `json` looks like a jsPsych data export (a list whose first element is a trial,
/// with a `trial_type`), rather than a list of sessions.
pub fn is_export(json: &str) -> bool {
    #[derive(Deserialize)]
    struct First {
        trial_type: Option<serde::de::IgnoredAny>,
    }
    // Each element read for its `trial_type` alone, the rest skipped (no `Value` tree).
    serde_json::from_str::<Vec<First>>(json)
        .is_ok_and(|v| v.first().is_some_and(|f| f.trial_type.is_some()))
}

#[derive(Deserialize)]
struct AnyTrial {
    trial_type: Option<String>,
    trial_index: Option<u64>,
    #[serde(default)]
    sa_piece: Option<String>,
}

/// The sessions in a jsPsych data export (see the module contract), in the order their
/// first trial appears.
pub fn sessions(json: &str) -> Result<Vec<Session>, StudyError> {
    super::json::unique_keys(json).map_err(|e| StudyError::Record(e.to_string()))?;
    let trials: Vec<AnyTrial> = serde_json::from_str(json)
        .map_err(|e| StudyError::Record(format!("not a jsPsych data export: {e}")))?;
    let mut out: Vec<Session> = Vec::new();
    let mut found = 0;
    for (i, t) in trials.into_iter().enumerate() {
        if t.trial_type.as_deref() != Some(TRIAL_TYPE) {
            continue;
        }
        found += 1;
        let at = || match t.trial_index {
            Some(k) => format!("trial_index {k}"),
            None => format!("trial {}", i + 1),
        };
        let text = t.sa_piece.as_deref().ok_or_else(|| {
            StudyError::Record(format!(
                "{}: a {TRIAL_TYPE} trial without its sa_piece",
                at()
            ))
        })?;
        let piece =
            Session::parse(text).map_err(|e| StudyError::Record(format!("{}: {e}", at())))?;
        match out.iter_mut().find(|s| s.session_id == piece.session_id) {
            Some(s) => {
                merge(s, piece).map_err(|e| StudyError::Record(format!("{}: {e}", at())))?;
            }
            None => {
                let mut base = piece.header();
                merge(&mut base, piece)
                    .map_err(|e| StudyError::Record(format!("{}: {e}", at())))?;
                out.push(base);
            }
        }
    }
    if found == 0 {
        return Err(StudyError::Record(format!(
            "the jsPsych data export holds no {TRIAL_TYPE} trial"
        )));
    }
    for s in &out {
        s.check()?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::session;

    fn export(s: &Session, plan: &Plan, extra: &[serde_json::Value]) -> String {
        let mut trials: Vec<serde_json::Value> = vec![serde_json::json!({
            "trial_type": "html-button-response", "trial_index": 0, "response": 0
        })];
        for b in 0..plan.blocks.len() {
            let mut t = serde_json::to_value(trial_data(s, plan, b, false)).unwrap();
            t["trial_type"] = TRIAL_TYPE.into();
            t["trial_index"] = (trials.len() as u64).into();
            trials.push(t);
        }
        trials.extend(extra.iter().cloned());
        serde_json::to_string(&trials).unwrap()
    }

    #[test]
    fn an_export_reads_back_into_the_session_its_trials_came_from() {
        let s = session("J1", 1, 2);
        let plan = Plan::new(&s.study, s.participant_number);
        let json = export(&s, &plan, &[]);
        assert!(is_export(&json));
        let back = sessions(&json).unwrap();
        assert_eq!(back, vec![s.clone()]);
        // A reload re-runs the timeline: the flown blocks' trials come again, the same.
        let mut again: Vec<serde_json::Value> = serde_json::from_str(&json).unwrap();
        let repeat = again[1..].to_vec();
        again.extend(repeat);
        let back = sessions(&serde_json::to_string(&again).unwrap()).unwrap();
        assert_eq!(back, vec![s]);
    }

    /// A seed past 2^53 came back from jsPsych's data (JavaScript's numbers) another seed.
    #[test]
    fn regression_a_seed_past_2_53_survives_javascripts_numbers() {
        let mut s = session("J3", 1, 2);
        s.episodes[0].seed = (1 << 60) + 1;
        let plan = Plan::new(&s.study, s.participant_number);
        let t = serde_json::to_value(trial_data(&s, &plan, s.episodes[0].block, false)).unwrap();
        // Every number in the trial's data is one a double holds exactly.
        fn doubles(v: &serde_json::Value) -> bool {
            match v {
                serde_json::Value::Number(n) => n.as_u64().is_none_or(|u| u < 1 << 53),
                serde_json::Value::Array(a) => a.iter().all(doubles),
                serde_json::Value::Object(o) => o.values().all(doubles),
                _ => true,
            }
        }
        assert!(doubles(&t));
        let json = export(&s, &plan, &[]);
        assert_eq!(sessions(&json).unwrap()[0].episodes[0].seed, (1 << 60) + 1);
    }

    #[test]
    fn a_forged_or_foreign_export_is_refused_by_name() {
        let s = session("J2", 1, 2);
        let plan = Plan::new(&s.study, s.participant_number);
        let mut trials: Vec<serde_json::Value> =
            serde_json::from_str(&export(&s, &plan, &[])).unwrap();
        // Another record of a flown episode: refused, naming the trial.
        let mut forged = trials[2].clone();
        let mut piece: serde_json::Value =
            serde_json::from_str(forged["sa_piece"].as_str().unwrap()).unwrap();
        piece["episodes"][0]["return_general"] = 999.0.into();
        forged["sa_piece"] = piece.to_string().into();
        trials.push(forged);
        let e = sessions(&serde_json::to_string(&trials).unwrap())
            .unwrap_err()
            .to_string();
        assert!(e.contains("trial_index 2") && e.contains("episode"), "{e}");
        // An export without the plugin's trials, or not an export at all.
        let e = sessions(r#"[{"trial_type": "survey-likert", "trial_index": 0}]"#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no shared-autonomy trial"), "{e}");
        assert!(!is_export(&serde_json::to_string(&vec![s]).unwrap()));
        assert!(sessions("{").is_err());
    }
}
