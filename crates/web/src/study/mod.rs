//! Study mode in the page (`?study=NAME`): the participant's path from consent to the
//! completion screen as a [`Driver`] of the frame loop, with every finished episode written
//! to IndexedDB, resume on reload, export, and the optional upload.
//!
//! Contract: the cards' buttons queue [`Event`]s; the driver handles them at the start of the
//! next frame, with the game in hand (no global, no callback touching the app). Each
//! finished episode is committed before it counts as saved; reopening the same URL reads
//! the record back and continues at the stage it implies, so a closed tab loses at most the
//! episode in progress. Nothing leaves the browser unless the study names an upload address.
//! What the page shows and the keys it stores under come from `study::progress`.

pub mod cards;
pub mod embedded;
mod persistence;
pub mod researcher;
mod upload;

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::JsValue;

use super::app::{Ctx, Driver};
use super::dom::{self, by_id, set_text};
use super::{now, window};
use sa_episode::episode::EpisodeRecord;
use sa_game::protocol::{self, StoredLearner};
use sa_game::shipped_copilot;
use sa_study::progress::{episode_key, learner_key, meta_key, progress_text, snapshot_key};
use sa_study::record::{CopilotSnapshot, Environment, EpisodeLog, Session, file_safe};
use sa_study::{Plan, Stage};

use cards::render_stage;
pub use persistence::{PrepareError, Prepared, prepare};
use persistence::{Store, iso_now};

/// What a card's button asks for.
pub enum Event {
    Consented,
    Instructed,
    StartBlock { block: usize, episode: u32 },
    Submit { after_block: Option<usize> },
    DownloadJson,
    DownloadCsv,
}

pub struct StudyRun {
    pub plan: Plan,
    pub session: Session,
    store: Store,
    /// The receiver's queue when the study is sent as it goes.
    pieces: Option<upload::Pieces>,
    /// Whether the browser agreed to keep the study's storage (`None`: not answered).
    persisted: Rc<RefCell<Option<bool>>>,
    pub stage: Stage,
    /// The scene steps only while a block is being played.
    pub playing: bool,
    /// The block whose last episode finished, waiting for its training to end.
    block_ending: Option<usize>,
    /// An assisted episode's training is running; save the copilot when it ends.
    copilot_dirty: bool,
    /// The fingerprint of the learner last stored.
    learner_hash: Option<String>,
    /// The worker's stored learner after the last episode's training, to store.
    saved_learner: Option<crate::learner::Saved>,
    /// The learner failed: nothing goes on (the record holds what was flown).
    stopped: bool,
    /// Whether the override cue is on screen.
    pub cue_shown: bool,
    /// The countdown's text on screen, if any.
    countdown: Option<String>,
    episode_started_ms: f64,
    /// The page was reopened on a session already under way.
    resumed: bool,
    /// The block card shown on reopening starts at once (the break was taken before the
    /// reload); cleared when a block starts, so every later block waits for its break (it
    /// once stayed set, and every later block card after a reload skipped its break).
    skip_break: bool,
    upload: Rc<RefCell<String>>,
    events: Rc<RefCell<Vec<Event>>>,
    /// A jsPsych trial flying one block (see `embedded`); `None` on the study's own page.
    pub embedded: Option<embedded::Trial>,
}

impl StudyRun {
    fn sid(&self) -> String {
        self.session.session_id.clone()
    }

    /// The session without its episodes and weights (those are stored one per record); sent
    /// as a piece too, with the answers so far.
    fn save_meta(&self) {
        let meta = serde_json::to_string(&self.session.header()).expect("a session serializes");
        if let Some(p) = &self.pieces {
            p.push(meta.clone());
        }
        self.store.write(meta_key(&self.sid()), meta);
    }

    /// Sends an episode or a copilot snapshot as a piece: the header with that item.
    fn send_piece(&self, episode: Option<&EpisodeLog>, copilot: Option<&CopilotSnapshot>) {
        let Some(p) = &self.pieces else { return };
        let mut piece = self.session.header();
        piece.episodes.extend(episode.cloned());
        piece.copilots.extend(copilot.cloned());
        p.push(serde_json::to_string(&piece).expect("a session serializes"));
    }

    /// Queues every part of the session (after a reload: what was queued then is gone).
    fn resend_everything(&self) {
        for e in &self.session.episodes {
            self.send_piece(Some(e), None);
        }
        for c in &self.session.copilots {
            self.send_piece(None, Some(c));
        }
    }

    fn advance(&mut self) {
        self.stage = self
            .session
            .stage(&self.plan, !self.session.study.final_questions.is_empty());
        if self.stage == Stage::Complete && self.session.completed_at.is_none() {
            self.session.completed_at = Some(iso_now());
            self.save_meta();
        }
    }

    /// Saves the session's header, moves to the stage it now implies and shows its card.
    fn save_and_advance(&mut self) {
        self.save_meta();
        self.advance();
        self.show_stage();
    }

    fn json(&self) -> String {
        serde_json::to_string(&self.session).expect("a session serializes")
    }

    fn file_stem(&self) -> String {
        format!("study-{}", file_safe(&self.session.session_id))
    }

    fn download_json(&self) {
        dom::download(
            &format!("{}.json", self.file_stem()),
            self.json().as_bytes(),
            "application/json",
        );
    }

    /// Shows the first card and wires the panel; the run then drives the page's frames.
    pub fn install(self, note: Option<String>) -> StudyRun {
        if let Some(b) = window().document().and_then(|d| d.body()) {
            let _ = b.class_list().add_1("study-mode");
        }
        let title = &self.session.study.title;
        set_text("page-title", if title.is_empty() { "Study" } else { title });
        let mut this = self;
        if this.embedded.is_some() {
            this.enter_trial();
        } else {
            render_stage(&this, note.as_deref());
        }
        let s = this;
        let q = s.events.clone();
        cards::click("study-save-now", move || {
            q.borrow_mut().push(Event::DownloadJson)
        });
        s
    }

    fn start_block(&mut self, ctx: &mut Ctx, block: usize, episode: u32) {
        let def = self.session.study.clone();
        let b = self.plan.blocks[block].clone();
        if self.session.environment.is_none() {
            let w = window();
            let num = |v: Result<JsValue, JsValue>| v.ok().and_then(|v| v.as_f64()).unwrap_or(0.0);
            self.session.environment = Some(Environment {
                user_agent: w.navigator().user_agent().unwrap_or_default(),
                window_width: num(w.inner_width()) as u32,
                window_height: num(w.inner_height()) as u32,
                device_pixel_ratio: w.device_pixel_ratio(),
                refresh_hz: ctx.stats.refresh_hz(),
                backend: ctx.gpu.backend.clone(),
                fullscreen: w
                    .document()
                    .is_some_and(|d| d.fullscreen_element().is_some()),
            });
            self.save_meta();
        }
        // The copilot carries over from block to block.
        let copilot = ctx.game.replace_copilot(shipped_copilot(def.scene));
        let mut game = match protocol::block_game(&def, &self.plan, block, copilot) {
            Ok(g) => g,
            Err(e) => {
                dom::show_fatal(&format!("The block could not start: {e}"));
                return;
            }
        };
        if ctx.trainer.is_some() {
            // Training runs in the worker, beside the frames: the pause is the study's own,
            // and an episode whose training outlasts it waits (see `protocol::pause_s`).
            game.train_remotely();
        }
        set_text("hud-hint", &sa_study::cards::block_hint(&def, b.condition));
        game.restart_at(episode);
        ctx.game = game;
        ctx.exhaust.clear();
        self.stage = Stage::Block { block, episode };
        self.playing = true;
        self.skip_break = false;
        self.episode_started_ms = now();
        cards::hide_card();
        if let Ok(c) = by_id("game") {
            let _ = c.unchecked_into::<web_sys::HtmlElement>().focus();
        }
    }

    fn submit(&mut self, after_block: Option<usize>) {
        let def = &self.session.study;
        let items = match after_block {
            Some(_) => &def.block_questions,
            None => &def.final_questions,
        };
        let condition = after_block.map(|b| self.plan.blocks[b].condition);
        match cards::read_answers(items, after_block, condition) {
            Ok(answers) => {
                self.session.answers.push(answers);
                self.save_and_advance();
            }
            Err(missing) => set_text(
                "study-form-error",
                &format!("Please answer: {}", missing.join(" · ")),
            ),
        }
    }

    /// The countdown over the game between episodes (see `cards::countdown_text`).
    fn show_countdown(&mut self, left: Option<f64>) {
        let text = left.map(sa_study::cards::countdown_text);
        if text == self.countdown {
            return;
        }
        if let Ok(e) = by_id("countdown") {
            e.set_text_content(text.as_deref());
            let _ = match text {
                Some(_) => e.class_list().remove_1("hidden"),
                None => e.class_list().add_1("hidden"),
            };
        }
        self.countdown = text;
    }

    fn stage_json(&self) -> serde_json::Value {
        match self.stage {
            Stage::Consent => serde_json::json!({"stage": "consent"}),
            Stage::Instructions => serde_json::json!({"stage": "instructions"}),
            Stage::Block { block, episode } => {
                serde_json::json!({"stage": "block", "block": block, "episode": episode})
            }
            Stage::Questionnaire { after_block } => {
                serde_json::json!({"stage": "questionnaire", "after_block": after_block})
            }
            Stage::Complete => serde_json::json!({"stage": "complete"}),
        }
    }
}

impl Driver for StudyRun {
    fn shows_belief(&self) -> bool {
        false
    }

    fn learner_episodes(&self) -> Option<usize> {
        Some(self.session.episodes.len())
    }

    fn learner_whole_state(&self) -> bool {
        self.block_ending.is_some()
    }

    fn learner_answered(&mut self, _ctx: &mut Ctx, saved: Option<crate::learner::Saved>) {
        self.saved_learner = saved;
    }

    fn learner_failed(&mut self, _ctx: &mut Ctx, why: &str) {
        // The next episode would fly another copilot than the record's: the study stops,
        // with every finished episode already stored.
        self.stopped = true;
        self.playing = false;
        self.fail_trial(&format!("the assistant's learning stopped ({why})"));
        dom::show_fatal(&format!(
            "The study cannot go on in this browser: the assistant's learning stopped ({why}). \
             Every flight you finished is saved here: please download your data with the \
             button \"Download my data so far\" and send it to the researcher."
        ));
    }

    fn playing(&self) -> bool {
        self.playing
    }

    fn finished(&self) -> bool {
        self.embedded.as_ref().is_some_and(|t| t.done)
    }

    fn before_frame(&mut self, ctx: &mut Ctx) {
        if self.playing && ctx.game.between() && self.episode_started_ms > 0.0 {
            // The next episode starts after the pause, in this frame or a later one: stamped
            // before the frame runs, it is the start of the frame that starts it, not of the
            // one before (a whole frame early on a slow machine: recorded pauses came out
            // shorter than they were).
            self.episode_started_ms = now();
        }
        let mut events = std::mem::take(&mut *self.events.borrow_mut());
        if self.stopped {
            // The learner failed: only the downloads still work (see `learner_failed`).
            events.retain(|e| matches!(e, Event::DownloadJson | Event::DownloadCsv));
        }
        for e in events {
            match e {
                Event::Consented => {
                    self.session.consented_at = Some(iso_now());
                    self.save_and_advance();
                }
                Event::Instructed => {
                    self.session.instructed_at = Some(iso_now());
                    self.save_and_advance();
                }
                Event::StartBlock { block, episode } => self.start_block(ctx, block, episode),
                Event::Submit { after_block } => self.submit(after_block),
                Event::DownloadJson => self.download_json(),
                Event::DownloadCsv => dom::download(
                    &format!("{}.csv", self.file_stem()),
                    Session::csv(std::slice::from_ref(&self.session)).as_bytes(),
                    "text/csv",
                ),
            }
        }
    }

    fn episode_finished(&mut self, ctx: &mut Ctx, r: EpisodeRecord) {
        let steps = std::mem::take(&mut ctx.game.steps);
        let clock = now();
        let Stage::Block { block, episode } = self.stage else {
            return;
        };
        let b = self.plan.blocks[block].clone();
        let mut log = protocol::episode_log(
            &self.session.study,
            &self.session.participant,
            &b,
            episode,
            &r,
            steps,
            self.episode_started_ms,
            clock,
            &ctx.game,
        );
        log.devices = ctx.devices.take();
        // The game counts the pause down by frame times, the next of which runs from this
        // frame's timestamp, before the end was stamped (this frame's work, longer on a busy
        // machine): the pause is lengthened by that, so it runs its whole length from the
        // recorded end.
        let stamped_late_s = ctx.last_time.map_or(0.0, |t| (clock - t).max(0.0) / 1000.0);
        ctx.game
            .set_pause(protocol::pause_s(&self.session.study) + stamped_late_s);
        self.store.write(
            episode_key(&self.sid(), &log),
            serde_json::to_string(&log).expect("an episode serializes"),
        );
        self.send_piece(Some(&log), None);
        let log_learned = log.learned;
        self.session.episodes.push(log);
        if let Some(t) = self.embedded.as_mut() {
            t.flew = true;
        }
        self.episode_started_ms = clock;
        if log_learned {
            self.copilot_dirty = true;
        }
        if episode + 1 >= b.episodes {
            self.playing = false;
            self.block_ending = Some(block);
        } else {
            self.stage = Stage::Block {
                block,
                episode: episode + 1,
            };
        }
    }

    /// Saves the copilot once training ends, closes a finished block, refreshes the bar.
    fn after_frame(&mut self, ctx: &mut Ctx) {
        if self.stopped {
            return;
        }
        let pending = ctx.game.training().pending;
        if pending == 0 && self.copilot_dirty {
            self.copilot_dirty = false;
            // The worker's learner is the copilot's state; trained here, the copilot's own.
            let (json, fingerprint) = match self.saved_learner.take() {
                Some(s) => (JsValue::from(s.json), s.fingerprint),
                None => {
                    let learner = StoredLearner::of(&self.session, ctx.game.copilot());
                    let json = serde_json::to_string(&learner).expect("a learner serializes");
                    (JsValue::from_str(&json), learner.fingerprint())
                }
            };
            self.learner_hash = Some(fingerprint);
            self.store.write_text(learner_key(&self.sid()), json);
            if let Some(block) = self.block_ending {
                let snap = protocol::block_snapshot(&self.session.study, block, ctx.game.copilot());
                self.store.write(
                    snapshot_key(&self.sid(), block),
                    serde_json::to_string(&snap).expect("a snapshot serializes"),
                );
                self.send_piece(None, Some(&snap));
                self.session.copilots.push(snap);
            }
        }
        if pending == 0 && !self.copilot_dirty && self.block_ending.take().is_some() {
            self.advance();
            self.show_stage();
        }
        self.poll_trial();
        let text = progress_text(&self.plan, self.stage, &self.store.save.borrow());
        set_text("study-bar", &text);
        self.show_countdown(ctx.game.pause_left().filter(|_| self.playing));
        let def = &self.session.study;
        let cue = def.override_cue && self.playing && ctx.overrode && ctx.keys.bits() != 0;
        if cue != self.cue_shown {
            self.cue_shown = cue;
            if let Ok(e) = by_id("cue") {
                e.set_text_content(Some(&sa_study::cards::override_cue_text(def)));
                let _ = if cue {
                    e.class_list().remove_1("hidden")
                } else {
                    e.class_list().add_1("hidden")
                };
            }
        }
    }

    fn state_json(&self) -> String {
        let s = self.store.save.borrow();
        serde_json::json!({
            "stage": self.stage_json(),
            "playing": self.playing,
            // A finished block waiting for the copilot's training before the next stage.
            "closing": self.block_ending.is_some(),
            "session_id": self.session.session_id,
            "participant_number": self.session.participant_number,
            "order": self.session.order,
            "episodes": self.session.episodes.len(),
            "answers": self.session.answers.len(),
            "copilots": self.session.copilots.len(),
            "visits": self.session.visits,
            "resumed": self.resumed,
            "pending_writes": s.pending,
            "saved_writes": s.saved,
            "save_failed": s.failed,
            "upload": *self.upload.borrow(),
            "pieces_unsent": self.pieces.as_ref().map(|p| p.unsent()),
            "pieces_sent": self.pieces.as_ref().map(|p| *p.sent.borrow()),
            "pieces_refused": self.pieces.as_ref().map(|p| p.refused.borrow().clone()),
            "storage_persisted": *self.persisted.borrow(),
            "number_source": self.session.number_source,
            "pilot_run": self.session.pilot_run,
            "preview": self.session.preview,
            "completed": self.session.completed_at.is_some(),
            "learner_hash": self.learner_hash,
        })
        .to_string()
    }
}
