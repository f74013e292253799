//! The game as a jsPsych trial: the plugin (`jspsych/`) sets `globalThis.saEmbedded`,
//! imports this module (so its start function leaves the page alone) and calls
//! [`run_block`] for each trial, on a display element holding the game page's own elements.
//!
//! Contract: a trial is one block of a study, named by the same query a study link has
//! (`study=…&participant=…&episodes=…`), prepared, checked and resumed exactly as on the
//! study page (`study::prepare`), with the questionnaires left to the timeline; the
//! returned promise resolves with the trial's data as JSON (`sa_study::jspsych`) when the
//! block is over and its records are committed, and rejects with a message for the
//! participant and the researcher when the query or the block is refused, or the study cannot
//! go on. `base` is where the game's files are (its site, ending in `/`); `module` and
//! `wasm` are this module's own URLs, for the learner's worker.

use wasm_bindgen::prelude::*;

use super::error::PageError;
use super::study::embedded::Trial;
use super::{StartError, fetch, launch, learner, study};

/// Whether the page imported this module to run trials itself (the jsPsych plugin).
pub fn embedded() -> bool {
    js_sys::Reflect::get(&js_sys::global(), &JsValue::from_str("saEmbedded"))
        .is_ok_and(|v| v.is_truthy())
}

/// Flies block `block` (0-based; 0 is the practice when the study has one) of the study
/// `search` names (see the module contract).
#[wasm_bindgen(js_name = runBlock)]
pub fn run_block(
    search: String,
    block: u32,
    base: String,
    module: String,
    wasm: String,
) -> js_sys::Promise {
    fetch::set_base(&base);
    learner::name_module(module, wasm);
    js_sys::Promise::new(&mut |resolve, reject| {
        let search = search.clone();
        let on_panic = reject.clone();
        std::panic::set_hook(Box::new(move |info| {
            let _ = on_panic.call1(
                &JsValue::NULL,
                &JsValue::from_str(&format!("the game stopped with an internal error: {info}")),
            );
        }));
        wasm_bindgen_futures::spawn_local(async move {
            let refuse = reject.clone();
            if let Err(e) = start_trial(&search, block as usize, resolve, reject).await {
                let _ = refuse.call1(&JsValue::NULL, &JsValue::from_str(&e.to_string()));
            }
        });
    })
}

async fn start_trial(
    search: &str,
    block: usize,
    resolve: js_sys::Function,
    reject: js_sys::Function,
) -> Result<(), StartError> {
    let mut p = study::prepare(search.trim_start_matches('?')).await?;
    let def = &p.run.session.study;
    // The timeline asks the questions (jsPsych's survey plugins); a study that asks its own
    // would wait for answers no trial gives.
    if !def.block_questions.is_empty() || !def.final_questions.is_empty() {
        return Err(StartError::Page(PageError::cannot(format!(
            "run the study '{}' in a jsPsych timeline: it asks its own questionnaires \
             (block_questions, final_questions), which a timeline asks with its own plugins; \
             use a study file without them, as lander-jspsych is",
            def.id
        ))));
    }
    p.run.embedded = Some(Trial::new(block, resolve, reject));
    launch(Some(p), &[]).await
}
