//! Free play: the page without a study. The settings form, the copilot kept in this browser
//! across reloads, and its export / import / reset buttons.
//!
//! Contract: the buttons only queue what they ask for; the frame loop carries it out in
//! [`Driver::before_frame`], so no callback touches the game. A bad import names the file and
//! changes nothing. The copilot is saved in localStorage whenever training has finished.

use std::cell::RefCell;
use std::rc::Rc;

use super::app::{Ctx, Driver};
use super::{dom, storage};
use crate::agent::copilot::Copilot;
use crate::agent::weights;
use crate::game::{load_copilot, shipped_copilot};
use crate::sim::SceneKind;

enum Request {
    Export,
    Reset,
    Import(Vec<(String, Vec<u8>)>),
}

pub struct FreePlay {
    requests: Rc<RefCell<Vec<Request>>>,
    /// The updates count of the copilot last saved in this browser.
    saved_updates: u64,
}

/// The copilot free play starts from: the one saved in this browser, else the shipped one,
/// with the words the HUD shows for it.
pub fn start_copilot(scene: SceneKind) -> (Copilot, &'static str) {
    const SHIPPED: &str = "shipped (pretrained with the no-op pilot)";
    match storage::load_copilot(scene) {
        Ok(Some(c)) => (c, "saved in this browser"),
        Ok(None) => (shipped_copilot(scene), SHIPPED),
        Err(e) => {
            dom::message(&format!(
                "The copilot saved in this browser could not be read ({e}); using the shipped one."
            ));
            (shipped_copilot(scene), SHIPPED)
        }
    }
}

impl FreePlay {
    /// Wires the buttons; `updates` is the starting copilot's count (nothing to save yet).
    pub fn install(updates: u64) -> Result<FreePlay, String> {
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
        })
    }
}

fn export(ctx: &Ctx) {
    let g = &ctx.game;
    let scene = g.scene;
    let (body, json) = weights::save(&g.copilot, scene.name(), g.episode_seed(), g.alpha);
    let stem = format!("copilot-{}-{}updates", scene.name(), g.copilot.dqn.updates);
    dom::download(
        &format!("{stem}.safetensors"),
        &body,
        "application/octet-stream",
    );
    dom::download(&format!("{stem}.json"), json.as_bytes(), "application/json");
    dom::message(&format!("Exported {stem}.safetensors and {stem}.json."));
}

fn import(ctx: &mut Ctx, files: &[(String, Vec<u8>)]) {
    let scene = ctx.game.scene;
    let body = files.iter().find(|(n, _)| !n.ends_with(".json"));
    let json = files
        .iter()
        .find(|(n, _)| n.ends_with(".json"))
        .map(|(_, b)| String::from_utf8_lossy(b).into_owned());
    let Some((name, body)) = body else {
        dom::error("Choose a .safetensors file (and, optionally, its .json record).");
        return;
    };
    match load_copilot(scene, body, json.as_deref()) {
        Ok(c) => {
            ctx.game.copilot = c;
            storage::save_copilot(scene, &ctx.game.copilot, ctx.game.alpha);
            dom::message(&format!(
                "Loaded {name}: {} updates.",
                ctx.game.copilot.dqn.updates
            ));
        }
        Err(e) => dom::error(&format!(
            "{name} was not loaded: {e}. The current copilot is unchanged."
        )),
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
                    storage::forget_copilot(scene);
                    ctx.game.copilot = shipped_copilot(scene);
                    dom::message("The copilot is back to the shipped one.");
                }
                Request::Import(files) => import(ctx, &files),
            }
            self.saved_updates = ctx.game.copilot.dqn.updates;
        }
    }

    fn after_frame(&mut self, ctx: &mut Ctx) {
        let t = ctx.game.training();
        if t.pending == 0 && t.total_updates != self.saved_updates {
            self.saved_updates = t.total_updates;
            storage::save_copilot(ctx.game.scene, &ctx.game.copilot, ctx.game.alpha);
        }
    }
}
