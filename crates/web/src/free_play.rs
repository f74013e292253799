//! Free play: the page without a study. The settings form, the copilot kept in this browser
//! across reloads, and its export / import / reset buttons.
//!
//! Contract: the buttons only queue what they ask for; the frame loop carries it out in
//! [`Driver::before_frame`], so no callback touches the game. A bad import names the file and
//! changes nothing. The copilot is saved in localStorage whenever training has finished.
//! Training runs in the page's worker, as in a study (`learner`): a copilot reset or
//! imported gets a new learner, and a learner that fails leaves the copilot flying as it last
//! learned, with a message. With you and the copilot flying together, an episode waits at
//! its start for your first key, so the copilot does not fly off alone while you read.

use std::cell::RefCell;
use std::rc::Rc;

use super::app::{Ctx, Driver};
use super::error::PageError;
use super::learner::Trainer;
use super::{dom, storage};
use sa_agent::copilot::Copilot;
use sa_agent::dqn::DqnConfig;
use sa_agent::weights;
use sa_episode::pilots::decoding::{
    CopilotPlan, DEFAULT_BETA, DecoderKind, DecodingError, assisted_copilot, attach_decoder,
};
use sa_game::{Mode, load_copilot, shipped_copilot};
use sa_sim::{Preset, SceneKind};

enum Request {
    Export,
    Reset,
    Import(Vec<(String, Vec<u8>)>),
}

pub struct FreePlay {
    requests: Rc<RefCell<Vec<Request>>>,
    /// The updates count of the copilot last saved in this browser.
    saved_updates: u64,
    /// What the copilot is told of the pilot, and under which preset's user model.
    decoder: DecoderKind,
    preset: Preset,
    /// `copilot=recurrent`: the page's recurrent copilot, saved under its own key.
    recurrent: bool,
    /// Whether episodes wait for the pilot's first key (you with the copilot).
    waits_for_pilot: bool,
    /// Whether this frame's episode is waiting for it.
    holding: bool,
}

/// The copilot a fresh start gets: the shipped raw copilot (pretrained with the no-op
/// pilot), or for a decoder the optimal pilot's network reading the decoded pad, fine-tuned
/// from there.
fn fresh_copilot(
    scene: SceneKind,
    preset: Preset,
    decoder: DecoderKind,
    recurrent: bool,
) -> Result<Copilot, DecodingError> {
    if recurrent {
        return sa_game::recurrent_copilot(scene, preset, decoder);
    }
    match decoder {
        DecoderKind::Raw => Ok(shipped_copilot(scene)),
        d => {
            let plan = CopilotPlan {
                decoder: d,
                warm_start: true,
                ..CopilotPlan::default()
            };
            assisted_copilot(scene, preset, plan, DqnConfig::fine_tuning(), 0)
        }
    }
}

/// The copilot free play starts from: the one saved in this browser for this decoder, else a
/// fresh one, with the words the HUD shows for it.
pub fn start_copilot(
    scene: SceneKind,
    preset: Preset,
    decoder: DecoderKind,
    recurrent: bool,
) -> Result<(Copilot, &'static str), PageError> {
    let fresh = match (decoder, recurrent) {
        (DecoderKind::Raw, false) => "shipped (pretrained with the no-op pilot)",
        (DecoderKind::Raw, true) => "recurrent, from scratch (nothing is shipped for it)",
        (DecoderKind::Bayes, false) => "the optimal pilot's network on the Bayesian decoder's pad",
        (DecoderKind::Bayes, true) => {
            "recurrent, from the optimal pilot's network on the Bayesian decoder's pad"
        }
        (DecoderKind::Lstm, false) => "the optimal pilot's network on the LSTM decoder's pad",
        (DecoderKind::Lstm, true) => {
            "recurrent, from the optimal pilot's network on the LSTM decoder's pad"
        }
    };
    let stored = storage::load_copilot(scene, decoder, recurrent).and_then(|c| match c {
        Some(c) => attach_decoder(c, scene, preset, decoder, DEFAULT_BETA)
            .map(Some)
            .map_err(PageError::from),
        None => Ok(None),
    });
    match stored {
        Ok(Some(c)) => Ok((c, "saved in this browser")),
        Ok(None) => Ok((fresh_copilot(scene, preset, decoder, recurrent)?, fresh)),
        Err(e) => {
            dom::message(&format!(
                "The copilot saved in this browser could not be read ({e}); starting afresh."
            ));
            Ok((fresh_copilot(scene, preset, decoder, recurrent)?, fresh))
        }
    }
}

impl FreePlay {
    /// Wires the buttons; `updates` is the starting copilot's count (nothing to save yet).
    pub fn install(
        updates: u64,
        preset: Preset,
        decoder: DecoderKind,
        recurrent: bool,
        mode: Mode,
    ) -> Result<FreePlay, PageError> {
        let requests: Rc<RefCell<Vec<Request>>> = Rc::default();
        let q = requests.clone();
        dom::on_click("export", move || q.borrow_mut().push(Request::Export))?;
        let q = requests.clone();
        dom::on_click("reset-copilot", move || q.borrow_mut().push(Request::Reset))?;
        let q = requests.clone();
        dom::on_files("import", move |files| {
            q.borrow_mut().push(Request::Import(files))
        })?;
        Ok(FreePlay {
            requests,
            saved_updates: updates,
            decoder,
            preset,
            recurrent,
            waits_for_pilot: mode == Mode::HumanCopilot,
            holding: false,
        })
    }

    /// The copilot was replaced: its old learner goes, a new one learns from here.
    fn new_learner(&self, ctx: &mut Ctx) {
        if ctx.trainer.is_none() {
            return;
        }
        ctx.game.forget_training();
        match Trainer::start(ctx.game.copilot()) {
            Ok(t) => ctx.trainer = Some(t),
            Err(why) => stop_learning(ctx, &why.to_string()),
        }
    }
}

/// The learner is gone: the copilot flies on as it last learned.
fn stop_learning(ctx: &mut Ctx, why: &str) {
    ctx.trainer = None;
    ctx.game.forget_training();
    ctx.game.learning = false;
    dom::error(&format!(
        "The copilot stopped learning ({why}); it flies on as it last learned. Reload the page to start it learning again."
    ));
}

fn export(ctx: &Ctx) {
    let g = &ctx.game;
    let scene = g.scene;
    let (body, json) = weights::save(g.copilot(), scene.name(), g.episode_seed(), g.alpha);
    let stem = format!("copilot-{}-{}updates", scene.name(), g.copilot().updates());
    dom::download(
        &format!("{stem}.safetensors"),
        &body,
        "application/octet-stream",
    );
    dom::download(&format!("{stem}.json"), json.as_bytes(), "application/json");
    dom::message(&format!("Exported {stem}.safetensors and {stem}.json."));
}

/// Whether the import replaced the copilot.
fn import(
    ctx: &mut Ctx,
    files: &[(String, Vec<u8>)],
    preset: Preset,
    decoder: DecoderKind,
) -> bool {
    let scene = ctx.game.scene;
    let body = files.iter().find(|(n, _)| !n.ends_with(".json"));
    let json = files
        .iter()
        .find(|(n, _)| n.ends_with(".json"))
        .map(|(_, b)| String::from_utf8_lossy(b).into_owned());
    let Some((name, body)) = body else {
        dom::error("Choose a .safetensors file (and, optionally, its .json record).");
        return false;
    };
    let loaded = load_copilot(scene, body, json.as_deref())
        .map_err(|e| e.to_string())
        .and_then(|c| {
            attach_decoder(c, scene, preset, decoder, DEFAULT_BETA).map_err(|e| {
                format!("{e} (this page runs the {decoder} decoder: see its decoder= parameter)")
            })
        });
    match loaded {
        Ok(c) => {
            ctx.game
                .replace_copilot(c.with_sharing_of(ctx.game.copilot()));
            storage::save_copilot(scene, decoder, ctx.game.copilot(), ctx.game.alpha);
            dom::message(&format!(
                "Loaded {name}: {} updates.",
                ctx.game.copilot().updates()
            ));
            true
        }
        Err(e) => {
            dom::error(&format!(
                "{name} was not loaded: {e}. The current copilot is unchanged."
            ));
            false
        }
    }
}

impl Driver for FreePlay {
    fn before_frame(&mut self, ctx: &mut Ctx) {
        let requests = std::mem::take(&mut *self.requests.borrow_mut());
        for r in requests {
            match r {
                Request::Export => export(ctx),
                Request::Reset => {
                    let scene = ctx.game.scene;
                    storage::forget_copilot(scene, self.decoder, self.recurrent);
                    match fresh_copilot(scene, self.preset, self.decoder, self.recurrent) {
                        Ok(c) => {
                            ctx.game
                                .replace_copilot(c.with_sharing_of(ctx.game.copilot()));
                            self.new_learner(ctx);
                            dom::message("The copilot is back to where it started.");
                        }
                        Err(e) => dom::error(&format!("The copilot could not be reset: {e}")),
                    }
                }
                Request::Import(files) => {
                    if import(ctx, &files, self.preset, self.decoder) {
                        self.new_learner(ctx);
                    }
                }
            }
            self.saved_updates = ctx.game.copilot().updates();
        }
        let at_start = !ctx.game.waiting() && ctx.game.env().steps() == 0;
        let holding = self.waits_for_pilot && at_start && !ctx.held().any();
        if holding != self.holding {
            self.holding = holding;
            if let Ok(e) = dom::by_id("countdown") {
                e.set_text_content(Some("Press a key or a flight button to start."));
                let _ = match holding {
                    true => e.class_list().remove_1("hidden"),
                    false => e.class_list().add_1("hidden"),
                };
            }
        }
    }

    fn playing(&self) -> bool {
        !self.holding
    }

    fn takes_keys(&self) -> bool {
        true
    }

    fn learner_failed(&mut self, ctx: &mut Ctx, why: &str) {
        stop_learning(ctx, why);
    }

    fn after_frame(&mut self, ctx: &mut Ctx) {
        let t = ctx.game.training();
        if t.pending == 0 && t.total_updates != self.saved_updates {
            self.saved_updates = t.total_updates;
            storage::save_copilot(
                ctx.game.scene,
                self.decoder,
                ctx.game.copilot(),
                ctx.game.alpha,
            );
        }
    }
}
