//! The study's cards as HTML, without the page: consent, instructions, the start of each
//! block with its break, the questionnaires and the completion screen.
//!
//! Contract: pure functions of the plan, the session and the stage, tested natively; every
//! text from the study file or the URL is escaped. The page (wasm32) puts the card on screen
//! and wires the buttons, whose ids are the `*_BUTTON` constants here.

use super::definition::ItemKind;
use super::plan::{BlockKind, Plan, Stage};
use super::record::Session;

pub const CONSENT_BUTTON: &str = "study-consent";
pub const FULLSCREEN_BUTTON: &str = "study-fullscreen";
pub const INSTRUCTED_BUTTON: &str = "study-instructed";
pub const START_BUTTON: &str = "study-start";
pub const SUBMIT_BUTTON: &str = "study-submit";
pub const JSON_BUTTON: &str = "study-json";
pub const CSV_BUTTON: &str = "study-csv";

/// Text made safe for HTML, in elements and in quoted attributes.
pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn paragraphs(text: &str) -> String {
    text.split("\n\n")
        .map(|p| format!("<p>{}</p>", esc(p)))
        .collect()
}

/// A card to show.
#[derive(Clone, Debug, PartialEq)]
pub struct Card {
    pub html: String,
    /// Seconds before the start button is enabled (the break between blocks).
    pub pause_s: f32,
}

/// The card of `stage`. `bindings` is the scene's controls help text (from the page's one
/// controls table); `note` a message to show on it; `resumed` whether the page was reopened
/// on a session under way (no break then); `touch_only` whether the device flies with the
/// buttons under the game (a phone, a tablet: see [`instructions`]).
pub fn card(
    plan: &Plan,
    session: &Session,
    stage: Stage,
    resumed: bool,
    note: Option<&str>,
    bindings: &str,
    touch_only: bool,
) -> Card {
    let def = &session.study;
    let note = note
        .map(|n| format!("<p class=\"note\">{}</p>", esc(n)))
        .unwrap_or_default();
    let keys = format!("<p class=\"keys\">{}</p>", esc(bindings));
    let html = |html: String| Card { html, pause_s: 0.0 };
    match stage {
        Stage::Consent => html(format!(
            "<h2>{}</h2>{note}{}<p class=\"small\">Participant: {}</p>\
             <button id=\"{CONSENT_BUTTON}\">I agree to take part</button> \
             <button id=\"{FULLSCREEN_BUTTON}\">Full screen</button>",
            esc(if def.title.is_empty() {
                "Study"
            } else {
                &def.title
            }),
            paragraphs(&def.consent),
            esc(&session.participant)
        )),
        Stage::Instructions => html(format!(
            "<h2>How to play</h2>{note}{}{keys}<button id=\"{INSTRUCTED_BUTTON}\">Start the practice</button>",
            paragraphs(&instructions(def, touch_only)),
        )),
        Stage::Block { block, episode } => {
            let b = &plan.blocks[block];
            let first_test = b.kind == BlockKind::Test
                && plan.blocks[..block]
                    .iter()
                    .all(|x| x.kind == BlockKind::Practice);
            let heading = match (b.kind, episode) {
                (_, e) if e > 0 => format!(
                    "Welcome back: continuing at episode {} of {}",
                    e + 1,
                    b.episodes
                ),
                (BlockKind::Practice, _) => "Practice".to_string(),
                (BlockKind::Test, _) if first_test => "The practice is over".to_string(),
                (BlockKind::Test, _) => "Next block".to_string(),
            };
            Card {
                html: format!(
                    "<h2>{}</h2>{note}<p>{}: {} {}.</p>{keys}\
                     <p id=\"study-countdown\"></p><button id=\"{START_BUTTON}\" disabled>Start</button>",
                    esc(&heading),
                    esc(&b.condition.label(&def.copilot_name)),
                    b.episodes,
                    if b.episodes == 1 {
                        "episode"
                    } else {
                        "episodes"
                    },
                ),
                pause_s: if episode == 0 && block > 0 && !resumed {
                    def.pause_between_blocks_s
                } else {
                    0.0
                },
            }
        }
        Stage::Questionnaire { after_block } => html(questionnaire(
            session,
            after_block.map(|b| (b, plan.blocks[b].condition)),
            &note,
        )),
        Stage::Complete => {
            let code = match (&def.completion_code, def.completion_code_from_receiver) {
                (Some(c), _) => format!(
                    "<p>Your completion code: <strong id=\"study-code\">{}</strong></p>",
                    esc(c)
                ),
                // The receiver sends it with its answer to the final upload.
                (None, true) => "<p id=\"study-code\">Your completion code comes once your data has reached the researcher…</p>".into(),
                (None, false) => String::new(),
            };
            html(format!(
                "<h2>Thank you!</h2>{note}<p>The study is complete.</p>{code}\
                 <p id=\"study-upload\"></p>\
                 <p><button id=\"{JSON_BUTTON}\">Download my data (JSON)</button> \
                 <button id=\"{CSV_BUTTON}\">Download a summary (CSV)</button></p>\
                 <p id=\"study-redirect\"></p>"
            ))
        }
    }
}

/// The line beside the game during a block of `condition`: what the keys do there, in the
/// study's name for the copilot (so the page never says "copilot" where the cards say
/// "assistant", nor that it flies in a block without it).
pub fn block_hint(def: &super::StudyDef, condition: super::Condition) -> String {
    let name = &def.copilot_name;
    match condition {
        super::Condition::Pilot => format!("You fly alone: the {name} is off in this block."),
        super::Condition::PilotIntervention => intervention_hint(name),
        super::Condition::PilotCopilot => match def.assist {
            sa_agent::sharing::SharingRule::Diffusion(d) if !d.ida => format!(
                "The {name} nudges your controls toward what an expert would do here, \
                 keeping your intention where that is safe."
            ),
            _ if !def.assist.takes_alpha() => intervention_hint(name),
            _ => shared_hint(name, def.alpha),
        },
        super::Condition::Copilot => format!("The {name} flies alone in this block: watch."),
    }
}

/// The hint of a rule that shares by alpha.
fn shared_hint(name: &str, alpha: f32) -> String {
    // At alpha 1 the participant's key is always executed (the paper's rule).
    if alpha >= 1.0 {
        format!(
            "The {name} shares control: while you hold no key it flies; while you hold one, \
             it does what you ask."
        )
    } else {
        format!(
            "The {name} shares control: while you hold no key it flies; while you hold one, \
             it follows you as far as it judges safe."
        )
    }
}

/// Intervention's hint: it takes no alpha, so one sentence holds with or without a key.
fn intervention_hint(name: &str) -> String {
    format!(
        "The {name} leaves your controls alone unless it is sure its own action is better, \
         wherever you are heading; then it steps in for a moment."
    )
}

/// The instructions a participant reads: on a touch-only device the study's
/// `instructions_touch`, or without it its `instructions` and a line saying that the buttons
/// under the game are the keys they name (a phone was told of arrow keys and key presses).
pub fn instructions(def: &super::StudyDef, touch_only: bool) -> String {
    match (touch_only, &def.instructions_touch) {
        (false, _) => def.instructions.clone(),
        (true, Some(t)) => t.clone(),
        (true, None) => format!(
            "{}\n\nOn this device you fly with the buttons under the game: each is marked \
             with the key it stands for.",
            def.instructions
        ),
    }
}

/// What a participant on a touch-only device (a phone, a tablet) is told before consent when
/// the study does not allow the on-screen buttons; `None` when they can fly it.
pub fn device_note(def: &super::StudyDef, touch_only: bool) -> Option<String> {
    use super::definition::Device;
    if !touch_only || def.devices.contains(&Device::Touch) {
        return None;
    }
    let how = if def.devices.contains(&Device::Gamepad) {
        "a keyboard or a gamepad"
    } else {
        "a keyboard"
    };
    Some(format!(
        "This study is flown with {how}, which this device does not seem to have. Please open \
         the link on a computer."
    ))
}

/// The cue beside the game on frames where the copilot overrode a held key (with the study's
/// `override_cue`).
pub fn override_cue_text(def: &super::StudyDef) -> String {
    format!("The {} changed your input", def.copilot_name)
}

/// The line over the game between episodes: the seconds to the next one while the study's
/// pause runs, then a neutral line while the copilot's training on the last episode ends
/// (in either condition alike, so it tells no one whether the copilot was on).
pub fn countdown_text(seconds_left: f64) -> String {
    match seconds_left.ceil() {
        s if s >= 1.0 => format!("Next flight in {s:.0} s"),
        _ => "Getting the next flight ready…".to_string(),
    }
}

/// What the completion screen says of the data when the study sends it nowhere: it stays in
/// this browser, and the participant downloads it for the researcher.
pub fn kept_here_only() -> &'static str {
    "This study sends nothing over the internet: please download your data with the buttons \
     below and send it to the researcher as they asked."
}

/// The form of the questionnaire after `after_block` (`None`: the final one). Each item's
/// inputs are named `q-ID`, which the page reads back.
fn questionnaire(
    session: &Session,
    after_block: Option<(usize, super::Condition)>,
    note: &str,
) -> String {
    let def = &session.study;
    let items = match after_block {
        Some(_) => &def.block_questions,
        None => &def.final_questions,
    };
    let name = esc(&def.copilot_name);
    let mut html = match after_block.map(|(_, c)| c) {
        Some(super::Condition::Pilot) => "<h2>About the block you just flew alone</h2>".into(),
        Some(super::Condition::Copilot) => {
            format!("<h2>About the block where the {name} flew alone</h2>")
        }
        Some(_) => format!("<h2>About the block you just flew with the {name}</h2>"),
        None => "<h2>A last few questions</h2>".to_string(),
    };
    html.push_str(note);
    html.push_str("<form id=\"study-form\" onsubmit=\"return false\">");
    for item in items {
        match item.kind {
            ItemKind::Likert7 => {
                // The ends' labels on a line of their own and the seven points in one row
                // of equal cells, so the scale fits a 390-px phone with 44-px targets.
                html.push_str(&format!(
                    "<fieldset class=\"likert\" tabindex=\"-1\"><legend>{}</legend>\
                     <div class=\"ends small\"><span>1: {}</span><span>7: {}</span></div><div class=\"scale\">",
                    esc(&item.text),
                    esc(&item.low),
                    esc(&item.high)
                ));
                for v in 1..=7 {
                    html.push_str(&format!(
                        "<label><input type=\"radio\" name=\"q-{id}\" value=\"{v}\">{v}</label>",
                        id = esc(&item.id)
                    ));
                }
                html.push_str("</div></fieldset>");
            }
            ItemKind::Text => html.push_str(&format!(
                "<label class=\"text\">{}<textarea name=\"q-{}\" rows=\"3\"></textarea></label>",
                esc(&item.text),
                esc(&item.id)
            )),
        }
    }
    html.push_str(&format!(
        "<p id=\"study-form-error\" class=\"error\"></p><button id=\"{SUBMIT_BUTTON}\">Continue</button></form>"
    ));
    html
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_countdown_counts_whole_seconds_then_waits_in_words_that_name_no_copilot() {
        assert_eq!(super::countdown_text(0.9), "Next flight in 1 s");
        assert_eq!(super::countdown_text(1.2), "Next flight in 2 s");
        assert_eq!(super::countdown_text(0.0), "Getting the next flight ready…");
    }

    use super::*;
    use crate::StudyDef;
    use crate::record::Platform;

    /// The practice card said "You fly alone" while the instructions and the side panel
    /// said the copilot flies when no key is held; "assistant" and "copilot" were mixed; the
    /// quadrotor study asked about "the spacecraft". Every participant-facing text of the
    /// shipped studies now uses the study's one name and says what each block does.
    #[test]
    fn the_shipped_studies_speak_with_one_name_and_of_their_own_craft() {
        for (text, craft, other) in [
            (
                include_str!("../../../assets/studies/lander-paper.json"),
                "spacecraft",
                "drone",
            ),
            (
                include_str!("../../../assets/studies/quadrotor-paper.json"),
                "drone",
                "spacecraft",
            ),
            (
                include_str!("../../../assets/studies/lander-assist-rules.json"),
                "spacecraft",
                "drone",
            ),
            (
                include_str!("../../../assets/studies/lander-diffusion.json"),
                "spacecraft",
                "drone",
            ),
        ] {
            let def = StudyDef::parse(text).unwrap();
            let mut all = vec![
                def.consent.clone(),
                def.instructions.clone(),
                def.title.clone(),
            ];
            all.extend(
                def.block_questions
                    .iter()
                    .chain(&def.final_questions)
                    .map(|q| q.text.clone()),
            );
            let s = Session::new(def.clone(), "P1".into(), 1, Platform::default(), "t".into());
            let plan = Plan::new(&def, 1);
            for b in &plan.blocks {
                let stage = Stage::Block {
                    block: b.index,
                    episode: 0,
                };
                all.push(card(&plan, &s, stage, false, None, "", false).html);
                all.push(crate::progress::progress_text(
                    &plan,
                    stage,
                    &Default::default(),
                ));
                all.push(block_hint(&def, b.condition));
                // After each block, its questionnaire speaks of how it was flown.
                let q = card(
                    &plan,
                    &s,
                    Stage::Questionnaire {
                        after_block: Some(b.index),
                    },
                    false,
                    None,
                    "",
                    false,
                )
                .html;
                assert_eq!(
                    q.contains("with the assistant"),
                    b.condition.assisted() && b.condition != crate::Condition::Copilot,
                    "{}: the questionnaire after block {} ({:?})",
                    def.id,
                    b.index,
                    b.condition
                );
                all.push(q);
            }
            for stage in [Stage::Consent, Stage::Instructions, Stage::Complete] {
                all.push(card(&plan, &s, stage, false, None, "", false).html);
            }
            // On a phone the instructions speak of the buttons under the game, not of keys.
            let touch = card(&plan, &s, Stage::Instructions, false, None, "", true).html;
            assert!(
                touch.contains("buttons under the game")
                    && !instructions(&def, true).to_lowercase().contains("key"),
                "{}: {touch}",
                def.id
            );
            all.push(touch);
            let assisted = plan
                .blocks
                .iter()
                .filter(|b| b.condition.assisted())
                .count();
            let joined = all.join("\n").to_lowercase();
            // Counted words agree with their counts, and a study with one assisted block
            // does not speak of several.
            assert!(!joined.contains(" 1 episodes"), "{}: '1 episodes'", def.id);
            assert!(
                assisted > 1 || !joined.contains("blocks with the assistant"),
                "{}: 'blocks with the assistant' with {assisted} such block",
                def.id
            );
            assert!(
                !joined.contains("copilot"),
                "{}: 'copilot' in participant text",
                def.id
            );
            assert!(
                joined.contains(craft) && !joined.contains(other),
                "{}",
                def.id
            );
            assert!(
                joined.contains("you fly alone, without the assistant"),
                "{}",
                def.id
            );
        }
    }

    /// A study without touch instructions still tells a phone what the buttons are.
    #[test]
    fn a_phone_reads_of_the_buttons_under_the_game() {
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        assert!(instructions(&def, false).contains("arrow keys"));
        assert!(!instructions(&def, true).contains("arrow keys"));
        def.instructions_touch = None;
        let t = instructions(&def, true);
        assert!(t.starts_with(&def.instructions) && t.contains("buttons under the game"));
        def.instructions_touch = Some(" ".into());
        assert!(def.validate().is_err());
    }

    /// A phone got a game it could not fly, with no word of it.
    #[test]
    fn a_keyboard_only_study_tells_a_phone_before_consent() {
        use crate::definition::Device;
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        assert_eq!(def.devices, Device::ALL.to_vec());
        assert_eq!(device_note(&def, true), None, "touch is allowed");
        def.devices = vec![Device::Keyboard];
        assert!(device_note(&def, true).unwrap().contains("a keyboard,"));
        assert_eq!(device_note(&def, false), None, "a computer can fly it");
        def.devices.clear();
        assert!(def.validate().is_err());
    }

    #[test]
    fn a_study_names_its_copilot() {
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        def.copilot_name = "co-pilot".into();
        def.validate().unwrap();
        assert_eq!(
            crate::Condition::Copilot.label(&def.copilot_name),
            "The co-pilot flies alone (watch)"
        );
        assert!(block_hint(&def, crate::Condition::Pilot).contains("co-pilot is off"));
        assert!(
            !def.override_cue,
            "the cue is off by default, as in the paper"
        );
        assert_eq!(override_cue_text(&def), "The co-pilot changed your input");
        def.copilot_name = String::new();
        assert!(def.validate().is_err());
    }

    fn setup(participant: &str) -> (Plan, Session) {
        let mut def =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        def.completion_code = Some("C<1>".into());
        let s = Session::new(
            def.clone(),
            participant.into(),
            0,
            Platform::default(),
            "t".into(),
        );
        (Plan::new(&def, 0), s)
    }

    #[test]
    fn every_stage_has_its_button_and_escapes_what_it_shows() {
        let (plan, s) = setup("<b>P1</b>");
        let at = |stage| card(&plan, &s, stage, false, Some("a & b"), "← steer", false);
        let consent = at(Stage::Consent);
        assert!(consent.html.contains(CONSENT_BUTTON));
        assert!(consent.html.contains("&lt;b&gt;P1&lt;/b&gt;") && !consent.html.contains("<b>P1"));
        assert!(consent.html.contains("a &amp; b"));
        assert!(at(Stage::Instructions).html.contains("← steer"));
        let q = at(Stage::Questionnaire {
            after_block: Some(1),
        });
        assert!(q.html.contains(SUBMIT_BUTTON) && q.html.contains("type=\"radio\""));
        let done = at(Stage::Complete);
        assert!(done.html.contains("C&lt;1&gt;") && done.html.contains(JSON_BUTTON));
    }

    #[test]
    fn a_new_block_waits_for_its_break_but_a_resumed_one_does_not() {
        let (plan, s) = setup("P1");
        let block = Stage::Block {
            block: 1,
            episode: 0,
        };
        let fresh = card(&plan, &s, block, false, None, "", false);
        assert_eq!(fresh.pause_s, s.study.pause_between_blocks_s);
        assert!(fresh.html.contains("The practice is over"));
        assert_eq!(card(&plan, &s, block, true, None, "", false).pause_s, 0.0);
        let middle = card(
            &plan,
            &s,
            Stage::Block {
                block: 1,
                episode: 3,
            },
            false,
            None,
            "",
            false,
        );
        assert_eq!(middle.pause_s, 0.0);
        assert!(middle.html.contains("continuing at episode 4"));
    }
}
