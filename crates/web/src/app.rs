//! The page's frame loop and the one trait its modes plug into.
//!
//! Contract: [`App`] owns the game, the GPU and the frame statistics ([`Ctx`]) and a
//! [`Driver`]: free play or a study run. Each display frame it lets the driver handle its
//! own events, steps the game at its fixed rate (only while the driver plays), spends at
//! most [`TRAIN_BUDGET_MS`] on training, hands a finished episode to the driver, draws, and
//! refreshes the HUD. The driver never owns the loop and the renderer only reads the scene,
//! as a wgpu example plugs into its framework.

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::error::PageError;
use super::gpu::{self, Gpu};
use super::learner::{Reply, Saved, Trainer};
use super::{now, window};
use sa_episode::episode::EpisodeRecord;
use sa_game::{Game, Keys};
use sa_render::{Camera, Exhaust, Frame, draw_belief, draw_through};
use sa_sim::SceneKind;

/// Milliseconds of training per frame at most, for a game that trains here (the page's
/// copilots train in the worker, `learner`; this bounds any that does not): with the frame's
/// own work this stays well under the 20 ms frame target.
pub const TRAIN_BUDGET_MS: f64 = 6.0;
/// Between episodes the scene stands still and only the last frame is shown: training may
/// take most of the frame, so the pause it runs in stays short.
pub const PAUSE_TRAIN_BUDGET_MS: f64 = 12.0;
const UPDATES_PER_CHUNK: u32 = 8;
/// A recurrent copilot's update costs about 4.5 feed-forward ones (`cargo bench --bench
/// agent_speed`): its chunks are smaller, so the last chunk a frame starts before its budget
/// runs out does not carry the frame past 20 ms (it once reached 27.8 ms with chunks of 8).
const RECURRENT_UPDATES_PER_CHUNK: u32 = 2;

/// A mode of the page: what happens around the game's frames.
pub trait Driver {
    /// Whether the scene may step (and keys count) this frame; a study plays only during a
    /// block, between its cards.
    fn playing(&self) -> bool {
        true
    }
    /// Whether a held control counts: while playing, and for free play also while an
    /// episode waits for the pilot's first key.
    fn takes_keys(&self) -> bool {
        self.playing()
    }
    /// Start of a frame: handle the clicks and files the driver's panels queued.
    fn before_frame(&mut self, _ctx: &mut Ctx) {}
    /// An episode ended during this frame.
    fn episode_finished(&mut self, _ctx: &mut Ctx, _record: EpisodeRecord) {}
    /// End of a frame: save what training changed, move on, refresh the driver's panels.
    fn after_frame(&mut self, _ctx: &mut Ctx) {}
    /// What the browser tests read of the driver (`window.saStudy`).
    fn state_json(&self) -> String {
        String::new()
    }
    /// Whether the copilot's belief about the goal is drawn (for the researcher in free
    /// play; a participant in a study never sees what the copilot inferred).
    fn shows_belief(&self) -> bool {
        true
    }
    /// The recorded episodes the learner's state follows, when the driver stores it (a
    /// study): the worker then answers with the stored learner.
    fn learner_episodes(&self) -> Option<usize> {
        None
    }
    /// Whether the episode that just ended closes what the driver keeps of the copilot (a
    /// study block's last): the worker then sends its whole state, for the snapshot.
    fn learner_whole_state(&self) -> bool {
        false
    }
    /// The worker trained on the last episode and the copilot took its answer.
    fn learner_answered(&mut self, _ctx: &mut Ctx, _saved: Option<Saved>) {}
    /// Whether the driver is done with the page (a jsPsych trial's block is over): the frame
    /// loop stops and the learner's worker with it.
    fn finished(&self) -> bool {
        false
    }
    /// The worker failed: no copilot other than its learner's may fly on.
    fn learner_failed(&mut self, _ctx: &mut Ctx, why: &str) {
        super::dom::error(&format!("The copilot stopped learning: {why}"));
    }
}

/// Frame-time figures for the HUD and the browser benchmark.
#[derive(Default)]
pub struct FrameStats {
    /// Milliseconds spent in each frame callback.
    work: Vec<f64>,
    /// Milliseconds between frame callbacks.
    pub interval: Vec<f64>,
    /// Work time of frames that trained (here, or with the worker's answer awaited), and of
    /// the others.
    training_work: Vec<f64>,
    other_work: Vec<f64>,
    first_frame_ms: Option<f64>,
    /// Frames counted so far, and the slowest one's number and its time in each phase (see
    /// [`Phases`]): what to read when a frame goes over budget.
    count: u64,
    slowest: Option<(u64, f64, Phases)>,
}

/// Where one frame's time went, in milliseconds.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct Phases {
    /// Fitting the canvas and the driver's work before the game.
    pub setup: f64,
    /// The game's ticks, the copilot and the training slices.
    pub game: f64,
    /// Building the draw list.
    pub draw: f64,
    /// Handing it to the GPU.
    pub present: f64,
    /// The driver's work after the frame and the HUD.
    pub hud: f64,
}

impl FrameStats {
    fn push(&mut self, work: f64, interval: f64, trained: bool, phases: Phases) {
        if self.slowest.is_none_or(|(_, w, _)| work > w) {
            self.slowest = Some((self.count, work, phases));
        }
        self.count += 1;
        // A bounded window: the last 20,000 frames.
        if self.work.len() >= 20_000 {
            self.work.drain(..10_000);
            self.interval.drain(..10_000.min(self.interval.len()));
        }
        self.work.push(work);
        self.interval.push(interval);
        let kept = match trained {
            true => &mut self.training_work,
            false => &mut self.other_work,
        };
        if kept.len() >= 20_000 {
            kept.drain(..10_000);
        }
        kept.push(work);
    }

    /// Median display refresh rate over the last frames.
    pub fn refresh_hz(&self) -> f64 {
        let mut v: Vec<f64> = self
            .interval
            .iter()
            .rev()
            .take(240)
            .copied()
            .filter(|x| *x > 1.0)
            .collect();
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(f64::total_cmp);
        1000.0 / v[v.len() / 2]
    }

    fn json(&self) -> String {
        fn pct(v: &[f64], p: f64) -> f64 {
            if v.is_empty() {
                return 0.0;
            }
            let mut s = v.to_vec();
            s.sort_by(|a, b| a.total_cmp(b));
            s[((s.len() - 1) as f64 * p).round() as usize]
        }
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        serde_json::json!({
            "frames": self.work.len(),
            "work_p50_ms": pct(&self.work, 0.5),
            "work_p99_ms": pct(&self.work, 0.99),
            "work_max_ms": max(&self.work),
            "interval_p50_ms": pct(&self.interval, 0.5),
            "interval_p99_ms": pct(&self.interval, 0.99),
            "training_frames": self.training_work.len(),
            "training_work_p50_ms": pct(&self.training_work, 0.5),
            "training_work_p99_ms": pct(&self.training_work, 0.99),
            "training_work_max_ms": max(&self.training_work),
            "other_work_p99_ms": pct(&self.other_work, 0.99),
            "first_frame_ms": self.first_frame_ms,
            "slowest_frame": self.slowest.map(|(n, w, p)| serde_json::json!({
                "index": n,
                "work_ms": w,
                "phases_ms": p,
            })),
        })
        .to_string()
    }
}

/// Everything a driver may touch: the game and what shows it.
pub struct Ctx {
    pub game: Game,
    pub gpu: Gpu,
    pub canvas: web_sys::HtmlCanvasElement,
    pub exhaust: Exhaust,
    /// The map or the quadrotor's own camera.
    pub camera: Camera,
    /// Keys held on the keyboard.
    pub keys: Keys,
    /// Controls held on the on-screen buttons (touch screens).
    pub touch: Keys,
    /// Whether a gamepad's (or the keyboard's) inputs count: a study may leave one out.
    pub gamepad_allowed: bool,
    pub keyboard_allowed: bool,
    /// Paint an ended lander green or red (a study's `outcome_colors`).
    pub outcome_colors: bool,
    /// The devices that held a control since the driver last took them (see
    /// [`super::input::Devices`]).
    pub devices: super::input::Devices,
    pub stats: FrameStats,
    /// The running frame's `requestAnimationFrame` timestamp (the page clock), from which
    /// the next frame's `dt` is measured.
    pub last_time: Option<f64>,
    hud_countdown: u32,
    /// Whether the last tick executed another action than the pilot's.
    pub overrode: bool,
    alpha_now: f32,
    /// Frames presented, and the last reason a frame was skipped (for the tests).
    presented: u64,
    skipped: &'static str,
    /// The copilot's learner in a worker, when its training runs there (a study's).
    pub trainer: Option<Trainer>,
    /// The worker's wall time for each episode's training, in milliseconds (for the tests).
    learner_ms: Vec<f64>,
}

pub struct App {
    pub ctx: Ctx,
    driver: Box<dyn Driver>,
}

impl Ctx {
    /// The controls held now: the keyboard, the on-screen buttons and a gamepad, through the
    /// one controls table (each device noted for the record).
    pub fn held(&mut self) -> Keys {
        let pad = match self.gamepad_allowed {
            true => super::input::gamepad_keys(self.game.scene),
            false => Keys::default(),
        };
        self.devices.note(self.keys, self.touch, pad);
        self.keys.or(self.touch).or(pad)
    }
}

impl super::input::Controlled for App {
    fn playing(&self) -> bool {
        self.driver.takes_keys()
    }
    fn keyboard_allowed(&self) -> bool {
        self.ctx.keyboard_allowed
    }
    fn scene(&self) -> SceneKind {
        self.ctx.game.scene
    }
    fn keys(&mut self) -> &mut Keys {
        &mut self.ctx.keys
    }
    fn touch(&mut self) -> &mut Keys {
        &mut self.ctx.touch
    }
}

impl App {
    pub fn new(
        game: Game,
        gpu: Gpu,
        canvas: web_sys::HtmlCanvasElement,
        seed: u64,
        camera: Camera,
        driver: Box<dyn Driver>,
    ) -> App {
        let alpha_now = game.alpha;
        App {
            ctx: Ctx {
                game,
                gpu,
                canvas,
                exhaust: Exhaust::new(seed),
                camera,
                keys: Keys::default(),
                touch: Keys::default(),
                gamepad_allowed: true,
                keyboard_allowed: true,
                outcome_colors: false,
                devices: Default::default(),
                last_time: None,
                stats: FrameStats::default(),
                hud_countdown: 0,
                overrode: false,
                alpha_now,
                presented: 0,
                skipped: "",
                trainer: None,
                learner_ms: Vec::new(),
            },
            driver,
        }
    }

    /// Configures the canvas's surface and draws the scene once, before the frame loop
    /// starts: the first configuration and the driver's first use of each pipeline then
    /// happen while the page is still loading, not in the first frame of play (measured in
    /// the browser test: before this, the slowest frame was always the first, 16-87 ms on
    /// SwiftShader, most of it in those two). Nothing ticks and no statistic counts it.
    pub fn warm_up(&mut self) {
        let c = &mut self.ctx;
        c.gpu.fit(&c.canvas);
        let view = c.game.env().view();
        let drawn = draw_list(c, &view, self.driver.shows_belief());
        if c.gpu.present(&drawn).is_ok() {
            c.presented += 1;
        }
    }

    /// Whether held keys count now.
    fn frame(&mut self, t: f64) {
        let start = now();
        let c = &mut self.ctx;
        let dt = match c.last_time {
            Some(prev) => (t - prev) / 1000.0,
            None => 0.0,
        };
        c.last_time = Some(t);
        c.gpu.fit(&c.canvas);
        self.driver.before_frame(c);
        let mut phases = Phases::default();
        let mut mark = start;
        let mut lap = |into: &mut f64| {
            let t = now();
            *into = t - mark;
            mark = t;
        };
        lap(&mut phases.setup);
        let playing = self.driver.playing();
        let mut trained = false;
        let keys = if playing { c.held() } else { Keys::default() };
        let chunk = if c.game.copilot().is_recurrent() {
            RECURRENT_UPDATES_PER_CHUNK
        } else {
            UPDATES_PER_CHUNK
        };
        let mut report = if playing || c.game.training().pending > 0 {
            c.game.clock_ms = start;
            let dt = if playing { dt } else { 0.0 };
            c.game.frame(dt, keys, chunk)
        } else {
            Default::default()
        };
        let ticked = report.ticks > 0;
        if ticked {
            c.overrode = report.overrode;
            c.alpha_now = report.alpha;
        }
        let ended = report.finished.is_some();
        if let Some(r) = report.finished.take() {
            c.exhaust.clear();
            self.driver.episode_finished(c, r);
        }
        self.exchange_with_learner();
        let c = &mut self.ctx;
        let budget = match c.game.waiting() {
            true => PAUSE_TRAIN_BUDGET_MS,
            false => TRAIN_BUDGET_MS,
        };
        while report.updates > 0 {
            trained = true;
            if now() - start > budget {
                break;
            }
            report = c.game.frame(0.0, keys, chunk);
        }
        lap(&mut phases.game);
        let view = c.game.env().view();
        if ticked {
            c.exhaust.update(&view, dt as f32);
        }
        let drawn = draw_list(c, &view, self.driver.shows_belief());
        lap(&mut phases.draw);
        match c.gpu.present(&drawn) {
            Ok(()) => c.presented += 1,
            Err(why) => c.skipped = why,
        }
        lap(&mut phases.present);
        self.driver.after_frame(c);
        if c.hud_countdown == 0 {
            super::hud::show(&c.game, c.alpha_now, c.overrode, &c.gpu.backend);
            super::hud::banner(&view);
            c.hud_countdown = 6;
        }
        c.hud_countdown -= 1;
        if c.stats.first_frame_ms.is_none() {
            c.stats.first_frame_ms = Some(now());
        }
        lap(&mut phases.hud);
        // Frames while the copilot trains, here or in the worker (the frame that ended the
        // episode and handed its training out does the record's work, as one flown alone).
        let trained = trained || (c.game.awaiting_learner() && !ended);
        c.stats.push(now() - start, dt * 1000.0, trained, phases);
    }

    /// Hands a finished episode's training to the worker, and its answers to the game and
    /// the driver.
    fn exchange_with_learner(&mut self) {
        let c = &mut self.ctx;
        let Some(t) = c.trainer.as_ref() else { return };
        if let Some(job) = c.game.take_training_job() {
            t.send(
                job,
                self.driver.learner_episodes(),
                self.driver.learner_whole_state(),
            );
        }
        let replies: Vec<Reply> = std::iter::from_fn(|| t.poll()).collect();
        for r in replies {
            let taken = match r {
                Reply::Trained {
                    state,
                    saved,
                    ms,
                    checkpoint,
                    loss,
                } => c
                    .game
                    .finish_training(state, loss)
                    .and_then(|()| match checkpoint {
                        Some(b) => c.game.take_learner_state(&b),
                        None => Ok(()),
                    })
                    .map(|()| (saved, ms))
                    .map_err(|e| e.to_string()),
                Reply::Failed(why) => Err(why),
            };
            match taken {
                Ok((saved, ms)) => {
                    c.learner_ms.push(ms);
                    self.driver.learner_answered(c, saved);
                }
                Err(why) => self.driver.learner_failed(c, &why),
            }
        }
    }

    fn state_json(&self) -> String {
        let c = &self.ctx;
        let g = &c.game;
        let t = g.training();
        serde_json::json!({
            "episode": g.episode(),
            "steps": g.env().steps(),
            "obs": g.env().observe(),
            "outcomes": g.history,
            "updates": t.total_updates,
            "pending": t.pending,
            // Training in the page's worker (a study's), and whether its answer is awaited.
            "trains_in_worker": c.trainer.is_some() && g.trains_remotely(),
            "awaiting_learner": g.awaiting_learner(),
            "learner_ms": c.learner_ms,
            "mode": g.mode.name(),
            "backend": c.gpu.backend,
            "presented": c.presented,
            "skipped": c.skipped,
            "canvas": [c.gpu.config.width, c.gpu.config.height],
            "format": format!("{:?} {:?}", c.gpu.config.format, c.gpu.config.alpha_mode),
            "decoder": g.copilot().decoder.as_ref().map(|d| d.name()),
            "recurrent": g.copilot().is_recurrent(),
            "sharing": g.copilot().sharing().name(),
            "belief": g.belief(),
            "keys": c.keys.or(c.touch).bits(),
            "devices": c.devices.names(),
        })
        .to_string()
    }
}

/// What a frame draws of `view`: the scene through the camera, and the copilot's belief
/// where the driver shows it.
fn draw_list(c: &Ctx, view: &sa_sim::SceneView, belief: bool) -> Frame {
    let (w, h) = c.gpu.size();
    let mut drawn = draw_through(c.camera, view, Some(&c.exhaust), w, h);
    if let Some(b) = c.game.belief().filter(|_| belief) {
        draw_belief(&mut drawn, view, &b, w, h);
    }
    if c.outcome_colors {
        sa_render::draw::draw_outcome_color(&mut drawn, view, w, h);
    }
    drawn
}

/// Runs `app` on `requestAnimationFrame` until the page closes (after [`App::warm_up`]); a
/// hidden tab pauses (no ticks, and no catch-up when it comes back).
pub fn start_loop(app: Rc<RefCell<App>>) {
    app.borrow_mut().warm_up();
    type FrameCallback = Rc<RefCell<Option<Closure<dyn FnMut(f64)>>>>;
    let f: FrameCallback = Rc::new(RefCell::new(None));
    let g = f.clone();
    *g.borrow_mut() = Some(Closure::new(move |t: f64| {
        let hidden = window().document().is_some_and(|d| d.hidden());
        if hidden {
            app.borrow_mut().ctx.last_time = None;
        } else {
            app.borrow_mut().frame(t);
        }
        if app.borrow().driver.finished() {
            // No next frame; the worker goes (its closure, and so the app, stay behind).
            app.borrow_mut().ctx.trainer = None;
            return;
        }
        if let Some(cb) = f.borrow().as_ref() {
            let _ = window().request_animation_frame(cb.as_ref().unchecked_ref());
        }
    }));
    if let Some(cb) = g.borrow().as_ref() {
        let _ = window().request_animation_frame(cb.as_ref().unchecked_ref());
    }
}

/// Hooks the browser tests read: frame statistics, the game's counters, the driver's state,
/// a trajectory hash computed by the same code the native tests use, the speed figures, and
/// the offscreen pixel check.
pub fn install_test_hooks(app: &Rc<RefCell<App>>) -> Result<(), PageError> {
    let w = window();
    let set = |name: &str, f: &JsValue| {
        js_sys::Reflect::set(&w, &JsValue::from_str(name), f)
            .map(|_| ())
            .map_err(|_| PageError::cannot(format!("set window.{name}")))
    };
    let a = app.clone();
    let stats = Closure::<dyn Fn() -> String>::new(move || a.borrow().ctx.stats.json());
    set("saFrameStats", stats.as_ref())?;
    stats.forget();
    let a = app.clone();
    let state = Closure::<dyn Fn() -> String>::new(move || a.borrow().state_json());
    set("saState", state.as_ref())?;
    state.forget();
    let a = app.clone();
    let study = Closure::<dyn Fn() -> String>::new(move || a.borrow().driver.state_json());
    set("saStudy", study.as_ref())?;
    study.forget();
    let hash = Closure::<dyn Fn(String, f64, String) -> String>::new(
        |scene: String, seed: f64, actions: String| match trajectory_hash(
            &scene,
            seed as u64,
            &actions,
        ) {
            Ok(h) => format!("{h:#018x}"),
            Err(e) => format!("error: {e}"),
        },
    );
    set("saTrajectoryHash", hash.as_ref())?;
    hash.forget();
    // The same work as `sa speed`, on the main thread (blocks it for 3 x `seconds`).
    let speed = Closure::<dyn Fn(f64) -> String>::new(|seconds: f64| {
        let now = || now() / 1000.0;
        serde_json::to_string(&sa_experiments::speed::measure(&now, seconds)).unwrap_or_default()
    });
    set("saSpeed", speed.as_ref())?;
    speed.forget();
    let a = app.clone();
    let pixels = Closure::<dyn Fn() -> js_sys::Promise>::new(move || {
        let a = a.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            let check = {
                let app = a.borrow();
                let c = &app.ctx;
                let view = c.game.env().view();
                gpu::pixel_check(&c.gpu, |w, h| {
                    draw_through(c.camera, &view, Some(&c.exhaust), w, h)
                })
            };
            // Awaited with the app released: the frame loop goes on meanwhile.
            let r = check.await;
            Ok(JsValue::from_str(
                &r.unwrap_or_else(|e| format!("error: {e}")),
            ))
        })
    });
    set("saPixelCheck", pixels.as_ref())?;
    pixels.forget();
    Ok(())
}

/// The same hash as `sa hash`: reset with `seed`, step the comma-separated actions.
pub fn trajectory_hash(scene: &str, seed: u64, actions: &str) -> Result<u64, PageError> {
    let scene: sa_sim::SceneKind = scene.parse()?;
    let actions = sa_sim::hash::parse_actions(actions)?;
    Ok(sa_sim::hash::episode_hash(scene, seed, &actions))
}
