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
use crate::dom::{self, by_id, set_text};
use crate::window;
use sa_game::input::help_text_with;
use sa_study::definition::ItemKind;
use sa_study::record::Answers;
use sa_study::{Stage, cards};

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

pub fn click(id: &str, f: impl FnMut() + 'static) {
    if let Err(e) = dom::on_click(id, f) {
        dom::error(&e.to_string());
    }
}

/// Draws the card for the current stage (built by `study::cards`) and wires its buttons.
pub fn render_stage(st: &StudyRun, note: Option<&str>) {
    let def = &st.session.study;
    // The panel beside the game speaks of the block at hand: its condition's hint and keys
    // (no copilot's key in a block flown alone); before and after the blocks, the keys in the
    // study's words and no hint.
    let condition = match st.stage {
        Stage::Block { block, .. } => Some(st.plan.blocks[block].condition),
        _ => None,
    };
    let name = def.copilot_name.as_str();
    let bindings = help_text_with(
        def.scene,
        match condition {
            Some(c) if !c.assisted() => None,
            _ => Some(name),
        },
    );
    set_text("bindings", &bindings);
    set_text(
        "hud-hint",
        &condition.map_or(String::new(), |c| cards::block_hint(def, c)),
    );
    let c = cards::card(
        &st.plan,
        &st.session,
        st.stage,
        st.skip_break,
        note,
        &bindings,
        crate::input::touch_only(),
    );
    show_card(&c.html);
    let on = |id: &str, event: fn() -> Event| {
        let q = st.events.clone();
        click(id, move || q.borrow_mut().push(event()));
    };
    match st.stage {
        Stage::Consent => {
            click(cards::FULLSCREEN_BUTTON, || {
                if let Some(d) = window().document().and_then(|d| d.document_element()) {
                    let _ = d.request_fullscreen();
                }
            });
            on(cards::CONSENT_BUTTON, || Event::Consented);
            focus(&format!("#{}", cards::CONSENT_BUTTON));
        }
        Stage::Instructions => {
            on(cards::INSTRUCTED_BUTTON, || Event::Instructed);
            focus(&format!("#{}", cards::INSTRUCTED_BUTTON));
        }
        Stage::Block { block, episode } => {
            let q = st.events.clone();
            click(cards::START_BUTTON, move || {
                q.borrow_mut().push(Event::StartBlock { block, episode })
            });
            countdown(c.pause_s);
        }
        Stage::Questionnaire { after_block } => {
            let q = st.events.clone();
            click(cards::SUBMIT_BUTTON, move || {
                q.borrow_mut().push(Event::Submit { after_block })
            });
            // The first question itself, not its first radio: an arrow key still held from
            // the last flight would choose an answer there.
            focus("#study-card fieldset, #study-card textarea");
        }
        Stage::Complete => {
            on(cards::JSON_BUTTON, || Event::DownloadJson);
            focus(&format!("#{}", cards::JSON_BUTTON));
            on(cards::CSV_BUTTON, || Event::DownloadCsv);
            super::upload::finish(st);
        }
    }
}

/// Moves the keyboard's focus to the card's first element matching `selector` (its primary
/// button, a questionnaire's first question), so a participant with a hand on the arrow keys
/// goes on with Enter or Space, and a screen reader starts there.
fn focus(selector: &str) {
    focus_within(selector.to_string(), 20);
}

/// Tries again every 100 ms, `tries` times: the first card is drawn before the page is shown,
/// and nothing hidden takes the focus.
fn focus_within(selector: String, tries: u32) {
    let Some(e) = card()
        .and_then(|c| c.query_selector(&selector).ok().flatten())
        .and_then(|e| e.dyn_into::<web_sys::HtmlElement>().ok())
    else {
        return;
    };
    let _ = e.focus();
    let doc = window().document();
    let taken = doc
        .and_then(|d| d.active_element())
        .is_some_and(|a| a == *e.as_ref());
    if !taken && tries > 1 {
        let again = Closure::once_into_js(move || focus_within(selector, tries - 1));
        let _ = window()
            .set_timeout_with_callback_and_timeout_and_arguments_0(again.unchecked_ref(), 100);
    }
}

/// Enables the start button after `seconds`, counting down, then focuses it.
fn countdown(seconds: f32) {
    let end = crate::now() + f64::from(seconds) * 1000.0;
    type Tick = Rc<RefCell<Option<Closure<dyn FnMut()>>>>;
    let tick: Tick = Rc::new(RefCell::new(None));
    let tick2 = tick.clone();
    *tick.borrow_mut() = Some(Closure::new(move || {
        let left = (end - crate::now()) / 1000.0;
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
            focus("#study-start");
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
    items: &[sa_study::Item],
    after_block: Option<usize>,
    condition: Option<sa_study::Condition>,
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
