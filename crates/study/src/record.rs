//! The session record: everything one participant's visit produced, in a documented,
//! versioned schema (`docs/study-schema.md`), exported as JSON (everything) and CSV (one row
//! per episode).
//!
//! Contract: [`Session::parse`] accepts only this schema version and refuses a record whose
//! parts disagree (a trajectory shorter than its episode, an episode in a block the plan
//! lacks), naming the first problem; it never repairs or drops data.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use super::StudyError;
use super::definition::{Condition, Counterbalance, StudyDef};
use super::plan::BlockKind;
use sa_episode::episode::{EpisodeRecord, Trajectory};
use sa_sim::Outcome;

/// The version this build writes. Bump on any change to the fields below, and describe the
/// change in the schema document's changelog (`docs/study-schema.md`).
pub const SCHEMA_VERSION: u32 = 3;

/// The oldest version this build reads: version 2 only added fields, each read as its
/// default where a version 1 record lacks it.
pub const OLDEST_READ: u32 = 1;

/// Ids a recruitment platform passed in the URL.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Platform {
    pub prolific_pid: Option<String>,
    pub study_id: Option<String>,
    pub session_id: Option<String>,
}

/// Where a session's participant number (its counterbalancing order) came from.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NumberSource {
    /// `number=` in the link.
    Link,
    /// The receiver's `/assign` counter (balanced over participants).
    Receiver,
    /// A hash of the participant id (no `assign_url`).
    #[default]
    Hash,
    /// A hash, because the study's `assign_url` failed.
    HashAfterAssignFailed { error: String },
}

/// The participant's browser, measured when the first block starts.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Environment {
    pub user_agent: String,
    pub window_width: u32,
    pub window_height: u32,
    pub device_pixel_ratio: f64,
    /// Median display refresh rate over the frames measured before the first block.
    pub refresh_hz: f64,
    /// The graphics backend: WebGPU or WebGL2 (records made before this wording say
    /// BrowserWebGpu or Gl).
    pub backend: String,
    pub fullscreen: bool,
}

/// One finished episode.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EpisodeLog {
    pub study: String,
    pub participant: String,
    pub block: usize,
    pub block_kind: BlockKind,
    pub condition: Condition,
    /// Index within the block.
    pub episode: u32,
    pub seed: u64,
    /// The study's alpha (steps record the alpha actually used).
    pub alpha: f32,
    pub outcome: Outcome,
    pub success: bool,
    pub crash: bool,
    pub return_general: f64,
    pub return_feedback: f64,
    pub length: u32,
    pub overrides: u32,
    pub started_at_ms: f64,
    pub ended_at_ms: f64,
    /// Simulated time over the page's time across the episode's steps (1.0: real time; below
    /// it the display dropped more frames than the clock could catch up). `None` for an
    /// episode of under two steps, and in records made before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub realtime: Option<f64>,
    /// Whether the copilot learned from this episode (stored its transitions and trains on
    /// them before the next episode): the study's `learn_in` for this block's condition.
    #[serde(default)]
    pub learned: bool,
    /// The copilot's count of training updates when the episode ended, before its own
    /// training: the next episode's count less this one is what this episode's training
    /// made. `None` without a copilot and in records made before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub copilot_updates: Option<u64>,
    /// How control was shared (`equation3`, `intervention`, ...): `None` without a copilot
    /// and in records made before it existed (those shared by equation 3). Every step's
    /// override flag is in the trajectory (`overrode`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sharing: Option<sa_agent::sharing::SharingRule>,
    /// The input devices that held a control during the episode (`keyboard`, `gamepad`,
    /// `touch`); empty when nothing was held, and in records made before it existed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub devices: Vec<super::definition::Device>,
    /// How long this episode's start waited, after the study's pause, for the copilot's
    /// training on the episode before it (the page trains in a worker and the next episode
    /// never starts before that training is done, so the copilot it flies is a function of
    /// the record, not of the device). 0 when the training ended inside the pause; `None`
    /// in a study whose copilot never learns and in records made before it existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub learner_wait_ms: Option<f64>,
    pub trajectory: Trajectory,
}

impl EpisodeLog {
    /// The log of a finished game episode played as `episode` of `block`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        study: &StudyDef,
        participant: &str,
        block: &super::plan::Block,
        episode: u32,
        r: &EpisodeRecord,
        trajectory: Trajectory,
        started_at_ms: f64,
        ended_at_ms: f64,
    ) -> EpisodeLog {
        EpisodeLog {
            study: study.id.clone(),
            participant: participant.to_string(),
            block: block.index,
            block_kind: block.kind,
            condition: block.condition,
            episode,
            seed: r.seed,
            alpha: study.alpha,
            outcome: r.outcome,
            success: r.success,
            crash: r.crash,
            return_general: r.return_general,
            return_feedback: r.return_feedback,
            length: r.steps,
            overrides: r.overrides,
            started_at_ms,
            ended_at_ms,
            realtime: realtime_factor(&trajectory, study.scene.spec().fps),
            learned: false,
            copilot_updates: None,
            sharing: None,
            devices: Vec::new(),
            learner_wait_ms: None,
            trajectory,
        }
    }
}

/// Simulated over wall time across a trajectory's steps, from its page clock (`t_ms`).
pub fn realtime_factor(t: &Trajectory, fps: u32) -> Option<f64> {
    let (first, last) = (t.t_ms.first()?, t.t_ms.last()?);
    let wall = last - first;
    (t.t_ms.len() >= 2 && wall > 0.0)
        .then(|| (t.t_ms.len() - 1) as f64 * 1000.0 / f64::from(fps) / wall)
}

/// The scene's own episode limit, when the study sets none.
fn default_max_steps(scene: sa_sim::SceneKind) -> u32 {
    match scene {
        sa_sim::SceneKind::Lander => sa_sim::LanderConfig::default().max_steps,
        sa_sim::SceneKind::Quadrotor => sa_sim::QuadrotorConfig::default().max_steps,
    }
}

/// A fresh session token (see [`Session::token`]): 128 bits from the system's cryptographic
/// generator (`crypto.getRandomValues` in the page), as 32 lowercase hex digits.
pub fn new_token() -> Result<String, getrandom::Error> {
    let mut b = [0u8; 16];
    getrandom::fill(&mut b)?;
    Ok(b.iter().map(|x| format!("{x:02x}")).collect())
}

/// Whether `t` has a session token's form: 32 lowercase hexadecimal digits (128 bits).
pub fn is_token(t: &str) -> bool {
    t.len() == 32
        && t.bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

fn cut(s: &str) -> String {
    s.chars().take(80).collect()
}

/// Letters, digits, '-', '_' and '.' kept, anything else '_': ids as file names.
pub fn file_safe(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Answers to one questionnaire.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Answers {
    /// The block it followed; `None` for the final questionnaire.
    pub after_block: Option<usize>,
    pub condition: Option<Condition>,
    /// Wall-clock time (ISO 8601) it was submitted.
    pub at: String,
    pub likert: BTreeMap<String, u8>,
    pub text: BTreeMap<String, String>,
}

/// The copilot's weights at the end of an assisted block.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CopilotSnapshot {
    pub block: usize,
    pub updates: u64,
    /// The safetensors body (with its JSON record embedded), base64.
    pub safetensors_base64: String,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Session {
    pub schema_version: u32,
    /// The program that recorded it (crate version).
    pub app_version: String,
    /// `study id/participant`: one record per participant and study.
    pub session_id: String,
    /// The study as run, URL overrides applied.
    pub study: StudyDef,
    pub participant: String,
    pub participant_number: u64,
    pub platform: Platform,
    pub counterbalance: Counterbalance,
    /// The condition blocks' order for this participant.
    pub order: Vec<Condition>,
    pub started_at: String,
    pub consented_at: Option<String>,
    pub instructed_at: Option<String>,
    pub completed_at: Option<String>,
    /// How many times the page was (re)opened on this session.
    pub visits: u32,
    /// Where the participant number came from: the link, the receiver's balanced counter,
    /// or a hash of the participant id (also when the receiver could not be reached).
    #[serde(default)]
    pub number_source: NumberSource,
    /// The link said `pilot=1`: a researcher's try-out, reported apart by the analysis.
    #[serde(default)]
    pub pilot_run: bool,
    /// The link said `preview=1`: a researcher trying a study at its shortest (see
    /// [`crate::StudyDef::previewed`]). Never uploaded; the receiver and `sa analyze`
    /// refuse it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub preview: bool,
    /// Flown by a simulated participant in a native rehearsal (`sa rehearse`): the model and
    /// its parameters. Never a person's: the receiver refuses it, and `sa analyze` never
    /// analyses rehearsed sessions together with people's.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rehearsal: Option<String>,
    /// The session's secret: 32 lowercase hex digits the page draws from the browser's
    /// cryptographic generator when the session starts, kept with the session and sent with
    /// every piece. The receiver binds a session's pieces to it, so a stranger who knows a
    /// participant id can neither add to, replace nor pre-claim that participant's session;
    /// a second browser for the same participant makes a session of its own. `None` in
    /// records made before it existed (the receiver refuses those).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub token: Option<String>,
    pub environment: Option<Environment>,
    pub episodes: Vec<EpisodeLog>,
    pub answers: Vec<Answers>,
    pub copilots: Vec<CopilotSnapshot>,
}

impl Session {
    pub fn id_for(study: &str, participant: &str) -> String {
        format!("{study}/{participant}")
    }

    pub fn new(
        study: StudyDef,
        participant: String,
        participant_number: u64,
        platform: Platform,
        started_at: String,
    ) -> Session {
        let order = super::plan::order(&study, participant_number);
        Session {
            schema_version: SCHEMA_VERSION,
            app_version: env!("CARGO_PKG_VERSION").to_string(),
            session_id: Session::id_for(&study.id, &participant),
            counterbalance: study.counterbalance,
            study,
            participant,
            participant_number,
            platform,
            order,
            started_at,
            consented_at: None,
            instructed_at: None,
            completed_at: None,
            visits: 1,
            number_source: NumberSource::Hash,
            pilot_run: false,
            preview: false,
            rehearsal: None,
            token: None,
            environment: None,
            episodes: Vec::new(),
            answers: Vec::new(),
            copilots: Vec::new(),
        }
    }

    /// Reads one exported session, refusing other schema versions and inconsistent records.
    pub fn parse(json: &str) -> Result<Session, StudyError> {
        unique(json)?;
        let version: VersionOnly = serde_json::from_str(json).map_err(not_json)?;
        version.check()?;
        let s: Session =
            serde_json::from_str(json).map_err(|e| StudyError::Record(e.to_string()))?;
        s.check()?;
        Ok(s)
    }

    pub fn from_value(value: serde_json::Value) -> Result<Session, StudyError> {
        VersionOnly {
            schema_version: value.get("schema_version").cloned(),
        }
        .check()?;
        let s: Session =
            serde_json::from_value(value).map_err(|e| StudyError::Record(e.to_string()))?;
        s.check()?;
        Ok(s)
    }

    /// The consistency checks [`Session::parse`] runs (for a record assembled from parts).
    pub fn check(&self) -> Result<(), StudyError> {
        self.study.validate()?;
        if self.session_id != Session::id_for(&self.study.id, &self.participant) {
            return Err(StudyError::Record(format!(
                "the session id '{}' is not the study's id and the participant's ('{}')",
                cut(&self.session_id),
                cut(&Session::id_for(&self.study.id, &self.participant))
            )));
        }
        if let Some(t) = &self.token
            && !is_token(t)
        {
            return Err(StudyError::Record(
                "the session token is not 32 lowercase hexadecimal digits".into(),
            ));
        }
        let plan = super::plan::Plan::new(&self.study, self.participant_number);
        if plan.order != self.order {
            return Err(StudyError::Record(format!(
                "the recorded order {:?} is not the study's order for participant number {}",
                self.order, self.participant_number
            )));
        }
        for (i, e) in self.episodes.iter().enumerate() {
            let bad = |m: String| StudyError::Record(format!("episode record {}: {m}", i + 1));
            let block = plan
                .blocks
                .get(e.block)
                .ok_or_else(|| bad(format!("block {} is not in the plan", e.block)))?;
            if block.condition != e.condition || block.kind != e.block_kind {
                return Err(bad(format!(
                    "block {} is {:?} {}, the record says {:?} {}",
                    e.block,
                    block.kind,
                    block.condition.name(),
                    e.block_kind,
                    e.condition.name()
                )));
            }
            if e.episode >= block.episodes {
                return Err(bad(format!(
                    "episode {} of block {} is past the block's {} episodes",
                    e.episode, e.block, block.episodes
                )));
            }
            let limit = self
                .study
                .max_episode_steps
                .unwrap_or_else(|| default_max_steps(self.study.scene));
            if e.length > limit {
                return Err(bad(format!(
                    "{} steps, past the study's limit of {limit}",
                    e.length
                )));
            }
            e.trajectory
                .check(e.length as usize)
                .map_err(|t| bad(t.to_string()))?;
        }
        Ok(())
    }

    /// The key copies of one session share: the study, the participant and the session's
    /// token. Two browsers of one participant are two sessions.
    pub fn key(&self) -> (String, String, Option<String>) {
        (
            self.study.id.clone(),
            self.participant.clone(),
            self.token.clone(),
        )
    }

    /// One row per episode, for spreadsheets (quoting by the `csv` crate; the guard against
    /// formulas, [`csv_cell`], is ours: no CSV writer knows what a spreadsheet will run).
    pub fn csv(sessions: &[Session]) -> String {
        let mut out = csv::Writer::from_writer(Vec::new());
        let header = [
            "study",
            "participant",
            "participant_number",
            "block",
            "block_kind",
            "condition",
            "episode",
            "seed",
            "alpha",
            "outcome",
            "success",
            "crash",
            "return_general",
            "return_feedback",
            "length",
            "overrides",
            "action_changes",
            "keys_held_steps",
            "started_at_ms",
            "ended_at_ms",
        ];
        out.write_record(header).expect("writing to memory");
        for s in sessions {
            for e in &s.episodes {
                let kind = match e.block_kind {
                    BlockKind::Practice => "practice",
                    BlockKind::Test => "test",
                };
                let cells = [
                    csv_cell(&e.study),
                    csv_cell(&e.participant),
                    s.participant_number.to_string(),
                    e.block.to_string(),
                    kind.into(),
                    e.condition.name().into(),
                    e.episode.to_string(),
                    e.seed.to_string(),
                    e.alpha.to_string(),
                    e.outcome.name().into(),
                    u8::from(e.success).to_string(),
                    u8::from(e.crash).to_string(),
                    format!("{:.4}", e.return_general),
                    format!("{:.4}", e.return_feedback),
                    e.length.to_string(),
                    e.overrides.to_string(),
                    e.trajectory.action_changes().to_string(),
                    e.trajectory
                        .keys
                        .iter()
                        .filter(|k| **k != 0)
                        .count()
                        .to_string(),
                    format!("{:.1}", e.started_at_ms),
                    format!("{:.1}", e.ended_at_ms),
                ];
                out.write_record(&cells).expect("writing to memory");
            }
        }
        let bytes = out.into_inner().expect("writing to memory");
        String::from_utf8(bytes).expect("every cell is text")
    }
}

/// A text cell for spreadsheets: a cell a spreadsheet could run as a formula is prefixed with
/// `'` so it stays text (the writer quotes it where it must). A participant id comes from the
/// URL, so every line of the cell is looked at past its leading blanks and quotes, not only
/// the first character: `=`, `+`, `-`, `@`, tab or carriage return there makes it a formula.
fn csv_cell(s: &str) -> String {
    let formula = s.split('\n').any(|line| {
        line.trim_start_matches([' ', '"', '\''])
            .starts_with(['=', '+', '-', '@', '\t', '\r'])
    }) || s.starts_with(['\t', '\r']);
    if formula {
        format!("'{s}")
    } else {
        s.to_string()
    }
}

/// Reads an export file: one session, or a list of sessions (the researcher page's "export
/// all"). Every session must parse; the error names the first that does not.
pub fn parse_export(json: &str) -> Result<Vec<Session>, StudyError> {
    // Typed all the way: a 100 MiB upload once went through a `serde_json::Value` (1.75 GB).
    if json.trim_start().starts_with('[') {
        unique(json)?;
        let versions: Vec<VersionOnly> = serde_json::from_str(json).map_err(not_json)?;
        for (i, v) in versions.iter().enumerate() {
            v.check()
                .map_err(|e| StudyError::Record(format!("session {}: {e}", i + 1)))?;
        }
        let sessions: Vec<Session> =
            serde_json::from_str(json).map_err(|e| StudyError::Record(e.to_string()))?;
        for (i, s) in sessions.iter().enumerate() {
            s.check()
                .map_err(|e| StudyError::Record(format!("session {}: {e}", i + 1)))?;
        }
        Ok(sessions)
    } else {
        Ok(vec![Session::parse(json)?])
    }
}

/// Repeated keys refused ([`super::json`]); text that is not JSON named as such.
fn unique(json: &str) -> Result<(), StudyError> {
    super::json::unique_keys(json).map_err(|e| {
        if e.is_data() {
            StudyError::Record(e.to_string())
        } else {
            not_json(e)
        }
    })
}

fn not_json(e: serde_json::Error) -> StudyError {
    StudyError::Record(format!(
        "not JSON ({e}); a file cut short by an interrupted download looks like this"
    ))
}

/// A record's schema version alone; serde skips the rest without building it, so the
/// version is known before the record is read for real (whose errors would otherwise name
/// a field of another version).
#[derive(Deserialize)]
struct VersionOnly {
    schema_version: Option<serde_json::Value>,
}

impl VersionOnly {
    fn check(&self) -> Result<(), StudyError> {
        let found = self
            .schema_version
            .as_ref()
            .and_then(serde_json::Value::as_u64)
            .ok_or_else(|| StudyError::Record("no schema_version field".into()))?;
        if !(u64::from(OLDEST_READ)..=u64::from(SCHEMA_VERSION)).contains(&found) {
            return Err(StudyError::SchemaVersion {
                found: found as u32,
                expected: SCHEMA_VERSION,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::session;

    #[test]
    fn fresh_tokens_have_the_token_form_and_differ() {
        let (a, b) = (new_token().unwrap(), new_token().unwrap());
        assert!(is_token(&a) && is_token(&b));
        assert_ne!(a, b);
    }

    #[test]
    fn a_session_round_trips_through_json() {
        let s = session("P1", 1, 2);
        let json = serde_json::to_string(&s).unwrap();
        assert_eq!(Session::parse(&json).unwrap(), s);
        let many = serde_json::to_string(&vec![s.clone(), session("P2", 2, 2)]).unwrap();
        assert_eq!(parse_export(&many).unwrap().len(), 2);
    }

    #[test]
    fn truncated_and_inconsistent_records_are_refused() {
        let s = session("P1", 1, 2);
        let json = serde_json::to_string(&s).unwrap();
        let cut = &json[..json.len() / 2];
        let e = Session::parse(cut).unwrap_err().to_string();
        assert!(e.contains("cut short"), "{e}");
        let mut v: serde_json::Value = serde_json::from_str(&json).unwrap();
        v["schema_version"] = (SCHEMA_VERSION + 1).into();
        assert_eq!(
            Session::from_value(v.clone()).unwrap_err(),
            StudyError::SchemaVersion {
                found: SCHEMA_VERSION + 1,
                expected: SCHEMA_VERSION
            }
        );
        // Version 1 only lacked fields that read as their defaults.
        v["schema_version"] = 1.into();
        assert!(Session::from_value(v.clone()).is_ok());
        v["episodes"][0]["trajectory"]["keys"] = serde_json::json!([1]);
        let e = Session::from_value(v.clone()).unwrap_err().to_string();
        assert!(e.contains("episode record 1") && e.contains("keys"), "{e}");
        let mut w: serde_json::Value = serde_json::from_str(&json).unwrap();
        w["episodes"][1]["block"] = 9.into();
        assert!(
            Session::from_value(w)
                .unwrap_err()
                .to_string()
                .contains("block 9")
        );
        let mut o: serde_json::Value = serde_json::from_str(&json).unwrap();
        o["order"] = serde_json::json!(["copilot"]);
        assert!(
            Session::from_value(o)
                .unwrap_err()
                .to_string()
                .contains("order")
        );
    }

    #[test]
    fn csv_has_one_row_per_episode_and_quotes_what_needs_it() {
        let mut s = session("P,1", 1, 2);
        for e in &mut s.episodes {
            e.participant = "P,1".into();
        }
        let csv = Session::csv(&[s.clone()]);
        let lines: Vec<&str> = csv.lines().collect();
        assert_eq!(lines.len(), 1 + s.episodes.len());
        assert!(lines[1].contains("\"P,1\""));
        let header_cells = lines[0].split(',').count();
        // The quoted cell holds one comma.
        assert_eq!(lines[1].split(',').count(), header_cells + 1);
        assert!(lines[1].contains(",practice,pilot,0,"));
    }

    /// A participant id from the URL reached spreadsheets as a formula.
    #[test]
    fn csv_cells_that_a_spreadsheet_would_run_stay_text() {
        // The cell as the file holds it: guarded, then quoted by the writer.
        let csv_cell = |s: &str| {
            let mut w = csv::Writer::from_writer(Vec::new());
            w.write_record([super::csv_cell(s)]).unwrap();
            let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
            text.strip_suffix('\n').unwrap().to_string()
        };
        assert_eq!(csv_cell("=HYPERLINK(\"x\")"), "\"'=HYPERLINK(\"\"x\"\")\"");
        assert_eq!(csv_cell("+1"), "'+1");
        assert_eq!(csv_cell("@SUM(A1)"), "'@SUM(A1)");
        assert_eq!(csv_cell("P-1"), "P-1");
        // Past the first character: leading blanks, a quote, a later line.
        assert_eq!(csv_cell(" =1+1"), "' =1+1");
        assert_eq!(csv_cell("\"=1"), "\"'\"\"=1\"");
        assert_eq!(
            csv_cell("P1\n=cmd|' /C calc'!A0"),
            "\"'P1\n=cmd|' /C calc'!A0\""
        );
        let csv = Session::csv(&[session("-2+3", 1, 1)]);
        assert!(csv.lines().nth(1).unwrap().contains(",'-2+3,"), "{csv}");
    }
}
