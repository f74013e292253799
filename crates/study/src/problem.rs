//! What the checks found wrong with recorded data, as values: the analysis, the receiver
//! and the tests match on the kind, and the report prints the sentence ([`fmt::Display`]).
//!
//! Contract: every problem names the session (and the episode, where there is one), and
//! says what was done about it (not counted, counted once, counted as replayed). In
//! `analysis.json` each is its sentence, as the report prints it.

use std::fmt;

use serde::{Serialize, Serializer};

use sa_sim::Outcome;

/// One recorded episode: its session, block and place in the block.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeId {
    pub session: String,
    pub block: usize,
    pub episode: u32,
}

impl fmt::Display for EpisodeId {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} block {} episode {}",
            self.session, self.block, self.episode
        )
    }
}

/// Which questionnaire answers belong to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Questionnaire {
    AfterBlock(usize),
    Final,
}

impl fmt::Display for Questionnaire {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Questionnaire::AfterBlock(b) => write!(f, "the questionnaire after block {b}"),
            Questionnaire::Final => f.write_str("the final questionnaire"),
        }
    }
}

/// A record refused before its replay, or counted with a correction.
#[derive(Clone, Debug, PartialEq)]
pub enum Problem {
    /// An episode the session's plan has no place for.
    NotInPlan(EpisodeId),
    /// The same episode recorded twice.
    RecordedTwice(EpisodeId),
    /// An episode flown from another seed than its plan's.
    SeedNotPlanned {
        episode: EpisodeId,
        seed: u64,
        planned: u64,
    },
    /// An action index the scene does not have.
    ActionOutOfRange {
        episode: EpisodeId,
        action: u8,
        actions: usize,
    },
    /// The recorded success and crash flags against the replayed outcome.
    FlagsDisagree {
        episode: EpisodeId,
        success: bool,
        crash: bool,
        replayed: Outcome,
    },
    /// One participant id with several sessions; only the best is counted.
    SecondSession {
        session: String,
        sessions: usize,
        started_at: String,
        checked: usize,
    },
    /// Answers to a questionnaire the plan does not ask.
    UnaskedAnswers {
        session: String,
        which: Questionnaire,
    },
    /// A questionnaire answered more than once.
    AnsweredTwice {
        session: String,
        which: Questionnaire,
    },
    /// A Likert answer outside 1..7.
    LikertOutOfRange {
        session: String,
        after: String,
        item: String,
        value: u8,
    },
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::NotInPlan(e) => write!(f, "{e}: not in the study's plan, not counted"),
            Problem::RecordedTwice(e) => write!(f, "{e}: recorded more than once, counted once"),
            Problem::SeedNotPlanned {
                episode,
                seed,
                planned,
            } => write!(
                f,
                "{episode}: seed {seed} is not the plan's {planned}, not counted"
            ),
            Problem::ActionOutOfRange {
                episode,
                action,
                actions,
            } => write!(
                f,
                "{episode}: action {action} is outside the scene's 0..{actions}, not counted"
            ),
            Problem::FlagsDisagree {
                episode,
                success,
                crash,
                replayed,
            } => write!(
                f,
                "{episode}: the recorded success/crash flags ({success}/{crash}) disagree with \
                 the replayed outcome ({}); counted as replayed",
                replayed.name()
            ),
            Problem::SecondSession {
                session,
                sessions,
                started_at,
                checked,
            } => write!(
                f,
                "{session} has {sessions} sessions (a second browser, or someone else using the \
                 id); the one started at {started_at} with {checked} checked test episodes is \
                 not counted"
            ),
            Problem::UnaskedAnswers { session, which } => write!(
                f,
                "{session}: answers to {which}, which its plan does not ask, not counted"
            ),
            Problem::AnsweredTwice { session, which } => {
                write!(
                    f,
                    "{session}: {which} answered more than once, counted once"
                )
            }
            Problem::LikertOutOfRange {
                session,
                after,
                item,
                value,
            } => write!(
                f,
                "{session} {after} questionnaire, item {item}: answer {value} is outside 1..7, \
                 not counted"
            ),
        }
    }
}

/// An episode whose replay did not reproduce its record (not counted).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Mismatch {
    pub episode: EpisodeId,
    pub seed: u64,
}

impl fmt::Display for Mismatch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} (seed {})", self.episode, self.seed)
    }
}

/// Both serialise as the sentence the report prints, as `analysis.json` always held them.
impl Serialize for Problem {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl Serialize for Mismatch {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ep() -> EpisodeId {
        EpisodeId {
            session: "lander-paper/P1".into(),
            block: 2,
            episode: 3,
        }
    }

    /// The sentences are what `analysis.json` and the report held as strings before the
    /// problems had types: readers of old reports see the same words.
    #[test]
    fn problems_read_as_the_sentences_the_report_always_printed() {
        let p = Problem::SeedNotPlanned {
            episode: ep(),
            seed: 7,
            planned: 9,
        };
        assert_eq!(
            p.to_string(),
            "lander-paper/P1 block 2 episode 3: seed 7 is not the plan's 9, not counted"
        );
        assert_eq!(
            serde_json::to_string(&p).unwrap(),
            format!("\"{p}\""),
            "serialised as its sentence"
        );
        let m = Mismatch {
            episode: ep(),
            seed: 7,
        };
        assert_eq!(m.to_string(), "lander-paper/P1 block 2 episode 3 (seed 7)");
        assert_eq!(
            Problem::UnaskedAnswers {
                session: "s".into(),
                which: Questionnaire::AfterBlock(1)
            }
            .to_string(),
            "s: answers to the questionnaire after block 1, which its plan does not ask, not counted"
        );
        assert_eq!(
            Problem::AnsweredTwice {
                session: "s".into(),
                which: Questionnaire::Final
            }
            .to_string(),
            "s: the final questionnaire answered more than once, counted once"
        );
    }
}
