//! A study page's start-up as pure functions: what its link asks for, who the participant
//! is, and which session runs (the stored one continued, or a new one). The page reads the
//! URL and its storage, calls these, and shows what they say; the receiver checks ids by
//! the same rule ([`check_participant_id`]).
//!
//! Contract: a link that does not make sense is refused with a [`StudyError::Param`] naming
//! the parameter, before anything is stored; nothing here reads a clock, a generator or the
//! browser (the caller passes the time and the fresh random values in).

use super::StudyError;
use super::definition::{StudyDef, is_study_id};
use super::overrides::wants_preview;
use super::plan::participant_number;
use super::record::{NumberSource, Platform, Session};

/// The longest participant id, in bytes.
pub const MAX_PARTICIPANT_ID: usize = 128;

/// The one rule for a participant id, the page's and the receiver's: 1 to
/// [`MAX_PARTICIPANT_ID`] bytes, not blank, with no control, zero-width or bidirectional
/// character (an id that looks like another, or reorders the report's text around it).
pub fn check_participant_id(id: &str) -> Result<(), StudyError> {
    let hidden = |c: char| {
        c.is_control()
            || matches!(
                c,
                '\u{00AD}'
                    | '\u{061C}'
                    | '\u{180E}'
                    | '\u{200B}'..='\u{200F}'
                    | '\u{202A}'..='\u{202E}'
                    | '\u{2060}'..='\u{2064}'
                    | '\u{2066}'..='\u{2069}'
                    | '\u{FEFF}'
            )
    };
    if id.trim().is_empty() || id.len() > MAX_PARTICIPANT_ID || id.chars().any(hidden) {
        return Err(StudyError::Param {
            name: "participant".into(),
            message: format!(
                "must be 1 to {MAX_PARTICIPANT_ID} bytes, not blank, with no control, \
                 zero-width or bidirectional characters"
            ),
        });
    }
    Ok(())
}

/// What a study link asks for, read once from its query.
#[derive(Clone, Debug, PartialEq)]
pub struct StartRequest {
    /// The study file's name (`study=`), `studies/NAME.json` on the site.
    pub study: String,
    /// `number=`: the counterbalancing number, set by the link.
    pub number: Option<u64>,
    /// `preview=1`: the researcher's try-out at the shortest.
    pub preview: bool,
    /// `participant=`, else Prolific's `PROLIFIC_PID`.
    pub participant: Option<String>,
    pub platform: Platform,
    /// `pilot=1` (anything but 0): a researcher's try-out, left out of the analysis.
    pub pilot_run: bool,
}

impl StartRequest {
    pub fn from_params(params: &[(String, String)]) -> Result<StartRequest, StudyError> {
        let get = |k: &str| {
            params
                .iter()
                .find(|(n, _)| n == k)
                .map(|(_, v)| v.clone())
                .filter(|v| !v.is_empty())
        };
        let param = |name: &str, message: String| StudyError::Param {
            name: name.into(),
            message,
        };
        let study = get("study").ok_or_else(|| param("study", "no study named".into()))?;
        if !is_study_id(&study) {
            return Err(param(
                "study",
                format!("'{study}' is not a study file name"),
            ));
        }
        let number = match get("number") {
            Some(n) => Some(
                n.parse::<u64>()
                    .map_err(|_| param("number", format!("'{n}' is not a whole number")))?,
            ),
            None => None,
        };
        Ok(StartRequest {
            study,
            number,
            preview: wants_preview(params),
            participant: get("participant").or_else(|| get("PROLIFIC_PID")),
            platform: Platform {
                prolific_pid: get("PROLIFIC_PID"),
                study_id: get("STUDY_ID"),
                session_id: get("SESSION_ID"),
            },
            pilot_run: get("pilot").is_some_and(|v| v != "0"),
        })
    }

    /// The browser storage key that remembers an anonymous participant of `study_id`, so
    /// that reopening the same link finds the same session. A preview has its own.
    pub fn remembered_key(&self, study_id: &str) -> String {
        format!(
            "shared-autonomy.study.{study_id}.{}participant",
            if self.preview { "preview-" } else { "" }
        )
    }

    /// The participant: the link's, else the one this browser remembers, else `fresh` (an
    /// anonymous id). A preview's id starts with `preview-`, so it never shares a session
    /// with a real participant's. Checked by [`check_participant_id`].
    pub fn participant_id(
        &self,
        remembered: Option<String>,
        fresh: impl FnOnce() -> String,
    ) -> Result<String, StudyError> {
        let id = match (&self.participant, remembered) {
            (Some(p), _) => p.clone(),
            (None, Some(r)) => r,
            (None, None) => fresh(),
        };
        let id = if self.preview && !id.starts_with("preview-") {
            format!("preview-{id}")
        } else {
            id
        };
        check_participant_id(&id)?;
        Ok(id)
    }

    /// The counterbalancing number of a new session: the link's, else the receiver's answer
    /// (`assigned`, when the study has an `assign_url`), else the hash of the id, saying
    /// which, and why the receiver's is missing when it failed.
    pub fn number(
        &self,
        participant: &str,
        assigned: Option<Result<u64, String>>,
    ) -> (u64, NumberSource) {
        match (self.number, assigned) {
            (Some(n), _) => (n, NumberSource::Link),
            (None, Some(Ok(n))) => (n, NumberSource::Receiver),
            (None, Some(Err(error))) => (
                participant_number(participant, None),
                NumberSource::HashAfterAssignFailed { error },
            ),
            (None, None) => (participant_number(participant, None), NumberSource::Hash),
        }
    }

    /// A new session of `def` for `participant`, begun `now` with the session's `token`,
    /// and what the participant is told first (a preview says so).
    pub fn new_session(
        &self,
        def: &StudyDef,
        participant: &str,
        (number, source): (u64, NumberSource),
        now: String,
        token: String,
    ) -> (Session, Option<String>) {
        let mut s = Session::new(
            def.clone(),
            participant.into(),
            number,
            self.platform.clone(),
            now,
        );
        s.number_source = source;
        s.pilot_run = self.pilot_run;
        s.token = Some(token);
        s.preview = self.preview;
        let note = self.preview.then(|| {
            "A preview of the study: one practice episode and two per block; nothing is sent to \
             the researcher."
                .to_string()
        });
        (s, note)
    }
}

/// A stored session continued: one more visit, a token if it was begun before sessions had
/// them (`token` is called only then), and a note when the link now asks for other settings
/// than the session began with (it keeps its own).
pub fn continue_session(
    mut stored: Session,
    def: &StudyDef,
    token: impl FnOnce() -> String,
) -> (Session, Option<String>) {
    stored.visits += 1;
    if stored.token.is_none() {
        stored.token = Some(token());
    }
    let note = (stored.study != *def).then(|| {
        "This session was started with other study settings; it continues with those.".to_string()
    });
    (stored, note)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::query_pairs;

    fn def() -> StudyDef {
        StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap()
    }

    fn request(q: &str) -> Result<StartRequest, StudyError> {
        StartRequest::from_params(&query_pairs(q))
    }

    #[test]
    fn a_link_is_read_once_and_a_bad_one_is_refused_by_parameter() {
        let r =
            request("?study=lander-paper&number=3&PROLIFIC_PID=abc&STUDY_ID=s&pilot=1").unwrap();
        assert_eq!(r.study, "lander-paper");
        assert_eq!(r.number, Some(3));
        assert_eq!(r.participant.as_deref(), Some("abc"));
        assert_eq!(r.platform.study_id.as_deref(), Some("s"));
        assert!(r.pilot_run && !r.preview);
        let name = |q: &str| match request(q) {
            Err(StudyError::Param { name, .. }) => name,
            other => panic!("{q}: {other:?}"),
        };
        assert_eq!(name("?number=1"), "study");
        assert_eq!(name("?study=../x"), "study");
        assert_eq!(name("?study=.hidden"), "study");
        assert_eq!(name("?study=a&number=-1"), "number");
        assert!(!request("?study=a&pilot=0").unwrap().pilot_run);
    }

    #[test]
    fn the_participant_is_the_links_else_the_remembered_else_a_fresh_one() {
        let r = request("?study=a&participant=P7").unwrap();
        assert_eq!(
            r.participant_id(Some("old".into()), || unreachable!())
                .unwrap(),
            "P7"
        );
        let r = request("?study=a").unwrap();
        assert_eq!(
            r.participant_id(Some("old".into()), || unreachable!())
                .unwrap(),
            "old"
        );
        assert_eq!(
            r.participant_id(None, || "anon-1".into()).unwrap(),
            "anon-1"
        );
        // A preview never shares a session, or its storage key, with a participant.
        let p = request("?study=a&participant=P7&preview=1").unwrap();
        assert_eq!(p.participant_id(None, String::new).unwrap(), "preview-P7");
        assert_ne!(p.remembered_key("a"), r.remembered_key("a"));
    }

    /// The page took ids of blanks, and the receiver's rule was written out a second time.
    #[test]
    fn one_participant_id_rule_refuses_blank_long_and_control_ids() {
        for bad in [
            "",
            "   ",
            "\t",
            "a\nb",
            "P\u{200B}1",
            "P\u{202E}1",
            &"x".repeat(MAX_PARTICIPANT_ID + 1),
        ] {
            assert!(check_participant_id(bad).is_err(), "{bad:?}");
            let r = StartRequest {
                participant: Some(bad.to_string()),
                ..request("?study=a").unwrap()
            };
            assert!(r.participant_id(None, String::new).is_err(), "{bad:?}");
        }
        assert!(check_participant_id(&"x".repeat(MAX_PARTICIPANT_ID)).is_ok());
        assert!(check_participant_id("P 1").is_ok());
    }

    #[test]
    fn a_new_sessions_number_says_where_it_came_from() {
        let r = request("?study=a&number=5").unwrap();
        assert_eq!(r.number("P", Some(Ok(2))), (5, NumberSource::Link));
        let r = request("?study=a").unwrap();
        assert_eq!(r.number("P", Some(Ok(2))), (2, NumberSource::Receiver));
        let hash = participant_number("P", None);
        assert_eq!(r.number("P", None), (hash, NumberSource::Hash));
        assert_eq!(
            r.number("P", Some(Err("down".into()))),
            (
                hash,
                NumberSource::HashAfterAssignFailed {
                    error: "down".into()
                }
            )
        );
    }

    #[test]
    fn a_stored_session_continues_with_its_own_settings_and_a_new_one_starts_fresh() {
        let d = def();
        let r = request("?study=lander-paper&preview=1&pilot=1").unwrap();
        let (s, note) = r.new_session(&d, "P", (1, NumberSource::Link), "t0".into(), "k".into());
        assert!(s.preview && s.pilot_run && note.is_some());
        assert_eq!((s.token.as_deref(), s.visits), (Some("k"), 1));
        // Back again, with a link that asks for other settings.
        let mut other = d.clone();
        other.episodes_per_condition += 1;
        let (again, note) = continue_session(s.clone(), &other, || unreachable!());
        assert_eq!(again.visits, s.visits + 1);
        assert_eq!(again.study, d, "it keeps the settings it began with");
        assert!(note.is_some());
        // A session from before tokens gets one; the same settings say nothing.
        let mut old = s;
        old.token = None;
        let (again, note) = continue_session(old, &d, || "fresh".into());
        assert_eq!((again.token.as_deref(), note), (Some("fresh"), None));
    }
}
