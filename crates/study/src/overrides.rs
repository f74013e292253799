//! URL overrides of a study definition: which parameters a link may carry, their short
//! names, and how each one's text becomes the field's value.
//!
//! Contract: a link may change only the fields the study file lists in `url_overrides`
//! (none by default); parameters are applied one at a time, so an error names its
//! parameter; the result is validated like a study file, and nothing is applied when
//! anything is refused.

use serde_json::Value;

use super::StudyError;
use super::definition::{Condition, Counterbalance, StudyDef, UnknownCondition};

/// URL parameters that recruitment platforms or the page itself use; never refused.
pub const PASS_THROUGH_PARAMS: [&str; 9] = [
    "study",
    "pilot",
    "preview",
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

/// Whether a link asks for a preview (`preview=1`; `preview=0` is no preview).
pub fn wants_preview(params: &[(String, String)]) -> bool {
    params
        .iter()
        .any(|(n, v)| n == "preview" && !v.is_empty() && v != "0")
}

impl StudyDef {
    /// The study at its shortest, for a researcher to try before sending the link: one
    /// practice episode (none if it has none), two episodes per condition block, and nothing
    /// that leaves the browser (no upload, no receiver numbers, no redirect). Any study may
    /// be previewed, locked or not; the session is marked as a preview.
    pub fn previewed(&self) -> StudyDef {
        let mut d = self.clone();
        d.practice_episodes = d.practice_episodes.min(1);
        d.episodes_per_condition = d.episodes_per_condition.min(2);
        d.upload = None;
        d.assign_url = None;
        d.completion_url = None;
        d.completion_code_from_receiver = false;
        d
    }

    /// Whether a link may change `field` of this study (its `url_overrides` name the field,
    /// its short name, or `*`; `order` opens the condition list and the counterbalancing).
    pub fn link_may_change(&self, field: &str) -> bool {
        self.url_overrides.iter().any(|o| {
            o == "*"
                || o == field
                || ALIASES.iter().any(|(a, f)| a == o && *f == field)
                || (o == "order" && (field == "conditions" || field == "counterbalance"))
        })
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
        let allowed = |key: &str, name: &str| {
            self.url_overrides
                .iter()
                .any(|o| o == "*" || o == key || o == name)
        };
        let locked = |name: &str, key: &str| StudyError::Param {
            name: name.to_string(),
            message: format!(
                "this study does not let a link change {key} (the study file's url_overrides \
                 lists what a link may change)"
            ),
        };
        for (name, raw) in params {
            if PASS_THROUGH_PARAMS.contains(&name.as_str()) || name.starts_with("utm_") {
                continue;
            }
            if name == "order" {
                if !allowed("order", "order") {
                    return Err(locked(name, "the condition order"));
                }
                continue;
            }
            let key = ALIASES
                .iter()
                .find(|(a, _)| a == name)
                .map_or(name.as_str(), |(_, f)| f);
            if !names.iter().any(|n| n == key) {
                let mut known: Vec<&str> = names.iter().map(String::as_str).collect();
                known.extend(ALIASES.iter().map(|(a, _)| *a));
                known.extend(PASS_THROUGH_PARAMS);
                known.push("order");
                let hint = super::nearest(name, &known)
                    .map_or(String::new(), |k| format!("did you mean '{k}'? "));
                return Err(StudyError::Param {
                    name: name.clone(),
                    message: format!(
                        "not a study field; {hint}(fields: {}; platform parameters: {})",
                        names.join(", "),
                        PASS_THROUGH_PARAMS.join(", ")
                    ),
                });
            }
            if key == "url_overrides" || !allowed(key, name) {
                return Err(locked(name, key));
            }
            let param_err = |message: String| StudyError::Param {
                name: name.clone(),
                message,
            };
            let new = param_value(key, raw, &value[key]).map_err(|e| param_err(e.to_string()))?;
            let mut candidate = value.clone();
            candidate[key] = new;
            let def: StudyDef = serde_json::from_value(candidate.clone())
                .map_err(|e| param_err(format!("'{raw}' does not fit: {e}")))?;
            def.validate().map_err(|e| param_err(e.to_string()))?;
            value = candidate;
        }
        let mut def: StudyDef = serde_json::from_value(value).expect("checked above");
        if let Some((_, order)) = params.iter().find(|(n, _)| n == "order") {
            let list = parse_conditions(order).map_err(|e| StudyError::Param {
                name: "order".into(),
                message: e.to_string(),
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
}

fn parse_conditions(s: &str) -> Result<Vec<Condition>, UnknownCondition> {
    s.split(',')
        .filter(|p| !p.trim().is_empty())
        .map(str::parse)
        .collect()
}

/// A URL parameter's text as the JSON value of field `key`, whose value now is `current`: the
/// fields with a form of their own by name, any other by its current value's type (a text,
/// a switch, a number).
/// Why a URL parameter's text is not a value of its field.
#[derive(Debug, thiserror::Error)]
enum BadValue {
    #[error(transparent)]
    Condition(#[from] UnknownCondition),
    #[error("{0}")]
    Text(String),
}

impl From<String> for BadValue {
    fn from(s: String) -> Self {
        BadValue::Text(s)
    }
}

fn param_value(key: &str, raw: &str, current: &Value) -> Result<Value, BadValue> {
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
        "completion_code" | "completion_url" | "assign_url" | "id" | "title" | "copilot"
        | "consent" | "instructions" | "instructions_touch" | "scene" | "counterbalance"
        | "practice_condition" | "decoder" | "view" => {
            if raw.is_empty() && matches!(key, "completion_code" | "completion_url" | "assign_url")
            {
                Value::Null
            } else {
                Value::String(raw.to_string())
            }
        }
        _ if current.is_boolean() => match raw {
            "true" | "1" | "yes" => Value::Bool(true),
            "false" | "0" | "no" => Value::Bool(false),
            _ => return Err(format!("'{raw}' is not true or false").into()),
        },
        _ if current.is_string() => Value::String(raw.to_string()),
        _ if current.is_array() || current.is_object() => {
            serde_json::from_str(raw).map_err(|e| format!("not JSON: {e}"))?
        }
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

    #[test]
    fn a_preview_of_a_locked_study_is_short_and_sends_nothing() {
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        def.upload = Some(serde_json::from_str(r#"{"url": "https://x.org/upload"}"#).unwrap());
        def.assign_url = Some("https://x.org/assign".into());
        let params = crate::query_pairs("study=lander-paper&preview=1");
        assert!(wants_preview(&params));
        assert!(!wants_preview(&crate::query_pairs("preview=0")));
        // The link is locked, yet `preview` is not refused.
        let p = def.with_params(&params).unwrap().previewed();
        p.validate().unwrap();
        assert_eq!((p.practice_episodes, p.episodes_per_condition), (1, 2));
        assert!(p.upload.is_none() && p.assign_url.is_none() && p.completion_url.is_none());
        let plan = crate::Plan::new(&p, 0);
        let episodes: u32 = plan.blocks.iter().map(|b| b.episodes).sum();
        assert_eq!(episodes, 1 + 2 * 2);
    }

    /// The shipped study, opened to every override.
    fn paper() -> StudyDef {
        let mut d =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        d.url_overrides = vec!["*".into()];
        d
    }

    fn p(pairs: &[(&str, &str)]) -> Vec<(String, String)> {
        pairs
            .iter()
            .map(|(a, b)| (a.to_string(), b.to_string()))
            .collect()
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
                ("assign_url", "http://127.0.0.1:9000/assign"),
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
        // An address once fell through to the number parser ("is not a number").
        assert_eq!(
            d.assign_url.as_deref(),
            Some("http://127.0.0.1:9000/assign")
        );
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

    /// Every study field could once be overridden from the URL, so a participant could
    /// shorten their study or send their data elsewhere by editing their link.
    #[test]
    fn a_locked_study_refuses_every_change_but_the_participant() {
        let locked =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        assert!(locked.url_overrides.is_empty());
        for (k, v) in [
            ("episodes", "1"),
            ("practice", "0"),
            ("upload_url", "https://elsewhere.example/upload"),
            ("completion_code", "FREE"),
            ("order", "copilot,pilot,pilot-copilot"),
        ] {
            let e = locked.with_params(&p(&[(k, v)])).unwrap_err().to_string();
            assert!(e.contains(k) && e.contains("url_overrides"), "{e}");
        }
        let ok = locked
            .with_params(&p(&[
                ("participant", "P3"),
                ("PROLIFIC_PID", "x"),
                ("number", "2"),
            ]))
            .unwrap();
        assert_eq!(ok, locked);
        // A study may open some fields, by name or short name, never the list itself.
        let mut some = locked.clone();
        some.url_overrides = vec!["episodes".into(), "max_episode_steps".into()];
        let d = some
            .with_params(&p(&[("episodes", "2"), ("max_steps", "50")]))
            .unwrap();
        assert_eq!(
            (d.episodes_per_condition, d.max_episode_steps),
            (2, Some(50))
        );
        assert!(some.with_params(&p(&[("practice", "0")])).is_err());
        let mut all = locked.clone();
        all.url_overrides = vec!["*".into()];
        assert!(all.with_params(&p(&[("url_overrides", "[]")])).is_err());
    }

    /// The landing rule is a URL parameter where the study opens it, and a bad value is
    /// refused by name.
    #[test]
    fn a_study_may_open_its_landing_rule_to_links() {
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        assert_eq!(def.landing, sa_sim::LandingRule::Human);
        assert!(
            def.with_params(&p(&[("landing", "paper")])).is_err(),
            "locked by default"
        );
        def.url_overrides = vec!["landing".into()];
        let d = def.with_params(&p(&[("landing", "paper")])).unwrap();
        assert_eq!(d.landing, sa_sim::LandingRule::Paper);
        match def.with_params(&p(&[("landing", "gentle")])) {
            Err(e) => assert!(e.to_string().contains("landing"), "{e}"),
            Ok(_) => panic!("an unknown landing rule passed"),
        }
        // Switches read as switches (they once fell through to the number parser).
        def.url_overrides = vec!["forgiving_legs".into(), "override_cue".into()];
        let d = def
            .with_params(&p(&[("forgiving_legs", "0"), ("override_cue", "true")]))
            .unwrap();
        assert!(!d.forgiving_legs && d.override_cue);
    }

    #[test]
    fn a_link_may_switch_the_assist_rule_where_the_study_allows_and_bogus_is_refused() {
        use sa_agent::sharing::SharingRule;
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        assert_eq!(
            def.assist,
            SharingRule::Equation3,
            "the paper's rule by default"
        );
        assert!(
            def.with_params(&p(&[("assist", "intervention")])).is_err(),
            "locked"
        );
        def.url_overrides = vec!["assist".into()];
        let d = def.with_params(&p(&[("assist", "intervention")])).unwrap();
        assert!(!d.assist.takes_alpha());
        assert_eq!(d.sharing_in(crate::Condition::PilotCopilot), d.assist);
        for bad in ["bogus", "cascade"] {
            match def.with_params(&p(&[("assist", bad)])) {
                Err(e) => assert!(e.to_string().contains("assist"), "{bad}: {e}"),
                Ok(_) => panic!("assist={bad} passed"),
            }
        }
    }
}
