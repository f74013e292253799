//! The study's cards: consent, instructions, the start of each block with its break, the
//! questionnaires and the completion screen, drawn over the game.
//!
//! Contract: a card's buttons only queue an [`Event`] for the study driver, which handles it
//! at the next frame; nothing here changes the session.

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::persistence::iso_now;
use super::{Event, StudyRun};
use crate::game::input::help_text;
use crate::sim::SceneKind;
use crate::study::Stage;
use crate::study::definition::ItemKind;
use crate::study::plan::BlockKind;
use crate::study::record::Answers;
use crate::web::dom::{self, by_id, set_text};
use crate::web::window;

pub fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn card() -> Option<web_sys::HtmlElement> {
    by_id("study-card").ok().map(|e| e.unchecked_into())
}

fn show_card(html: &str) {
    if let Some(c) = card() {
        c.set_inner_html(html);
    }
    if let Ok(o) = by_id("study") {
        let _ = o.class_list().remove_1("hidden");
    }
}

pub fn hide_card() {
    if let Ok(o) = by_id("study") {
        let _ = o.class_list().add_1("hidden");
    }
}

fn paragraphs(text: &str) -> String {
    text.split("\n\n")
        .map(|p| format!("<p>{}</p>", esc(p)))
        .collect()
}

/// The controls, from the one table the key handler reads.
fn bindings(scene: SceneKind) -> String {
    format!("<p class=\"keys\">{}</p>", esc(&help_text(scene)))
}

pub fn click(id: &str, f: impl FnMut() + 'static) {
    if let Err(e) = dom::on_click(id, f) {
        dom::error(&e);
    }
}

/// Draws the card for the current stage and wires its buttons.
pub fn render_stage(st: &StudyRun, note: Option<&str>) {
    let def = st.session.study.clone();
    let note_html = note
        .map(|n| format!("<p class=\"note\">{}</p>", esc(n)))
        .unwrap_or_default();
    match st.stage {
        Stage::Consent => {
            show_card(&format!(
                "<h2>{}</h2>{note_html}{}<p class=\"small\">Participant: {}</p>\
                 <button id=\"study-consent\">I agree to take part</button> \
                 <button id=\"study-fullscreen\">Full screen</button>",
                esc(if def.title.is_empty() {
                    "Study"
                } else {
                    &def.title
                }),
                paragraphs(&def.consent),
                esc(&st.session.participant)
            ));
            click("study-fullscreen", || {
                if let Some(d) = window().document().and_then(|d| d.document_element()) {
                    let _ = d.request_fullscreen();
                }
            });
            let q = st.events.clone();
            click("study-consent", move || {
                q.borrow_mut().push(Event::Consented)
            });
        }
        Stage::Instructions => {
            show_card(&format!(
                "<h2>How to play</h2>{note_html}{}{}<button id=\"study-instructed\">Start the practice</button>",
                paragraphs(&def.instructions),
                bindings(def.scene)
            ));
            let q = st.events.clone();
            click("study-instructed", move || {
                q.borrow_mut().push(Event::Instructed)
            });
        }
        Stage::Block { block, episode } => {
            let b = &st.plan.blocks[block];
            let first_test = b.kind == BlockKind::Test
                && st.plan.blocks[..block]
                    .iter()
                    .all(|x| x.kind == BlockKind::Practice);
            let pause = if episode == 0 && block > 0 && !st.resumed {
                def.pause_between_blocks_s
            } else {
                0.0
            };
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
            show_card(&format!(
                "<h2>{}</h2>{note_html}<p>{}: {} episodes.</p>{}\
                 <p id=\"study-countdown\"></p><button id=\"study-start\" disabled>Start</button>",
                esc(&heading),
                esc(b.condition.label()),
                b.episodes,
                bindings(def.scene)
            ));
            let q = st.events.clone();
            click("study-start", move || {
                q.borrow_mut().push(Event::StartBlock { block, episode })
            });
            countdown(pause);
        }
        Stage::Questionnaire { after_block } => {
            let items = match after_block {
                Some(_) => &def.block_questions,
                None => &def.final_questions,
            };
            let mut html = String::from(match after_block {
                Some(_) => "<h2>About the block you just flew with the assistant</h2>",
                None => "<h2>A last few questions</h2>",
            });
            html.push_str(&note_html);
            html.push_str("<form id=\"study-form\" onsubmit=\"return false\">");
            for item in items {
                match item.kind {
                    ItemKind::Likert7 => {
                        html.push_str(&format!(
                            "<fieldset class=\"likert\"><legend>{}</legend><span class=\"small\">{}</span>",
                            esc(&item.text),
                            esc(&item.low)
                        ));
                        for v in 1..=7 {
                            html.push_str(&format!(
                                "<label><input type=\"radio\" name=\"q-{id}\" value=\"{v}\">{v}</label>",
                                id = esc(&item.id)
                            ));
                        }
                        html.push_str(&format!(
                            "<span class=\"small\">{}</span></fieldset>",
                            esc(&item.high)
                        ));
                    }
                    ItemKind::Text => html.push_str(&format!(
                        "<label class=\"text\">{}<textarea name=\"q-{}\" rows=\"3\"></textarea></label>",
                        esc(&item.text),
                        esc(&item.id)
                    )),
                }
            }
            html.push_str(
                "<p id=\"study-form-error\" class=\"error\"></p><button id=\"study-submit\">Continue</button></form>",
            );
            show_card(&html);
            let q = st.events.clone();
            click("study-submit", move || {
                q.borrow_mut().push(Event::Submit { after_block })
            });
        }
        Stage::Complete => {
            let code = def
                .completion_code
                .as_ref()
                .map(|c| {
                    format!(
                        "<p>Your completion code: <strong id=\"study-code\">{}</strong></p>",
                        esc(c)
                    )
                })
                .unwrap_or_default();
            show_card(&format!(
                "<h2>Thank you!</h2>{note_html}<p>The study is complete.</p>{code}\
                 <p id=\"study-upload\"></p>\
                 <p><button id=\"study-json\">Download my data (JSON)</button> \
                 <button id=\"study-csv\">Download a summary (CSV)</button></p>\
                 <p id=\"study-redirect\"></p>"
            ));
            let q = st.events.clone();
            click("study-json", move || {
                q.borrow_mut().push(Event::DownloadJson)
            });
            let q = st.events.clone();
            click("study-csv", move || q.borrow_mut().push(Event::DownloadCsv));
            super::upload::finish(st);
        }
    }
}

/// Enables the start button after `seconds`, counting down.
fn countdown(seconds: f32) {
    let end = crate::web::now() + f64::from(seconds) * 1000.0;
    type Tick = Rc<RefCell<Option<Closure<dyn FnMut()>>>>;
    let tick: Tick = Rc::new(RefCell::new(None));
    let tick2 = tick.clone();
    *tick.borrow_mut() = Some(Closure::new(move || {
        let left = (end - crate::web::now()) / 1000.0;
        if left > 0.0 {
            set_text(
                "study-countdown",
                &format!("Short break: {:.0} s", left.ceil()),
            );
            if let Some(cb) = tick2.borrow().as_ref() {
                let _ = window().set_timeout_with_callback_and_timeout_and_arguments_0(
                    cb.as_ref().unchecked_ref(),
                    200,
                );
            }
        } else {
            set_text("study-countdown", "");
            if let Ok(b) = by_id("study-start") {
                let _ = b.remove_attribute("disabled");
            }
            // Break the cycle: this closure is done.
            tick2.borrow_mut().take();
        }
    }));
    if let Some(cb) = tick.borrow().as_ref() {
        let _ = window()
            .set_timeout_with_callback_and_timeout_and_arguments_0(cb.as_ref().unchecked_ref(), 0);
    }
}

/// Reads the questionnaire's form: the answers, or the texts of the required items left
/// unanswered.
pub fn read_answers(
    items: &[crate::study::Item],
    after_block: Option<usize>,
    condition: Option<crate::study::Condition>,
) -> Result<Answers, Vec<String>> {
    let Some(doc) = window().document() else {
        return Err(vec!["the page has no document".into()]);
    };
    let mut answers = Answers {
        after_block,
        condition,
        at: iso_now(),
        likert: Default::default(),
        text: Default::default(),
    };
    let mut missing = Vec::new();
    for item in items {
        match item.kind {
            ItemKind::Likert7 => {
                let sel = format!("input[name=\"q-{}\"]:checked", item.id);
                let v = doc
                    .query_selector(&sel)
                    .ok()
                    .flatten()
                    .and_then(|e| e.dyn_into::<web_sys::HtmlInputElement>().ok())
                    .and_then(|i| i.value().parse::<u8>().ok());
                match v {
                    Some(v) => {
                        answers.likert.insert(item.id.clone(), v);
                    }
                    None if item.required => missing.push(item.text.clone()),
                    None => {}
                }
            }
            ItemKind::Text => {
                let sel = format!("textarea[name=\"q-{}\"]", item.id);
                if let Some(t) = doc
                    .query_selector(&sel)
                    .ok()
                    .flatten()
                    .and_then(|e| e.dyn_into::<web_sys::HtmlTextAreaElement>().ok())
                {
                    let v = t.value();
                    if !v.trim().is_empty() {
                        answers.text.insert(item.id.clone(), v);
                    }
                }
            }
        }
    }
    if missing.is_empty() {
        Ok(answers)
    } else {
        Err(missing)
    }
}
