//! The study definition: one small JSON file per study in `assets/studies/`, every field of
//! which a URL parameter of the same name may override.
//!
//! Contract: [`StudyDef::parse`] and [`StudyDef::with_params`] either return a definition
//! that passed [`StudyDef::validate`] or an error naming the field or parameter; nothing
//! half-applied escapes. Unknown fields and unknown URL parameters are refused (a typo in a
//! researcher's URL must not silently run a different study), except the parameters that
//! recruitment platforms add.

use sa_agent::sharing::SharingRule;
use sa_episode::pilots::decoding::DecoderKind;
use serde::{Deserialize, Serialize};

pub use super::condition::{Condition, Counterbalance, UnknownCondition};
pub use super::fields::{Device, Item, ItemKind, Upload};
use super::fields::{default_high, default_low};
use super::{StudyError, field};
use sa_sim::{EnvConfig, LandingRule, SceneKind};

fn default_learn_online() -> bool {
    true
}

fn default_devices() -> Vec<Device> {
    Device::ALL.to_vec()
}

fn default_copilot_name() -> String {
    "assistant".into()
}
/// The participant in the loop: a watched copilot never changes the copilot.
fn default_learn_in() -> Vec<Condition> {
    vec![Condition::PilotCopilot]
}

/// A study, as the researcher writes it. Defaults are the paper's Lunar Lander protocol.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudyDef {
    /// Names the study in records and storage keys: letters, digits, '-', '_' or '.'.
    pub id: String,
    /// Shown to participants at the top of the consent screen and in the page's title.
    #[serde(default)]
    pub title: String,
    /// `lander` (Lunar Lander) or `quadrotor` (the perching scene).
    #[serde(default = "default_scene")]
    pub scene: SceneKind,
    /// The condition blocks, in the order counterbalancing starts from.
    #[serde(default = "default_conditions")]
    pub conditions: Vec<Condition>,
    /// How each participant's order of the condition blocks is chosen from their number:
    /// `latin` (a balanced Latin square), `alternate` (listed and reversed) or `fixed`.
    #[serde(default = "default_counterbalance")]
    pub counterbalance: Counterbalance,
    /// Who flies the practice block.
    #[serde(default = "default_practice_condition")]
    pub practice_condition: Condition,
    /// Episodes of the practice block before the condition blocks (0: no practice).
    #[serde(default = "default_practice_episodes")]
    pub practice_episodes: u32,
    /// Episodes in each condition block.
    #[serde(default = "default_episodes_per_condition")]
    pub episodes_per_condition: u32,
    /// Tolerance of the control-sharing rule while a key is held (0 while none is).
    #[serde(default = "default_alpha")]
    pub alpha: f32,
    /// How the `pilot-copilot` blocks share control: `equation3` (the paper's, at `alpha`,
    /// the default), `intervention` (IDA's rule, which reads no alpha; its variants
    /// `intervention-goal-average` and the others by name), or the shipped diffusion copilot:
    /// `diffusion` (its denoised action at its chosen level gamma, or at the level the name
    /// gives: `diffusion-0.4`) and `ida` (that action where intervention's test passes);
    /// neither reads an alpha or learns online (`learn_online` must be false).
    /// `pilot-intervention` blocks always intervene, by `Intervention::CHOSEN` unless
    /// `assist` names a variant. Recorded with every assisted episode.
    #[serde(default)]
    pub assist: SharingRule,
    /// The copilot to start from: `shipped`, or the address of a `.safetensors` file
    /// (relative to the page) exported by the page or `sa train-copilot`.
    #[serde(default = "default_copilot")]
    pub copilot: String,
    /// Whether the copilot keeps learning from the participant's assisted episodes.
    #[serde(default = "default_learn_online")]
    pub learn_online: bool,
    /// The conditions in whose blocks the copilot learns (with `learn_online`). By default
    /// only `pilot-copilot`, the participant in the loop: a watch block (`copilot`) never
    /// changes the copilot, so the assisted block is flown with the same copilot whatever
    /// the order. `pilot` has no copilot and cannot be listed.
    #[serde(default = "default_learn_in")]
    pub learn_in: Vec<Condition>,
    /// What participant-facing text calls the copilot (the block cards, the progress line,
    /// the hint beside the game): one name throughout. Default "assistant".
    #[serde(default = "default_copilot_name")]
    pub copilot_name: String,
    /// Shows a cue beside the game ("The assistant changed your input") on the frames where
    /// the copilot executed another action than the key held, so a participant knows why a
    /// key seemed not to work. Off by default, as in the paper; recorded with the study in
    /// every session's header.
    #[serde(default)]
    pub override_cue: bool,
    /// The input devices participants may fly with (default all three). A study that leaves
    /// out `touch` shows no on-screen buttons and tells a phone participant before consent
    /// that the study needs a keyboard (or a gamepad).
    #[serde(default = "default_devices")]
    pub devices: Vec<Device>,
    /// What the copilot is told of the participant: `raw` (a one-hot of their action, the
    /// paper's user study), `bayes` or `lstm` (a decoded goal; `copilot: shipped` then starts
    /// from the optimal pilot's network, a file must hold a decoded copilot).
    #[serde(default)]
    pub decoder: DecoderKind,
    /// Seconds of rest before each block's first episode (a countdown over the game).
    #[serde(default = "default_pause_between_blocks_s")]
    pub pause_between_blocks_s: f32,
    /// Seconds between a block's episodes; the copilot trains on the last one meanwhile.
    #[serde(default = "default_pause_between_episodes_s")]
    pub pause_between_episodes_s: f32,
    /// Ends an episode as a timeout after this many ticks (the scene's own limit if absent).
    #[serde(default)]
    pub max_episode_steps: Option<u32>,
    /// Lander: a hull touch is forgiven while both legs are down and the hull is slower than
    /// 1.5 m/s, as the paper made the legs more resistant to crashing for its participants.
    #[serde(default)]
    pub forgiving_legs: bool,
    /// Lander: when a landing succeeds, `paper` (the preset's rule) or `human` (the authors'
    /// human game: 50 ticks between the flags at ground level with both legs down once; a
    /// timeout is a failure). See `sim::LandingRule`.
    #[serde(default)]
    pub landing: LandingRule,
    /// Colours the lander green on a success and red on a crash or timeout when an episode
    /// ends, as the authors' human game did.
    #[serde(default)]
    pub outcome_colors: bool,
    /// Base of every episode seed; each block and episode derives its own from it.
    #[serde(default)]
    pub seed: u64,
    /// The consent text the participant agrees to before anything is recorded.
    #[serde(default = "default_consent")]
    pub consent: String,
    /// Shown after consent, before the practice block.
    #[serde(default = "default_instructions")]
    pub instructions: String,
    /// Shown instead of `instructions` on a touch-only device (a phone, a tablet), where the
    /// controls are the buttons under the game. Without it such a participant reads
    /// `instructions` and a line saying that each button is marked with the key it stands
    /// for.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub instructions_touch: Option<String>,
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
    /// Where the session is sent as it is made (see `upload` below); absent, the participant
    /// downloads it.
    #[serde(default)]
    pub upload: Option<Upload>,
    /// The receiver's `/assign` (`sa receive`): the page asks it for the participant's
    /// counterbalancing number, handed out in turn so the orders fill evenly, and falls back
    /// to the hash of the participant id (noted in the record) when it cannot be reached.
    #[serde(default)]
    pub assign_url: Option<String>,
    /// `top` (the map) or `fpv` (the quadrotor's own camera, as the paper's participants saw
    /// it); absent: the scene's default (fpv for the quadrotor).
    #[serde(default)]
    pub view: Option<sa_sim::camera::Camera>,
    /// The completion code is not in this (public) file: the receiver hands it out with its
    /// answer to the upload that completes the session (`sa receive --completion-code
    /// STUDY=CODE`), and the page shows it then. Needs `upload`.
    #[serde(default)]
    pub completion_code_from_receiver: bool,
    /// The fields a participant's link may change (by name or short name; `order` for the
    /// condition order; `*` for every field, for trying a study out, never for real
    /// participants). Empty, the default, locks the study: a link carries only the
    /// participant, the counterbalancing number and the platform's ids, so no one can
    /// shorten their study or send their data elsewhere by editing it.
    #[serde(default)]
    pub url_overrides: Vec<String>,
}

fn default_scene() -> SceneKind {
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
fn default_practice_condition() -> Condition {
    Condition::Pilot
}
fn default_practice_episodes() -> u32 {
    20
}
fn default_episodes_per_condition() -> u32 {
    30
}
fn default_alpha() -> f32 {
    0.6
}
fn default_copilot() -> String {
    "shipped".into()
}
fn default_pause_between_blocks_s() -> f32 {
    10.0
}
fn default_pause_between_episodes_s() -> f32 {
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

impl StudyDef {
    /// Reads and validates a study file.
    pub fn parse(json: &str) -> Result<StudyDef, StudyError> {
        super::json::unique_keys(json).map_err(|e| StudyError::StudyJson(e.to_string()))?;
        let def: StudyDef =
            serde_json::from_str(json).map_err(|e| StudyError::StudyJson(e.to_string()))?;
        def.validate()?;
        Ok(def)
    }

    /// The fields whose values differ from `other`'s: name, this value, the other's (JSON).
    fn differing(&self, other: &StudyDef) -> Vec<(String, String, String)> {
        let (a, b) = (
            serde_json::to_value(self).expect("a study serializes"),
            serde_json::to_value(other).expect("a study serializes"),
        );
        let (Some(a), Some(b)) = (a.as_object(), b.as_object()) else {
            return Vec::new();
        };
        a.iter()
            .filter(|(k, v)| b.get(*k) != Some(v))
            .map(|(k, v)| {
                let theirs = b.get(k).map_or("absent".into(), |w| w.to_string());
                (k.clone(), v.to_string(), theirs)
            })
            .collect()
    }

    /// The study's scene, the one way a study builds it (the page, the replay, the
    /// rehearsal and the solo copilot's simulation): its time limit, and for the lander its
    /// legs and landing rule.
    pub fn env(&self) -> Box<dyn sa_sim::Env> {
        self.env_config()
            .build()
            .expect("validate() built the study's scene")
    }

    /// How [`StudyDef::env`] builds the scene.
    pub fn env_config(&self) -> EnvConfig {
        let lander = self.scene == SceneKind::Lander;
        EnvConfig {
            max_steps: self.max_episode_steps,
            forgiving_legs: lander.then_some(self.forgiving_legs),
            landing: lander.then_some(self.landing),
            ..EnvConfig::new(self.scene)
        }
    }

    /// How control is shared in blocks of condition `c`: the study's `assist` rule, except
    /// that a `pilot-intervention` block always intervenes (by `assist`'s variant when that
    /// is one).
    pub fn sharing_in(&self, c: Condition) -> SharingRule {
        match (c, self.assist) {
            (Condition::PilotIntervention, SharingRule::Intervention(i)) => {
                SharingRule::Intervention(i)
            }
            (Condition::PilotIntervention, _) => {
                SharingRule::Intervention(sa_agent::intervention::Intervention::CHOSEN)
            }
            _ => self.assist,
        }
    }

    /// Whether the copilot learns in blocks of condition `c`.
    pub fn learns_in(&self, c: Condition) -> bool {
        self.learn_online && c.assisted() && self.learn_in.contains(&c)
    }

    /// The study file `name` as a page fetched it: a server that answers a missing file with
    /// its index page (as `trunk serve` does) or an empty body is named as missing, not as a
    /// file that is not valid JSON.
    pub fn parse_served(name: &str, body: &[u8]) -> Result<StudyDef, StudyError> {
        let text = String::from_utf8_lossy(body);
        let head = text.trim_start();
        if head.is_empty() || head.starts_with('<') {
            return Err(StudyError::Param {
                name: "study".into(),
                message: format!(
                    "there is no study '{name}' on this site (studies/{name}.json was not found)"
                ),
            });
        }
        StudyDef::parse(&text)
    }

    /// The names of the fields whose values differ from `other`'s.
    pub fn differing_fields(&self, other: &StudyDef) -> Vec<String> {
        self.differing(other)
            .into_iter()
            .map(|(k, _, _)| k)
            .collect()
    }

    /// The fields whose values differ from `other`'s, as `field: this vs other` (in JSON):
    /// how `sa analyze --study` names sessions run with other settings than the file.
    pub fn differences(&self, other: &StudyDef) -> Vec<String> {
        let cut = |x: String| x.chars().take(80).collect::<String>();
        self.differing(other)
            .into_iter()
            .map(|(k, v, w)| format!("{k}: {} vs {}", cut(v), cut(w)))
            .collect()
    }

    /// The camera the participant sees the scene through.
    pub fn camera(&self) -> sa_sim::camera::Camera {
        self.view
            .unwrap_or_else(|| sa_sim::camera::Camera::default_for(self.scene))
    }

    pub fn validate(&self) -> Result<(), StudyError> {
        // The id names the receiver's folder for the study: `..` or `.` would be another one.
        if !is_study_id(&self.id) {
            return Err(field(
                "id",
                format!(
                    "'{}' must be letters, digits, '-', '_' or '.', not start with '.', and not be empty",
                    self.id
                ),
            ));
        }
        if self.conditions.is_empty() {
            return Err(field("conditions", "at least one condition is needed"));
        }
        if self.assist == SharingRule::AuthorsCascade {
            return Err(field(
                "assist",
                "is equation3, intervention, diffusion or ida in a study (the authors' cascade reproduces their simulations, not their human study)",
            ));
        }
        if matches!(self.assist, SharingRule::Diffusion(_))
            && self.learns_in(Condition::PilotCopilot)
        {
            return Err(field(
                "learn_online",
                "must be false (or learn_in leave out pilot-copilot) with a diffusion assist: the diffusion copilot was trained beforehand on demonstrations and learns nothing online",
            ));
        }
        if self.assist != SharingRule::Equation3
            && self.conditions.contains(&Condition::PilotIntervention)
            && self.conditions.contains(&Condition::PilotCopilot)
        {
            return Err(field(
                "assist",
                "must stay equation3 when the study compares pilot-copilot with pilot-intervention, or both blocks would intervene",
            ));
        }
        if self.scene != SceneKind::Lander {
            for (name, on) in [
                ("forgiving_legs", self.forgiving_legs),
                ("landing", self.landing != LandingRule::Paper),
                ("outcome_colors", self.outcome_colors),
            ] {
                if on {
                    return Err(field(
                        name,
                        "is a lander setting; the drone has no legs or flags",
                    ));
                }
            }
        }
        for (i, c) in self.conditions.iter().enumerate() {
            if self.conditions[..i].contains(c) {
                return Err(field(
                    "conditions",
                    format!("'{}' is listed twice", c.name()),
                ));
            }
        }
        if self.copilot_name.trim().is_empty()
            || self.copilot_name.chars().count() > 40
            || self.copilot_name.chars().any(char::is_control)
        {
            return Err(field(
                "copilot_name",
                "1 to 40 characters, none of them control characters",
            ));
        }
        if self
            .instructions_touch
            .as_ref()
            .is_some_and(|t| t.trim().is_empty())
        {
            return Err(field(
                "instructions_touch",
                "a text for touch-only devices, or leave the field out",
            ));
        }
        if self.devices.is_empty() {
            return Err(field(
                "devices",
                "at least one of keyboard, gamepad, touch is needed",
            ));
        }
        if self.learn_in.contains(&Condition::Pilot) {
            return Err(field(
                "learn_in",
                "'pilot' has no copilot to learn (list pilot-copilot and/or copilot)",
            ));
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
        if let Err(e) = sa_agent::sharing::check_alpha(self.alpha) {
            return Err(field("alpha", e.to_string()));
        }
        if self.decoder == DecoderKind::Bayes {
            sa_episode::pilots::decoding::goal_candidates(self.scene)
                .map_err(|e| field("decoder", e.to_string()))?;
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
        self.env_config()
            .build()
            .map_err(|e| field("scene", e.to_string()))?;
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
                // The page finds an item's answer by a CSS selector built from its id: a quote
                // or a bracket there would make a required item impossible to answer.
                if !item
                    .id
                    .chars()
                    .all(|c| c.is_ascii_alphanumeric() || "-_".contains(c))
                {
                    return Err(field(
                        name,
                        format!("item id '{}' must be letters, digits, '-' or '_'", item.id),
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
            if up.pieces && up.piece_url().is_none() {
                return Err(field(
                    "upload",
                    format!(
                        "'{}' must end in /upload to send pieces beside it (or set \"pieces\": false)",
                        up.url
                    ),
                ));
            }
        }
        if !self.camera().fits(self.scene) {
            return Err(field(
                "view",
                format!(
                    "the {} has no '{}' view",
                    self.scene.name(),
                    self.camera().name()
                ),
            ));
        }
        if let Some(url) = &self.assign_url
            && !is_http(url)
        {
            return Err(field(
                "assign_url",
                format!("'{url}' is not an http(s) address"),
            ));
        }
        if self.completion_code_from_receiver {
            if self.upload.is_none() {
                return Err(field(
                    "completion_code_from_receiver",
                    "needs an upload: the code comes with the receiver's answer",
                ));
            }
            if self.completion_code.is_some() {
                return Err(field(
                    "completion_code_from_receiver",
                    "the code is withheld from the page, so completion_code must be null",
                ));
            }
            if self.upload.as_ref().is_some_and(|u| !u.pieces) {
                return Err(field(
                    "completion_code_from_receiver",
                    "needs upload.pieces: the receiver gives the code to a session whose \
                     pieces it saw come at the pace of play",
                ));
            }
        }
        Ok(())
    }
}

/// Letters, digits, '-', '_' and '.', not starting with '.': an id that can name a folder
/// and never names `.` or `..`.
pub fn is_study_id(id: &str) -> bool {
    !id.is_empty()
        && !id.starts_with('.')
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
}

fn is_http(url: &str) -> bool {
    (url.starts_with("https://") || url.starts_with("http://")) && url.len() > 8
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::Value;

    /// With the order copilot -> assisted -> alone, the assisted block once started from a
    /// copilot already changed by 30,000 updates in the watch block: an order confound.
    #[test]
    fn by_default_the_copilot_learns_only_with_the_participant_in_the_loop() {
        let d = paper();
        assert!(d.learns_in(Condition::PilotCopilot));
        assert!(!d.learns_in(Condition::Copilot));
        assert!(!d.learns_in(Condition::Pilot));
        let mut both = d.clone();
        both.learn_in = vec![Condition::PilotCopilot, Condition::Copilot];
        assert!(both.learns_in(Condition::Copilot));
        both.learn_online = false;
        assert!(!both.learns_in(Condition::PilotCopilot));
        let mut bad = d.clone();
        bad.learn_in = vec![Condition::Pilot];
        assert!(bad.validate().unwrap_err().to_string().contains("learn_in"));
        // The diffusion copilot learns nothing online: a study that says it does is refused.
        let mut diffusing = paper();
        diffusing.assist = "diffusion".parse().unwrap();
        let e = diffusing.validate().unwrap_err().to_string();
        assert!(e.contains("learn_online") && e.contains("diffusion"), "{e}");
        diffusing.learn_online = false;
        diffusing.validate().unwrap();
    }

    /// Under `trunk serve`, `?study=nope` said "not valid JSON, line 1 column 1": the
    /// server answers a missing file with the page itself.
    #[test]
    fn a_missing_study_is_named_as_missing() {
        for body in [&b"<!DOCTYPE html><html>"[..], b"", b"  \n"] {
            let e = StudyDef::parse_served("nope", body)
                .unwrap_err()
                .to_string();
            assert!(e.contains("no study 'nope'"), "{e}");
        }
        let e = StudyDef::parse_served("bad", b"{\"id\": 3}")
            .unwrap_err()
            .to_string();
        assert!(!e.contains("no study"), "{e}");
    }

    fn paper() -> StudyDef {
        StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap()
    }

    #[test]
    fn the_shipped_study_is_the_papers_protocol() {
        let d = paper();
        assert_eq!(d.practice_episodes, 20);
        assert_eq!(d.episodes_per_condition, 30);
        assert_eq!(d.alpha, 0.6);
        assert_eq!(d.scene, SceneKind::Lander);
        assert_eq!(d.copilot, "shipped");
        let q =
            StudyDef::parse(include_str!("../../../assets/studies/quadrotor-paper.json")).unwrap();
        assert_eq!(q.scene, SceneKind::Quadrotor);
        assert_eq!(q.practice_episodes, 2);
        assert_eq!(q.episodes_per_condition, 20);
        assert_eq!(q.alpha, 1.0);
    }

    #[test]
    fn refused_study_files_name_their_field() {
        let base: Value =
            serde_json::from_str(include_str!("../../../assets/studies/lander-paper.json"))
                .unwrap();
        let mutate = |k: &str, v: Value| {
            let mut b = base.clone();
            b[k] = v;
            b.to_string()
        };
        for (k, v, f) in [
            ("id", Value::from("has space"), "id"),
            ("id", Value::from(".."), "id"),
            ("id", Value::from("."), "id"),
            ("id", Value::from("..."), "id"),
            ("conditions", serde_json::json!([]), "conditions"),
            ("alpha", Value::from(-0.1), "alpha"),
            (
                "final_questions",
                serde_json::json!([{"id": "a", "text": "x", "kind": "likert7"}, {"id": "a", "text": "y", "kind": "text"}]),
                "final_questions",
            ),
            (
                "block_questions",
                serde_json::json!([{"id": "a\"]", "text": "x", "kind": "likert7"}]),
                "block_questions",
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
        // A decoder: named, and possible for the scene.
        assert_eq!(
            StudyDef::parse(&base.to_string()).unwrap().decoder,
            DecoderKind::Raw
        );
        let lstm = StudyDef::parse(&mutate("decoder", Value::from("lstm"))).unwrap();
        assert_eq!(lstm.decoder, DecoderKind::Lstm);
        assert!(matches!(
            StudyDef::parse(&mutate("decoder", Value::from("psychic"))),
            Err(StudyError::StudyJson(_))
        ));
        let mut quad_bayes = base.clone();
        quad_bayes["scene"] = Value::from("quadrotor");
        match StudyDef::parse(&quad_bayes.to_string()) {
            Err(StudyError::Field { field, .. }) => assert_eq!(field, "forgiving_legs"),
            other => panic!("legs on the quadrotor: {other:?}"),
        }
        quad_bayes["forgiving_legs"] = Value::from(false);
        quad_bayes["landing"] = Value::from("paper");
        quad_bayes["outcome_colors"] = Value::from(false);
        StudyDef::parse(&quad_bayes.to_string()).expect("a drone study without lander settings");
        quad_bayes["decoder"] = Value::from("bayes");
        match StudyDef::parse(&quad_bayes.to_string()) {
            Err(StudyError::Field { field, .. }) => assert_eq!(field, "decoder"),
            other => panic!("bayes on the quadrotor: {other:?}"),
        }
        assert!(matches!(
            StudyDef::parse("{\"id\": \"x\""),
            Err(StudyError::StudyJson(_))
        ));
    }

    /// The paper's quadrotor participants saw only the drone's camera.
    #[test]
    fn the_quadrotor_study_flies_first_person_and_the_lander_has_no_such_view() {
        use sa_sim::camera::Camera;
        let q =
            StudyDef::parse(include_str!("../../../assets/studies/quadrotor-paper.json")).unwrap();
        assert_eq!(q.camera(), Camera::Fpv);
        let mut l =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        assert_eq!(l.camera(), Camera::Top);
        l.view = Some(Camera::Fpv);
        let e = l.validate().unwrap_err().to_string();
        assert!(e.contains("view"), "{e}");
    }

    #[test]
    fn differences_name_each_changed_field() {
        let a = StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        assert!(a.differences(&a).is_empty());
        let mut b = a.clone();
        b.episodes_per_condition = 1;
        b.upload = None;
        let d = a.differences(&b);
        assert_eq!(d, vec!["episodes_per_condition: 30 vs 1".to_string()]);
    }
}
