//! Who flies in a study's blocks, and how their order is chosen: the study file's
//! `conditions`, `learn_in`, `practice_condition` and `counterbalance` values.
//!
//! Contract: every condition reads back from its name, and a name none has is refused with
//! the names there are.

use serde::{Deserialize, Serialize};

/// Who flies in a block.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Condition {
    /// The participant alone.
    Pilot,
    /// The participant with the copilot (control shared by the study's `assist` rule:
    /// equation 3 at the study's alpha unless it says otherwise).
    PilotCopilot,
    /// The copilot alone; the participant watches.
    Copilot,
    /// The participant with the copilot sharing control by intervention assistance: the
    /// participant's action stands unless the copilot's is better under every goal (no
    /// alpha). For comparing the two rules in one study.
    PilotIntervention,
}

impl Condition {
    pub const ALL: [Condition; 4] = [
        Condition::Pilot,
        Condition::PilotCopilot,
        Condition::Copilot,
        Condition::PilotIntervention,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Condition::Pilot => "pilot",
            Condition::PilotCopilot => "pilot-copilot",
            Condition::Copilot => "copilot",
            Condition::PilotIntervention => "pilot-intervention",
        }
    }

    /// What the participant is told the block is, calling the copilot `name` (the study's
    /// `copilot_name`).
    pub fn label(self, name: &str) -> String {
        match self {
            Condition::Pilot => format!("You fly alone, without the {name}"),
            // The two assisted blocks read alike: the participant is not told which rule.
            Condition::PilotCopilot | Condition::PilotIntervention => {
                format!("You fly with the {name}")
            }
            Condition::Copilot => format!("The {name} flies alone (watch)"),
        }
    }

    pub fn assisted(self) -> bool {
        self != Condition::Pilot
    }
}

/// A condition name no condition has.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("unknown condition '{0}' (expected pilot, pilot-copilot, copilot or pilot-intervention)")]
pub struct UnknownCondition(pub String);

impl std::str::FromStr for Condition {
    type Err = UnknownCondition;
    fn from_str(s: &str) -> Result<Self, UnknownCondition> {
        Condition::ALL
            .into_iter()
            .find(|c| c.name() == s.trim())
            .ok_or_else(|| UnknownCondition(s.to_string()))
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
