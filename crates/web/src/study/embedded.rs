//! One block of a study flown as a jsPsych trial (the plugin in `jspsych/`): the page's own
//! study run, entered at the block the trial names and left when that block is done.
//!
//! Contract: the timeline's own trials stand for the study's consent, instructions and
//! questionnaires (the run is prepared without questions, and consent and instructions are
//! stamped when the first block's trial starts). A trial whose block the session has already
//! flown (the timeline re-run after a reload) ends at once with that block's stored records;
//! the block in progress resumes at its episode; a block asked for before an earlier one is
//! flown, or one the plan does not have, ends the trial with a message and flies nothing. The
//! trial ends, with [`sa_study::jspsych::trial_data`], only once every write of the block has
//! committed to IndexedDB, and its frame loop and worker stop with it.

use js_sys::Function;
use wasm_bindgen::JsValue;

use super::StudyRun;
use super::cards::render_stage;
use super::persistence::iso_now;
use sa_study::Stage;

/// The trial: its block and how to end it.
pub struct Trial {
    pub block: usize,
    resolve: Function,
    reject: Function,
    /// The block was flown (an episode finished) in this trial, not only read back.
    pub flew: bool,
    /// The block is over: end the trial once the writes have committed.
    ending: bool,
    pub done: bool,
}

impl Trial {
    pub fn new(block: usize, resolve: Function, reject: Function) -> Trial {
        Trial {
            block,
            resolve,
            reject,
            flew: false,
            ending: false,
            done: false,
        }
    }
}

impl StudyRun {
    /// Starts the trial's block, or ends the trial at once (see the module contract).
    pub(super) fn enter_trial(&mut self) {
        let Some(block) = self.embedded.as_ref().map(|t| t.block) else {
            return;
        };
        let n = self.plan.blocks.len();
        if block >= n {
            return self.fail_trial(&format!(
                "block {block} is not in the study '{}': its plan has {n} blocks, 0 to {}{}",
                self.session.study.id,
                n.saturating_sub(1),
                if self.session.study.practice_episodes > 0 {
                    " (block 0 is the practice)"
                } else {
                    ""
                }
            ));
        }
        let now = iso_now();
        if self.session.consented_at.is_none() {
            self.session.consented_at = Some(now.clone());
        }
        if self.session.instructed_at.is_none() {
            self.session.instructed_at = Some(now);
        }
        self.save_meta();
        self.advance();
        match self.stage {
            Stage::Block { block: b, episode } if b == block => {
                // A break is taken before a block, not again when one resumes mid-way.
                self.skip_break = episode > 0;
                render_stage(self, None);
            }
            Stage::Block { block: b, .. } if b < block => self.fail_trial(&format!(
                "block {block} comes after block {b}, which is not flown yet: the timeline \
                 must fly the study's blocks in order"
            )),
            _ => self.end_trial(),
        }
    }

    /// The stage moved on: whether the trial's block is over (then it ends, see
    /// [`StudyRun::poll_trial`]); a run outside a trial shows the next card.
    pub(super) fn show_stage(&mut self) {
        match self.embedded.as_mut() {
            None => render_stage(self, None),
            Some(t) => match self.stage {
                Stage::Block { block, .. } if block == t.block => render_stage(self, None),
                _ => self.end_trial(),
            },
        }
    }

    fn end_trial(&mut self) {
        self.playing = false;
        if let Some(t) = self.embedded.as_mut() {
            t.ending = true;
        }
        self.poll_trial();
    }

    /// Ends the trial once its block's writes have committed (called every frame).
    pub(super) fn poll_trial(&mut self) {
        let Some(t) = self.embedded.as_ref() else {
            return;
        };
        if !t.ending || t.done || self.store.save.borrow().pending > 0 {
            return;
        }
        let data = sa_study::jspsych::trial_data(&self.session, &self.plan, t.block, !t.flew);
        let json = serde_json::to_string(&data).expect("a trial's data serializes");
        let _ = t.resolve.call1(&JsValue::NULL, &JsValue::from_str(&json));
        if let Some(t) = self.embedded.as_mut() {
            t.done = true;
        }
    }

    /// Ends the trial with `why`, flying nothing more.
    pub(super) fn fail_trial(&mut self, why: &str) {
        self.playing = false;
        if let Some(t) = self.embedded.as_mut()
            && !t.done
        {
            t.done = true;
            let _ = t.reject.call1(&JsValue::NULL, &JsValue::from_str(why));
        }
    }
}
