//! Who flies: the page's modes, parsed from the URL, and the mode that plays a study
//! condition.

use serde::Serialize;

use sa_episode::pilots::PilotKind;
use sa_study::Condition;

/// Who flies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The person at the keyboard, alone.
    Human,
    /// The person with the copilot.
    HumanCopilot,
    /// The copilot alone (the no-op pilot at alpha 0); nothing to press, watch it.
    Copilot,
    /// A simulated pilot, alone.
    Simulated(PilotKind),
    /// A simulated pilot with the copilot.
    SimulatedCopilot(PilotKind),
}

/// A mode name no mode has.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown mode '{0}' (human, human-copilot, copilot, or a simulated pilot such as laggy or laggy-copilot)"
)]
pub struct UnknownMode(pub String);

impl Mode {
    pub fn assisted(self) -> bool {
        matches!(
            self,
            Mode::HumanCopilot | Mode::Copilot | Mode::SimulatedCopilot(_)
        )
    }

    /// Parses `human`, `human-copilot`, `copilot`, `laggy`, `laggy-copilot`, ...
    pub fn parse(s: &str) -> Result<Mode, UnknownMode> {
        match s {
            "human" => Ok(Mode::Human),
            "human-copilot" => Ok(Mode::HumanCopilot),
            "copilot" => Ok(Mode::Copilot),
            other => {
                let (name, assisted) = match other.strip_suffix("-copilot") {
                    Some(n) => (n, true),
                    None => (other, false),
                };
                let kind: PilotKind = name.parse().map_err(|_| UnknownMode(s.to_string()))?;
                Ok(if assisted {
                    Mode::SimulatedCopilot(kind)
                } else {
                    Mode::Simulated(kind)
                })
            }
        }
    }

    pub fn name(self) -> String {
        match self {
            Mode::Human => "human".into(),
            Mode::HumanCopilot => "human-copilot".into(),
            Mode::Copilot => "copilot".into(),
            Mode::Simulated(k) => k.name().into(),
            Mode::SimulatedCopilot(k) => format!("{}-copilot", k.name()),
        }
    }
}

impl From<Condition> for Mode {
    fn from(c: Condition) -> Mode {
        match c {
            Condition::Pilot => Mode::Human,
            Condition::PilotCopilot | Condition::PilotIntervention => Mode::HumanCopilot,
            Condition::Copilot => Mode::Copilot,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_and_bad_ones_are_named() {
        assert_eq!(
            Mode::parse("laggy-copilot").unwrap(),
            Mode::SimulatedCopilot(PilotKind::Laggy)
        );
        assert_eq!(Mode::parse("copilot").unwrap(), Mode::Copilot);
        assert_eq!(Mode::parse("noisy").unwrap().name(), "noisy");
        assert!(
            Mode::parse("robot")
                .unwrap_err()
                .to_string()
                .contains("robot")
        );
        assert_eq!(Mode::from(Condition::PilotCopilot), Mode::HumanCopilot);
    }
}
