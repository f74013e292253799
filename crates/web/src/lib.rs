//! The page (wasm32 only): settings from the URL, then free play or a study run on the one
//! frame loop.
//!
//! Contract: everything platform-specific lives under this module; the game itself is
//! [`sa_game`], study logic [`sa_study`]. A panic or a failed start replaces the
//! loading text with a readable message. Bad URL parameters or a bad weights file show a
//! message and change nothing.
#![cfg(target_arch = "wasm32")]

mod app;
mod dom;
mod embed;
mod error;
mod fetch;
mod free_play;
mod gpu;
mod hud;
mod idb;
mod input;
mod learner;
mod storage;
mod study;

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;

use sa_episode::pilots::decoding::DecoderKind;
use sa_game::settings::{Settings, settings};
use sa_game::{Game, Mode};
use sa_sim::Preset;
use sa_study::definition::Device;

use app::{App, Driver};
use dom::{by_id, set_text, show_fatal};
use error::PageError;

/// Called by the binary's `main` on wasm32.
pub fn start() {
    // The same module runs the copilot's learner in a worker (see `learner`).
    if learner::in_worker() {
        learner::serve();
        return;
    }
    // Imported by the jsPsych plugin, which runs blocks itself (`embed`).
    if embed::embedded() {
        return;
    }
    std::panic::set_hook(Box::new(|info| {
        show_fatal(&format!("The game stopped with an internal error: {info}"));
    }));
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = run().await {
            show_fatal(&e.to_string());
        }
    });
}

fn window() -> web_sys::Window {
    web_sys::window().expect("a page has a window")
}

/// The page's clock, in milliseconds.
fn now() -> f64 {
    web_sys::window()
        .and_then(|w| w.performance())
        .map(|p| p.now())
        .unwrap_or(0.0)
}

/// Why the page did not start: a study link's refusal, or anything else.
#[derive(Debug, thiserror::Error)]
enum StartError {
    #[error(transparent)]
    Study(#[from] study::PrepareError),
    #[error(transparent)]
    Page(#[from] PageError),
}

async fn run() -> Result<(), StartError> {
    let search = window()
        .location()
        .search()
        .map_err(|_| PageError::cannot("read the URL"))?;
    let params = sa_study::query_pairs(&search);
    let has = |k: &str| params.iter().any(|(n, _)| n == k);
    if has("researcher") {
        return Ok(study::researcher::show().await?);
    }
    let prepared = if has("study") {
        Some(study::prepare(&search).await?)
    } else {
        None
    };
    launch(prepared, &params).await
}

/// The page's game, drawn in the `#game` canvas: free play, or the prepared study.
async fn launch(
    prepared: Option<study::Prepared>,
    params: &[(String, String)],
) -> Result<(), StartError> {
    let s = match &prepared {
        Some(p) => {
            let def = &p.run.session.study;
            Settings {
                scene: def.scene,
                preset: Preset::Paper,
                mode: Mode::Human,
                alpha: def.alpha,
                seed: def.seed,
                decoder: DecoderKind::Raw,
                camera: def.camera(),
                assist: def.assist,
                recurrent: false,
            }
        }
        None => settings(params).map_err(PageError::from)?,
    };
    let canvas: web_sys::HtmlCanvasElement = by_id("game")?
        .dyn_into()
        .map_err(|_| dom::wrong("game", "a canvas"))?;
    let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
    canvas.set_width(((canvas.client_width().max(1) as f64) * ratio) as u32);
    canvas.set_height(((canvas.client_height().max(1) as f64) * ratio) as u32);
    let gpu = gpu::init(canvas.clone()).await?;
    if prepared.is_none() {
        let needed = sa_game::networks_needed(s.scene, s.preset, s.mode, s.decoder, &[s.assist]);
        fetch::networks(&needed)
            .await
            .map_err(|e| PageError::Networks(Box::new(e)))?;
    }
    let devices = prepared.as_ref().map_or(Device::ALL.to_vec(), |p| {
        p.run.session.study.devices.clone()
    });
    let outcome_colors = prepared
        .as_ref()
        .is_some_and(|p| p.run.session.study.outcome_colors);
    // The copilot trains in a worker (see `learner`): in free play when the mode learns, in
    // a study when any of its blocks does.
    let learns = match &prepared {
        Some(p) => {
            let def = &p.run.session.study;
            def.conditions.iter().any(|c| def.learns_in(*c))
        }
        // The diffusion copilot was trained beforehand: nothing learns online.
        None => {
            s.mode.assisted() && !matches!(s.assist, sa_agent::sharing::SharingRule::Diffusion(_))
        }
    };
    let (copilot, source, driver): (_, _, Box<dyn Driver>) = match prepared {
        Some(p) => (p.copilot, "the study's", Box::new(p.run.install(p.note))),
        None => {
            let (c, source) = free_play::start_copilot(s.scene, s.preset, s.decoder, s.recurrent)?;
            let fp = free_play::FreePlay::install(
                c.updates(),
                s.preset,
                s.decoder,
                s.recurrent,
                s.mode,
            )?;
            (c, source, Box::new(fp))
        }
    };
    let copilot = sa_episode::pilots::decoding::share_by(copilot, s.scene, s.preset, s.assist);
    let mut game = Game::new_for(s.scene, s.preset, s.mode, s.alpha, copilot, s.seed)
        .map_err(PageError::from)?;
    if !learns {
        game.learning = false;
    }
    let trainer = if learns {
        let t = learner::Trainer::start(game.copilot()).map_err(|why| {
            PageError::cannot(format!(
                "start the assistant's learner ({why}); try a recent Chrome, Edge, Firefox or Safari"
            ))
        })?;
        game.train_remotely();
        Some(t)
    } else {
        None
    };
    dom::init_controls(s.scene, s.preset, &s.mode.name(), s.alpha, s.seed, s.assist)?;
    set_text("hud-copilot", source);
    let app = Rc::new(RefCell::new(App::new(
        game, gpu, canvas, s.seed, s.camera, driver,
    )));
    input::install(&app)?;
    {
        let mut a = app.borrow_mut();
        a.ctx.keyboard_allowed = devices.contains(&Device::Keyboard);
        a.ctx.gamepad_allowed = devices.contains(&Device::Gamepad);
        a.ctx.outcome_colors = outcome_colors;
        a.ctx.trainer = trainer;
    }
    if devices.contains(&Device::Touch) {
        input::install_touch(&app, s.scene)?;
    }
    app::install_test_hooks(&app)?;
    dom::loaded();
    app::start_loop(app);
    Ok(())
}
