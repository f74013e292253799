//! The study definition: one small JSON file per study in `assets/studies/`, every field of
//! which a URL parameter of the same name may override.
//!
//! Contract: [`StudyDef::parse`] and [`StudyDef::with_params`] either return a definition
//! that passed [`StudyDef::validate`] or an error naming the field or parameter; nothing
//! half-applied escapes. Unknown fields and unknown URL parameters are refused (a typo in a
//! researcher's URL must not silently run a different study), except the parameters that
//! recruitment platforms add.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use super::{StudyError, field};
use crate::sim::SceneKind;

/// Who flies in a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Condition {
    /// The participant alone.
    Pilot,
    /// The participant with the copilot (control shared at the study's alpha).
    PilotCopilot,
    /// The copilot alone; the participant watches.
    Copilot,
}

impl Condition {
    pub const ALL: [Condition; 3] = [
        Condition::Pilot,
        Condition::PilotCopilot,
        Condition::Copilot,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Condition::Pilot => "pilot",
            Condition::PilotCopilot => "pilot-copilot",
            Condition::Copilot => "copilot",
        }
    }

    /// What the participant is told the block is.
    pub fn label(self) -> &'static str {
        match self {
            Condition::Pilot => "You fly alone",
            Condition::PilotCopilot => "You fly with the assistant",
            Condition::Copilot => "The assistant flies alone (watch)",
        }
    }

    pub fn assisted(self) -> bool {
        self != Condition::Pilot
    }
}

impl std::str::FromStr for Condition {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Condition::ALL
            .into_iter()
            .find(|c| c.name() == s.trim())
            .ok_or_else(|| {
                format!("unknown condition '{s}' (expected pilot, pilot-copilot or copilot)")
            })
    }
}

/// How the order of the condition blocks is chosen from the participant number.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Counterbalance {
    /// Balanced Latin square (Williams design): each condition precedes every other equally
    /// often over a full set of rows (n rows for an even count of conditions, 2n for odd).
    Latin,
    /// The listed order for even participant numbers, reversed for odd ones.
    Alternate,
    /// The listed order for everyone.
    Fixed,
}

impl Counterbalance {
    pub fn name(self) -> &'static str {
        match self {
            Counterbalance::Latin => "latin",
            Counterbalance::Alternate => "alternate",
            Counterbalance::Fixed => "fixed",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ItemKind {
    /// A 7-point agreement scale, answered 1 (low label) to 7 (high label).
    Likert7,
    /// Free text.
    Text,
}

/// One questionnaire item.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Item {
    pub id: String,
    pub text: String,
    pub kind: ItemKind,
    #[serde(default = "default_low")]
    pub low: String,
    #[serde(default = "default_high")]
    pub high: String,
    /// Whether the participant must answer before going on (free text never is).
    #[serde(default = "yes")]
    pub required: bool,
}

fn default_low() -> String {
    "Strongly disagree".into()
}
fn default_high() -> String {
    "Strongly agree".into()
}
fn yes() -> bool {
    true
}

/// Where the finished session is sent. Nothing is sent anywhere unless a study names this.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Upload {
    /// An http(s) URL that accepts a POST of the session JSON (`sa receive` is one).
    pub url: String,
    /// Tries before the participant is offered the download instead (backoff 1 s, 2 s, 4 s...).
    #[serde(default = "default_attempts")]
    pub attempts: u32,
}

fn default_attempts() -> u32 {
    5
}

/// A study, as the researcher writes it. Defaults are the paper's Lunar Lander protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyDef {
    /// Names the study in records and storage keys: letters, digits, '-', '_' or '.'.
    pub id: String,
    #[serde(default)]
    pub title: String,
    #[serde(default = "lander")]
    pub scene: SceneKind,
    /// The condition blocks, in the order counterbalancing starts from.
    #[serde(default = "default_conditions")]
    pub conditions: Vec<Condition>,
    #[serde(default = "default_counterbalance")]
    pub counterbalance: Counterbalance,
    /// Who flies the practice block.
    #[serde(default = "pilot")]
    pub practice_condition: Condition,
    #[serde(default = "twenty")]
    pub practice_episodes: u32,
    #[serde(default = "thirty")]
    pub episodes_per_condition: u32,
    /// Tolerance of the control-sharing rule while a key is held (0 while none is).
    #[serde(default = "default_alpha")]
    pub alpha: f32,
    /// The copilot to start from: `shipped`, or the address of a `.safetensors` file
    /// (relative to the page) exported by the page or `sa train-copilot`.
    #[serde(default = "shipped")]
    pub copilot: String,
    /// Whether the copilot keeps learning from the participant's assisted episodes.
    #[serde(default = "yes")]
    pub learn_online: bool,
    #[serde(default = "ten")]
    pub pause_between_blocks_s: f32,
    #[serde(default = "one")]
    pub pause_between_episodes_s: f32,
    /// Ends an episode as a timeout after this many ticks (the scene's own limit if absent).
    #[serde(default)]
    pub max_episode_steps: Option<u32>,
    /// Base of every episode seed; each block and episode derives its own from it.
    #[serde(default)]
    pub seed: u64,
    #[serde(default = "default_consent")]
    pub consent: String,
    #[serde(default = "default_instructions")]
    pub instructions: String,
    /// Asked after every block the participant flew with the copilot.
    #[serde(default = "default_block_questions")]
    pub block_questions: Vec<Item>,
    /// Asked once, at the end.
    #[serde(default = "default_final_questions")]
    pub final_questions: Vec<Item>,
    /// Shown on the completion screen.
    #[serde(default)]
    pub completion_code: Option<String>,
    /// Where the completion screen sends the participant (after the upload is confirmed).
    #[serde(default)]
    pub completion_url: Option<String>,
    #[serde(default)]
    pub upload: Option<Upload>,
}

fn lander() -> SceneKind {
    SceneKind::Lander
}
fn default_conditions() -> Vec<Condition> {
    vec![
        Condition::Pilot,
        Condition::PilotCopilot,
        Condition::Copilot,
    ]
}
fn default_counterbalance() -> Counterbalance {
    Counterbalance::Latin
}
fn pilot() -> Condition {
    Condition::Pilot
}
fn twenty() -> u32 {
    20
}
fn thirty() -> u32 {
    30
}
fn default_alpha() -> f32 {
    0.6
}
fn shipped() -> String {
    "shipped".into()
}
fn ten() -> f32 {
    10.0
}
fn one() -> f32 {
    1.0
}
fn default_consent() -> String {
    "This study is about flying a simulated spacecraft with and without an automated assistant. \
     It takes about 30 minutes. Your key presses and the game's state are recorded with a \
     participant identifier, not your name. You may stop at any time by closing the page."
        .into()
}
fn default_instructions() -> String {
    "Land the spacecraft gently between the two flags. You will first practise alone, then fly \
     in blocks: alone, with an assistant that shares control, and watching the assistant fly \
     alone. While you hold no key the assistant flies; while you hold one, it follows you as \
     far as it judges safe."
        .into()
}
fn likert(id: &str, text: &str) -> Item {
    Item {
        id: id.into(),
        text: text.into(),
        kind: ItemKind::Likert7,
        low: default_low(),
        high: default_high(),
        required: true,
    }
}
fn free_text(id: &str, text: &str) -> Item {
    Item {
        id: id.into(),
        text: text.into(),
        kind: ItemKind::Text,
        low: String::new(),
        high: String::new(),
        required: false,
    }
}
fn default_block_questions() -> Vec<Item> {
    vec![
        likert("helpful", "The assistant helped me land."),
        likert("control", "I felt in control of the spacecraft."),
        likert("consistent", "The assistant behaved consistently."),
        likert(
            "predictable",
            "I could predict what the assistant would do.",
        ),
        free_text("comments", "Anything else about this block?"),
    ]
}
fn default_final_questions() -> Vec<Item> {
    vec![
        likert(
            "prefer_assisted",
            "I preferred flying with the assistant to flying alone.",
        ),
        free_text("comments", "Any comments about the study?"),
    ]
}

/// URL parameters that recruitment platforms or the page itself use; never refused.
pub const PASS_THROUGH_PARAMS: [&str; 7] = [
    "study",
    "participant",
    "number",
    "PROLIFIC_PID",
    "STUDY_ID",
    "SESSION_ID",
    "researcher",
];

/// Short URL names for the fields researchers change most; every field also answers to
/// its own name.
const ALIASES: [(&str, &str); 6] = [
    ("practice", "practice_episodes"),
    ("episodes", "episodes_per_condition"),
    ("pause_blocks", "pause_between_blocks_s"),
    ("pause_episodes", "pause_between_episodes_s"),
    ("max_steps", "max_episode_steps"),
    ("upload_url", "upload"),
];

impl StudyDef {
    /// Reads and validates a study file.
    pub fn parse(json: &str) -> Result<StudyDef, StudyError> {
        let def: StudyDef =
            serde_json::from_str(json).map_err(|e| StudyError::StudyJson(e.to_string()))?;
        def.validate()?;
        Ok(def)
    }

    /// Applies URL parameter overrides, one at a time so that an error names its parameter.
    /// `order=a,b,c` fixes the condition order (and sets `counterbalance` to `fixed`);
    /// list fields take comma-separated values; questionnaire fields take JSON.
    pub fn with_params(&self, params: &[(String, String)]) -> Result<StudyDef, StudyError> {
        let mut value = serde_json::to_value(self).expect("a study serializes");
        let names: Vec<String> = value
            .as_object()
            .expect("a study is an object")
            .keys()
            .cloned()
            .collect();
        for (name, raw) in params {
            if PASS_THROUGH_PARAMS.contains(&name.as_str())
                || name.starts_with("utm_")
                || name == "order"
            {
                continue;
            }
            let key = ALIASES
                .iter()
                .find(|(a, _)| a == name)
                .map_or(name.as_str(), |(_, f)| f);
            if !names.iter().any(|n| n == key) {
                return Err(StudyError::Param {
                    name: name.clone(),
                    message: format!(
                        "not a study field (fields: {}; platform parameters: {})",
                        names.join(", "),
                        PASS_THROUGH_PARAMS.join(", ")
                    ),
                });
            }
            let param_err = |message: String| StudyError::Param {
                name: name.clone(),
                message,
            };
            let new = param_value(key, raw).map_err(param_err)?;
            let mut candidate = value.clone();
            candidate[key] = new;
            let def: StudyDef = serde_json::from_value(candidate.clone())
                .map_err(|e| param_err(format!("'{raw}' does not fit: {e}")))?;
            def.validate().map_err(|e| param_err(e.to_string()))?;
            value = candidate;
        }
        let mut def: StudyDef = serde_json::from_value(value).expect("checked above");
        if let Some((_, order)) = params.iter().find(|(n, _)| n == "order") {
            let list = parse_conditions(order).map_err(|message| StudyError::Param {
                name: "order".into(),
                message,
            })?;
            def.conditions = list;
            def.counterbalance = Counterbalance::Fixed;
            def.validate().map_err(|e| StudyError::Param {
                name: "order".into(),
                message: e.to_string(),
            })?;
        }
        Ok(def)
    }

    pub fn validate(&self) -> Result<(), StudyError> {
        if self.id.is_empty()
            || !self
                .id
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(field(
                "id",
                format!(
                    "'{}' must be letters, digits, '-', '_' or '.', and not empty",
                    self.id
                ),
            ));
        }
        if self.conditions.is_empty() {
            return Err(field("conditions", "at least one condition is needed"));
        }
        for (i, c) in self.conditions.iter().enumerate() {
            if self.conditions[..i].contains(c) {
                return Err(field(
                    "conditions",
                    format!("'{}' is listed twice", c.name()),
                ));
            }
        }
        if self.episodes_per_condition == 0 || self.episodes_per_condition > 1000 {
            return Err(field(
                "episodes_per_condition",
                format!("{} is not in 1..=1000", self.episodes_per_condition),
            ));
        }
        if self.practice_episodes > 1000 {
            return Err(field(
                "practice_episodes",
                format!("{} is over 1000", self.practice_episodes),
            ));
        }
        if !(0.0..=1.0).contains(&self.alpha) {
            return Err(field("alpha", format!("{} is outside [0, 1]", self.alpha)));
        }
        for (name, v) in [
            ("pause_between_blocks_s", self.pause_between_blocks_s),
            ("pause_between_episodes_s", self.pause_between_episodes_s),
        ] {
            if !(0.0..=600.0).contains(&v) {
                return Err(field(name, format!("{v} s is outside 0..=600")));
            }
        }
        if let Some(m) = self.max_episode_steps
            && !(10..=100_000).contains(&m)
        {
            return Err(field(
                "max_episode_steps",
                format!("{m} is outside 10..=100000"),
            ));
        }
        if self.copilot != "shipped" && !self.copilot.ends_with(".safetensors") {
            return Err(field(
                "copilot",
                format!(
                    "'{}' must be 'shipped' or the address of a .safetensors file",
                    self.copilot
                ),
            ));
        }
        for (name, items) in [
            ("block_questions", &self.block_questions),
            ("final_questions", &self.final_questions),
        ] {
            for (i, item) in items.iter().enumerate() {
                if item.id.is_empty() || item.text.trim().is_empty() {
                    return Err(field(
                        name,
                        format!("item {} needs an id and a text", i + 1),
                    ));
                }
                if items[..i].iter().any(|o| o.id == item.id) {
                    return Err(field(name, format!("item id '{}' is used twice", item.id)));
                }
            }
        }
        if let Some(url) = &self.completion_url
            && !is_http(url)
        {
            return Err(field(
                "completion_url",
                format!("'{url}' is not an http(s) address"),
            ));
        }
        if let Some(up) = &self.upload {
            if !is_http(&up.url) {
                return Err(field(
                    "upload",
                    format!("'{}' is not an http(s) address", up.url),
                ));
            }
            if !(1..=20).contains(&up.attempts) {
                return Err(field(
                    "upload",
                    format!("attempts {} is outside 1..=20", up.attempts),
                ));
            }
        }
        Ok(())
    }
}

fn is_http(url: &str) -> bool {
    (url.starts_with("https://") || url.starts_with("http://")) && url.len() > 8
}

fn parse_conditions(s: &str) -> Result<Vec<Condition>, String> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(str::parse)
        .collect()
}

/// A URL parameter's text as the JSON value of field `key`.
fn param_value(key: &str, raw: &str) -> Result<Value, String> {
    Ok(match key {
        "conditions" => serde_json::to_value(parse_conditions(raw)?).expect("serializes"),
        "upload" => {
            if raw.trim_start().starts_with('{') {
                serde_json::from_str(raw).map_err(|e| format!("not JSON: {e}"))?
            } else {
                serde_json::json!({ "url": raw })
            }
        }
        "block_questions" | "final_questions" => {
            serde_json::from_str(raw).map_err(|e| format!("expects a JSON list of items: {e}"))?
        }
        "completion_code" | "completion_url" | "id" | "title" | "copilot" | "consent"
        | "instructions" | "scene" | "counterbalance" | "practice_condition" => {
            if raw.is_empty() && matches!(key, "completion_code" | "completion_url") {
                Value::Null
            } else {
                Value::String(raw.to_string())
            }
        }
        "learn_online" => match raw {
            "true" | "1" | "yes" => Value::Bool(true),
            "false" | "0" | "no" => Value::Bool(false),
            _ => return Err(format!("'{raw}' is not true or false")),
        },
        _ => {
            if raw.is_empty() {
                Value::Null
            } else {
                let n: f64 = raw
                    .parse()
                    .map_err(|_| format!("'{raw}' is not a number"))?;
                serde_json::Number::from_f64(n)
                    .map(|num| {
                        if n.fract() == 0.0 && (0.0..9.0e15).contains(&n) {
                            Value::from(n as u64)
                        } else {
                            Value::Number(num)
                        }
                    })
                    .ok_or_else(|| format!("'{raw}' is not a finite number"))?
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper() -> StudyDef {
        StudyDef::parse(include_str!("../../assets/studies/lander-paper.json")).unwrap()
    }

    fn p(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
    }

    #[test]
    fn the_shipped_study_is_the_papers_protocol() {
        let d = paper();
        assert_eq!(d.practice_episodes, 20);
        assert_eq!(d.episodes_per_condition, 30);
        assert_eq!(d.alpha, 0.6);
        assert_eq!(d.scene, SceneKind::Lander);
        assert_eq!(d.copilot, "shipped");
        let q = StudyDef::parse(include_str!("../../assets/studies/quadrotor-paper.json")).unwrap();
        assert_eq!(q.scene, SceneKind::Quadrotor);
        assert_eq!(q.practice_episodes, 2);
        assert_eq!(q.episodes_per_condition, 20);
        assert_eq!(q.alpha, 1.0);
    }

    #[test]
    fn url_parameters_override_fields_by_name_and_alias() {
        let d = paper()
            .with_params(&p(&[
                ("practice", "1"),
                ("episodes_per_condition", "2"),
                ("alpha", "0.5"),
                ("conditions", "pilot,pilot-copilot"),
                ("upload_url", "http://127.0.0.1:9000/upload"),
                ("completion_code", "C0DE"),
                ("PROLIFIC_PID", "abc"),
                ("utm_source", "mail"),
            ]))
            .unwrap();
        assert_eq!(d.practice_episodes, 1);
        assert_eq!(d.episodes_per_condition, 2);
        assert_eq!(d.alpha, 0.5);
        assert_eq!(
            d.conditions,
            vec![Condition::Pilot, Condition::PilotCopilot]
        );
        assert_eq!(d.upload.unwrap().attempts, 5);
        assert_eq!(d.completion_code.as_deref(), Some("C0DE"));
        let fixed = paper()
            .with_params(&p(&[("order", "copilot,pilot,pilot-copilot")]))
            .unwrap();
        assert_eq!(fixed.counterbalance, Counterbalance::Fixed);
        assert_eq!(fixed.conditions[0], Condition::Copilot);
    }

    #[test]
    fn every_refused_parameter_is_named() {
        let cases = [
            ("alpha", "1.5"),
            ("alpha", "lots"),
            ("alhpa", "0.5"),
            ("episodes", "0"),
            ("conditions", "pilot,robot"),
            ("conditions", "pilot,pilot"),
            ("order", "pilot,driver"),
            ("scene", "submarine"),
            ("counterbalance", "random"),
            ("upload", "ftp://x"),
            ("completion_url", "javascript:alert(1)"),
            ("copilot", "weights.bin"),
            ("max_steps", "3"),
            ("pause_blocks", "-1"),
            ("block_questions", "[{\"id\": \"a\"}]"),
            ("learn_online", "maybe"),
        ];
        for (name, value) in cases {
            let before = paper();
            match before.with_params(&p(&[(name, value)])) {
                Err(StudyError::Param { name: n, message }) => {
                    assert_eq!(n, name, "{message}");
                    assert!(!message.is_empty());
                }
                other => panic!("{name}={value} was not refused: {other:?}"),
            }
            assert_eq!(before, paper(), "a refused parameter changed the study");
        }
    }

    #[test]
    fn refused_study_files_name_their_field() {
        let base: Value =
            serde_json::from_str(include_str!("../../assets/studies/lander-paper.json")).unwrap();
        let mutate = |k: &str, v: Value| {
            let mut b = base.clone();
            b[k] = v;
            b.to_string()
        };
        for (k, v, f) in [
            ("id", Value::from("has space"), "id"),
            ("conditions", serde_json::json!([]), "conditions"),
            ("alpha", Value::from(-0.1), "alpha"),
            (
                "final_questions",
                serde_json::json!([{"id": "a", "text": "x", "kind": "likert7"}, {"id": "a", "text": "y", "kind": "text"}]),
                "final_questions",
            ),
        ] {
            match StudyDef::parse(&mutate(k, v)) {
                Err(StudyError::Field { field, .. }) => assert_eq!(field, f),
                other => panic!("{k}: {other:?}"),
            }
        }
        assert!(matches!(
            StudyDef::parse(&mutate("typo_field", Value::from(1))),
            Err(StudyError::StudyJson(_))
        ));
        assert!(matches!(
            StudyDef::parse("{\"id\": \"x\""),
            Err(StudyError::StudyJson(_))
        ));
    }
}
