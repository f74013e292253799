//! The page (wasm32 only): canvas and wgpu surface, keyboard, the frame loop, the HTML panels,
//! export / import / persistence of the copilot.
//!
//! Contract: everything platform-specific lives here; the game itself is [`crate::game`].
//! A panic or a failed start replaces the loading text with a readable message. Bad URL
//! parameters or a bad weights file show a message and change nothing.

mod dom;
mod idb;
mod storage;
mod study;

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use crate::agent::weights;
use crate::game::{FrameReport, Game, Keys, Mode, load_copilot, shipped_copilot};
use crate::render::{Exhaust, Renderer, draw};
use crate::sim::SceneKind;

use dom::{by_id, set_text, show_fatal};

/// Called by the binary's `main` on wasm32.
pub fn start() {
    std::panic::set_hook(Box::new(|info| {
        show_fatal(&format!("The game stopped with an internal error: {info}"));
    }));
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = run().await {
            show_fatal(&e);
        }
    });
}

/// The page's settings, from the URL (`?scene=lander&mode=human-copilot&alpha=0.6&seed=0`).
struct Settings {
    scene: SceneKind,
    mode: Mode,
    alpha: f32,
    seed: u64,
}

fn settings() -> Result<Settings, String> {
    let search = web_sys::window()
        .ok_or("no window")?
        .location()
        .search()
        .map_err(|_| "cannot read the URL")?;
    let params = web_sys::UrlSearchParams::new_with_str(&search).map_err(|_| "bad URL")?;
    let scene = match params.get("scene") {
        Some(s) => s
            .parse::<SceneKind>()
            .map_err(|e| format!("URL parameter scene: {e}"))?,
        None => SceneKind::Lander,
    };
    let mode = match params.get("mode") {
        Some(m) => Mode::parse(&m).map_err(|e| format!("URL parameter mode: {e}"))?,
        None => Mode::HumanCopilot,
    };
    let alpha = match params.get("alpha") {
        Some(a) => {
            let v: f32 = a
                .parse()
                .map_err(|_| format!("URL parameter alpha: '{a}' is not a number"))?;
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("URL parameter alpha: {v} is outside [0, 1]"));
            }
            v
        }
        None => 0.6,
    };
    let seed = match params.get("seed") {
        Some(s) => s
            .parse()
            .map_err(|_| format!("URL parameter seed: '{s}' is not a whole number"))?,
        None => 0,
    };
    Ok(Settings {
        scene,
        mode,
        alpha,
        seed,
    })
}

struct Gpu {
    /// Kept for the page's lifetime, with the adapter, so nothing the device came from is
    /// released while it runs.
    _instance: wgpu::Instance,
    _adapter: wgpu::Adapter,
    surface: wgpu::Surface<'static>,
    device: wgpu::Device,
    queue: wgpu::Queue,
    config: wgpu::SurfaceConfiguration,
    renderer: Renderer,
    backend: String,
}

async fn gpu(canvas: web_sys::HtmlCanvasElement) -> Result<Gpu, String> {
    let instance = wgpu::util::new_instance_with_webgpu_detection(wgpu::InstanceDescriptor {
        backends: wgpu::Backends::BROWSER_WEBGPU | wgpu::Backends::GL,
        ..wgpu::InstanceDescriptor::new_without_display_handle()
    })
    .await;
    let (w, h) = (canvas.width(), canvas.height());
    let surface = instance
        .create_surface(wgpu::SurfaceTarget::Canvas(canvas))
        .map_err(|e| format!("This browser offers neither WebGPU nor WebGL2 ({e})."))?;
    let adapter = instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            compatible_surface: Some(&surface),
            ..Default::default()
        })
        .await
        .map_err(|e| format!("This browser offers neither WebGPU nor WebGL2 ({e})."))?;
    let info = adapter.get_info();
    let (device, queue) = adapter
        .request_device(&wgpu::DeviceDescriptor {
            label: Some("page"),
            required_limits: wgpu::Limits::downlevel_webgl2_defaults()
                .using_resolution(adapter.limits()),
            ..Default::default()
        })
        .await
        .map_err(|e| format!("The graphics device could not be opened: {e}"))?;
    let caps = surface.get_capabilities(&adapter);
    // Colours are authored for a plain (non-sRGB) target.
    // The browser's preferred canvas format is bgra8unorm; headless Chromium's compositor
    // shows a WebGPU canvas of another format as blank.
    let format = [wgpu::TextureFormat::Bgra8Unorm]
        .into_iter()
        .find(|f| caps.formats.contains(f))
        .or_else(|| caps.formats.iter().copied().find(|f| !f.is_srgb()))
        .or_else(|| caps.formats.first().copied())
        .ok_or("The canvas offers no surface format.")?;
    let config = wgpu::SurfaceConfiguration {
        usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
        format,
        width: w.max(1),
        height: h.max(1),
        present_mode: wgpu::PresentMode::Fifo,
        desired_maximum_frame_latency: 2,
        alpha_mode: caps.alpha_modes[0],
        view_formats: vec![],
        color_space: wgpu::SurfaceColorSpace::Auto,
    };
    surface.configure(&device, &config);
    let mut renderer = Renderer::new(&device, format);
    renderer.resize(config.width, config.height);
    Ok(Gpu {
        _instance: instance,
        _adapter: adapter,
        surface,
        device,
        queue,
        config,
        renderer,
        backend: format!("{:?}", info.backend),
    })
}

/// Frame-time figures for the HUD and the browser benchmark.
#[derive(Default)]
struct FrameStats {
    /// Milliseconds spent in each frame callback.
    work: Vec<f64>,
    /// Milliseconds between frame callbacks.
    interval: Vec<f64>,
    /// Work time of frames that trained.
    training_work: Vec<f64>,
    first_frame_ms: Option<f64>,
}

impl FrameStats {
    fn push(&mut self, work: f64, interval: f64, trained: bool) {
        // A bounded window: the last 20,000 frames.
        if self.work.len() >= 20_000 {
            self.work.drain(..10_000);
            self.interval.drain(..10_000.min(self.interval.len()));
        }
        self.work.push(work);
        self.interval.push(interval);
        if trained {
            if self.training_work.len() >= 20_000 {
                self.training_work.drain(..10_000);
            }
            self.training_work.push(work);
        }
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
            "first_frame_ms": self.first_frame_ms,
        })
        .to_string()
    }
}

struct App {
    game: Game,
    gpu: Gpu,
    canvas: web_sys::HtmlCanvasElement,
    exhaust: Exhaust,
    keys: Keys,
    last_time: Option<f64>,
    stats: FrameStats,
    hud_countdown: u32,
    overrode: bool,
    alpha_now: f32,
    trained_since_save: bool,
    /// Frames presented, and the last reason a frame was skipped (for the tests).
    presented: u64,
    skipped: &'static str,
    /// Study mode: the protocol drives the game (`?study=NAME`).
    study: Option<study::StudyRun>,
}

/// Milliseconds of training per frame at most: with the frame's own work this stays well
/// under the 20 ms frame target.
const TRAIN_BUDGET_MS: f64 = 6.0;
const UPDATES_PER_CHUNK: u32 = 8;

fn now() -> f64 {
    web_sys::window()
        .and_then(|w| w.performance())
        .map(|p| p.now())
        .unwrap_or(0.0)
}

impl App {
    fn frame(&mut self, t: f64) {
        let start = now();
        let dt = match self.last_time {
            Some(prev) => (t - prev) / 1000.0,
            None => 0.0,
        };
        let interval = dt * 1000.0;
        self.last_time = Some(t);
        self.fit_canvas();
        let mut trained = false;
        // In a study the scene steps only while a block is played; training still runs.
        let may_step = self.study.as_ref().is_none_or(|s| s.playing);
        let mut report = if may_step || self.game.training().pending > 0 {
            self.game.clock_ms = start;
            let dt = if may_step { dt } else { 0.0 };
            self.game.frame(dt, self.keys, UPDATES_PER_CHUNK)
        } else {
            FrameReport::default()
        };
        if let Some(r) = report.finished.clone()
            && self.study.is_some()
        {
            self.study_episode_finished(r);
        }
        while report.updates > 0 {
            trained = true;
            self.trained_since_save = true;
            if now() - start > TRAIN_BUDGET_MS {
                break;
            }
            report = self.game.frame(0.0, self.keys, UPDATES_PER_CHUNK);
        }
        if report.ticks > 0 {
            self.overrode = report.overrode;
            self.alpha_now = report.alpha;
        }
        if report.finished.is_some() {
            self.exhaust.clear();
        }
        if self.trained_since_save && self.game.training().pending == 0 && self.study.is_none() {
            self.trained_since_save = false;
            storage::save_copilot(self.game.scene, &self.game.copilot);
        }
        let view = self.game.env().view();
        if report.ticks > 0 {
            self.exhaust.update(&view, dt as f32);
        }
        self.draw(&view);
        if self.study.is_some() {
            self.study_after_frame();
        }
        if self.hud_countdown == 0 {
            self.hud();
            self.hud_countdown = 6;
        }
        self.hud_countdown -= 1;
        let work = now() - start;
        if self.stats.first_frame_ms.is_none() {
            self.stats.first_frame_ms = Some(now());
        }
        self.stats.push(work, interval, trained);
    }

    fn fit_canvas(&mut self) {
        let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
        let (cw, ch) = (
            (self.canvas.client_width() as f64 * ratio).round() as u32,
            (self.canvas.client_height() as f64 * ratio).round() as u32,
        );
        let limit = self.gpu.device.limits().max_texture_dimension_2d;
        let (cw, ch) = (cw.clamp(1, limit), ch.clamp(1, limit));
        if (cw, ch) != (self.gpu.config.width, self.gpu.config.height) {
            self.canvas.set_width(cw);
            self.canvas.set_height(ch);
            self.gpu.config.width = cw;
            self.gpu.config.height = ch;
            self.gpu
                .surface
                .configure(&self.gpu.device, &self.gpu.config);
            self.gpu.renderer.resize(cw, ch);
        }
    }

    fn draw(&mut self, view: &crate::sim::SceneView) {
        let texture = match self.gpu.surface.get_current_texture() {
            wgpu::CurrentSurfaceTexture::Success(t)
            | wgpu::CurrentSurfaceTexture::Suboptimal(t) => t,
            wgpu::CurrentSurfaceTexture::Outdated | wgpu::CurrentSurfaceTexture::Lost => {
                self.skipped = "outdated or lost";
                self.gpu
                    .surface
                    .configure(&self.gpu.device, &self.gpu.config);
                return;
            }
            wgpu::CurrentSurfaceTexture::Timeout => {
                self.skipped = "timeout";
                return;
            }
            wgpu::CurrentSurfaceTexture::Occluded => {
                self.skipped = "occluded";
                return;
            }
            _ => {
                self.skipped = "validation";
                return;
            }
        };
        self.presented += 1;
        let target = texture.texture.create_view(&Default::default());
        let (w, h) = self.gpu.renderer.size();
        let frame = draw(view, Some(&self.exhaust), w, h);
        self.gpu
            .renderer
            .render(&self.gpu.device, &self.gpu.queue, &target, &frame);
        self.gpu.queue.present(texture);
    }

    fn hud(&self) {
        let g = &self.game;
        let t = g.training();
        set_text("hud-episode", &format!("{}", g.episode() + 1));
        set_text("hud-success", &g.successes().to_string());
        set_text("hud-crash", &g.crashes().to_string());
        set_text("hud-alpha", &format!("{:.2}", self.alpha_now));
        set_text(
            "hud-override",
            if g.mode.assisted() && self.overrode {
                "yes"
            } else {
                "no"
            },
        );
        let status = if !g.mode.assisted() {
            "no copilot in this mode".to_string()
        } else if t.pending > 0 {
            format!("training: {} updates to go", t.pending)
        } else {
            format!(
                "{} updates, replay {}{}",
                t.total_updates,
                t.replay,
                t.last_loss
                    .map(|l| format!(", last loss {l:.3}"))
                    .unwrap_or_default()
            )
        };
        set_text("hud-training", &status);
        let history: String = g
            .history
            .iter()
            .rev()
            .take(30)
            .map(|o| match o {
                crate::sim::Outcome::Success => '✔',
                o if o.is_crash() => '✖',
                _ => '·',
            })
            .collect();
        set_text("hud-history", &history);
        set_text("hud-backend", &self.gpu.backend);
    }
}

async fn run() -> Result<(), String> {
    let search = window()
        .location()
        .search()
        .map_err(|_| "cannot read the URL")?;
    let params = crate::study::query_pairs(&search);
    if params.iter().any(|(k, _)| k == "researcher") {
        return study::researcher().await;
    }
    let prepared = if params.iter().any(|(k, _)| k == "study") {
        Some(study::prepare(&search).await.map_err(|e| {
            format!("This study link cannot start (a message for the researcher): {e}")
        })?)
    } else {
        None
    };
    let s = match &prepared {
        Some(p) => Settings {
            scene: p.run.session.study.scene,
            mode: Mode::Human,
            alpha: p.run.session.study.alpha,
            seed: p.run.session.study.seed,
        },
        None => settings()?,
    };
    let canvas: web_sys::HtmlCanvasElement = by_id("game")?
        .dyn_into()
        .map_err(|_| "#game is not a canvas")?;
    let ratio = web_sys::window().map_or(1.0, |w| w.device_pixel_ratio());
    canvas.set_width(((canvas.client_width().max(1) as f64) * ratio) as u32);
    canvas.set_height(((canvas.client_height().max(1) as f64) * ratio) as u32);
    let gpu = gpu(canvas.clone()).await?;
    let (prepared, note) = match prepared {
        Some(p) => (Some((p.run, p.copilot)), p.note),
        None => (None, None),
    };
    let (copilot, source, study_run) = match prepared {
        Some((run, copilot)) => (copilot, "the study's", Some(run)),
        None => {
            let (c, s) = free_play_copilot(s.scene);
            (c, s, None)
        }
    };
    let game = Game::new(s.scene, s.mode, s.alpha, copilot, s.seed)?;
    dom::init_controls(s.scene, &s.mode.name(), s.alpha, s.seed)?;
    set_text("hud-copilot", source);
    let app = Rc::new(RefCell::new(App {
        game,
        gpu,
        canvas,
        exhaust: Exhaust::new(s.seed),
        keys: Keys::default(),
        last_time: None,
        stats: FrameStats::default(),
        hud_countdown: 0,
        overrode: false,
        alpha_now: s.alpha,
        trained_since_save: false,
        presented: 0,
        skipped: "",
        study: study_run,
    }));
    install_keyboard(&app)?;
    install_buttons(&app)?;
    install_test_hooks(&app)?;
    if app.borrow().study.is_some() {
        study::install(&app, note)?;
    }
    dom::loaded();
    start_loop(app);
    Ok(())
}

/// The copilot free play starts from: the one saved in this browser, else the shipped one.
fn free_play_copilot(scene: SceneKind) -> (crate::agent::copilot::Copilot, &'static str) {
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

fn window() -> web_sys::Window {
    web_sys::window().expect("a page has a window")
}

/// Arrow keys steer and fire; Down is the explicit no-op (lander); Q/E yaw (quadrotor).
fn key_slot<'k>(keys: &'k mut Keys, code: &str, scene: SceneKind) -> Option<&'k mut bool> {
    Some(match (code, scene) {
        ("ArrowLeft", _) => &mut keys.left,
        ("ArrowRight", _) => &mut keys.right,
        ("ArrowUp", _) => &mut keys.up,
        ("ArrowDown", SceneKind::Lander) => &mut keys.noop,
        ("ArrowDown", SceneKind::Quadrotor) => &mut keys.down,
        ("Space", SceneKind::Quadrotor) => &mut keys.noop,
        ("KeyQ", SceneKind::Quadrotor) => &mut keys.yaw_left,
        ("KeyE", SceneKind::Quadrotor) => &mut keys.yaw_right,
        _ => return None,
    })
}

fn set_key(keys: &mut Keys, code: &str, scene: SceneKind, down: bool) -> bool {
    match key_slot(keys, code, scene) {
        Some(slot) => {
            *slot = down;
            true
        }
        None => false,
    }
}

fn install_keyboard(app: &Rc<RefCell<App>>) -> Result<(), String> {
    let w = window();
    for (event, down) in [("keydown", true), ("keyup", false)] {
        let app = app.clone();
        let cb =
            Closure::<dyn FnMut(web_sys::KeyboardEvent)>::new(move |e: web_sys::KeyboardEvent| {
                // Typing in a form field is not flying.
                if let Some(t) = e
                    .target()
                    .and_then(|t| t.dyn_into::<web_sys::HtmlElement>().ok())
                    && matches!(t.tag_name().as_str(), "INPUT" | "SELECT" | "TEXTAREA")
                {
                    return;
                }
                let mut a = app.borrow_mut();
                if a.study.as_ref().is_some_and(|s| !s.playing) {
                    a.keys = Keys::default();
                    return;
                }
                let scene = a.game.scene;
                if set_key(&mut a.keys, &e.code(), scene, down) {
                    e.prevent_default();
                }
            });
        w.add_event_listener_with_callback(event, cb.as_ref().unchecked_ref())
            .map_err(|_| "cannot listen to the keyboard")?;
        cb.forget();
    }
    // Keys released while the window had no focus never send keyup: drop them all.
    let app2 = app.clone();
    let blur = Closure::<dyn FnMut()>::new(move || {
        app2.borrow_mut().keys = Keys::default();
    });
    w.add_event_listener_with_callback("blur", blur.as_ref().unchecked_ref())
        .map_err(|_| "cannot listen to blur")?;
    blur.forget();
    Ok(())
}

fn install_buttons(app: &Rc<RefCell<App>>) -> Result<(), String> {
    let a = app.clone();
    dom::on_click("export", move || {
        let app = a.borrow();
        let scene = app.game.scene;
        let (body, json) = weights::save(&app.game.copilot, scene.name(), app.game.episode_seed());
        let stem = format!(
            "copilot-{}-{}updates",
            scene.name(),
            app.game.copilot.dqn.updates
        );
        dom::download(
            &format!("{stem}.safetensors"),
            &body,
            "application/octet-stream",
        );
        dom::download(&format!("{stem}.json"), json.as_bytes(), "application/json");
        dom::message(&format!("Exported {stem}.safetensors and {stem}.json."));
    })?;
    let a = app.clone();
    dom::on_click("reset-copilot", move || {
        let mut app = a.borrow_mut();
        let scene = app.game.scene;
        storage::forget_copilot(scene);
        app.game.copilot = shipped_copilot(scene);
        dom::message("The copilot is back to the shipped one.");
    })?;
    let a = app.clone();
    dom::on_files("import", move |files: Vec<(String, Vec<u8>)>| {
        let mut app = a.borrow_mut();
        let scene = app.game.scene;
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
                let alpha = app.game.copilot.alpha;
                app.game.copilot = c;
                app.game.copilot.alpha = alpha;
                storage::save_copilot(scene, &app.game.copilot);
                dom::message(&format!(
                    "Loaded {name}: {} updates.",
                    app.game.copilot.dqn.updates
                ));
            }
            Err(e) => dom::error(&format!(
                "{name} was not loaded: {e}. The current copilot is unchanged."
            )),
        }
    })?;
    Ok(())
}

/// Hooks the browser tests read: frame statistics, the game's counters, and a trajectory
/// hash computed by the same code the native tests use.
fn install_test_hooks(app: &Rc<RefCell<App>>) -> Result<(), String> {
    let w = window();
    let set = |name: &str, f: &JsValue| {
        js_sys::Reflect::set(&w, &JsValue::from_str(name), f)
            .map(|_| ())
            .map_err(|_| format!("cannot set window.{name}"))
    };
    let a = app.clone();
    let stats = Closure::<dyn Fn() -> String>::new(move || a.borrow().stats.json());
    set("saFrameStats", stats.as_ref())?;
    stats.forget();
    let a = app.clone();
    let state = Closure::<dyn Fn() -> String>::new(move || {
        let app = a.borrow();
        let g = &app.game;
        let t = g.training();
        serde_json::json!({
            "episode": g.episode(),
            "steps": g.env().steps(),
            "obs": g.env().observe(),
            "outcomes": g.history,
            "updates": t.total_updates,
            "pending": t.pending,
            "mode": g.mode.name(),
            "backend": app.gpu.backend,
            "presented": app.presented,
            "skipped": app.skipped,
            "canvas": [app.gpu.config.width, app.gpu.config.height],
            "format": format!("{:?} {:?}", app.gpu.config.format, app.gpu.config.alpha_mode),
        })
        .to_string()
    });
    set("saState", state.as_ref())?;
    state.forget();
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
        serde_json::to_string(&crate::experiments::speed::measure(&now, seconds))
            .unwrap_or_default()
    });
    set("saSpeed", speed.as_ref())?;
    speed.forget();
    let a = app.clone();
    let pixels = Closure::<dyn Fn() -> js_sys::Promise>::new(move || {
        let a = a.clone();
        wasm_bindgen_futures::future_to_promise(async move {
            let r = pixel_check(&a)
                .await
                .unwrap_or_else(|e| format!("error: {e}"));
            Ok(JsValue::from_str(&r))
        })
    });
    set("saPixelCheck", pixels.as_ref())?;
    pixels.forget();
    Ok(())
}

/// Draws the current frame with the page's device into an offscreen texture and reads it
/// back: the fraction of lit pixels, as JSON. (Headless Chromium shows a SwiftShader WebGPU
/// canvas as blank to screenshots and `toDataURL`, and rejects this readback's `mapAsync` with
/// "A valid external Instance reference no longer exists"; on WebGL2, and on WebGPU with a
/// real GPU, it reads the renderer's pixels.)
async fn pixel_check(app: &Rc<RefCell<App>>) -> Result<String, String> {
    let (device, target, scope) = {
        let a = app.borrow();
        let scope = a.gpu.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let (w, h) = (a.gpu.config.width.min(480), a.gpu.config.height.min(320));
        let mut renderer = Renderer::new(&a.gpu.device, a.gpu.config.format);
        renderer.resize(w, h);
        let target = crate::render::gpu::Readback::new(&a.gpu.device, a.gpu.config.format, w, h);
        let frame = draw(&a.game.env().view(), Some(&a.exhaust), w, h);
        target.draw(&mut renderer, &a.gpu.device, &a.gpu.queue, &frame);
        (a.gpu.device.clone(), target, scope)
    };
    let done: Rc<RefCell<Option<Result<(), wgpu::BufferAsyncError>>>> = Rc::default();
    let d = done.clone();
    target
        .buffer
        .slice(..)
        .map_async(wgpu::MapMode::Read, move |r| *d.borrow_mut() = Some(r));
    if let Some(e) = scope.pop().await {
        return Err(format!("drawing the readback frame: {e}"));
    }
    for _ in 0..500 {
        let _ = device.poll(wgpu::PollType::Poll);
        if done.borrow().is_some() {
            break;
        }
        dom::sleep_ms(10).await;
    }
    let result = done.borrow_mut().take();
    match result {
        Some(Ok(())) => {}
        Some(Err(e)) => return Err(format!("mapping the readback failed: {e}")),
        None => return Err("the readback did not complete in 5 s".into()),
    }
    let pixels = {
        let data = target
            .buffer
            .slice(..)
            .get_mapped_range()
            .map_err(|e| e.to_string())?;
        target.unpad(&data)
    };
    target.buffer.unmap();
    let lit = pixels
        .chunks_exact(4)
        .filter(|p| u32::from(p[0]) + u32::from(p[1]) + u32::from(p[2]) > 120)
        .count();
    Ok(serde_json::json!({
        "width": target.width,
        "height": target.height,
        "lit_fraction": lit as f64 / (pixels.len() / 4).max(1) as f64,
    })
    .to_string())
}

/// The same hash as `sa hash`: reset with `seed`, step the comma-separated actions.
pub fn trajectory_hash(scene: &str, seed: u64, actions: &str) -> Result<u64, String> {
    let scene: SceneKind = scene.parse().map_err(|e| format!("scene: {e}"))?;
    let actions = crate::sim::hash::parse_actions(actions)?;
    Ok(crate::sim::hash::episode_hash(scene, seed, &actions))
}

fn start_loop(app: Rc<RefCell<App>>) {
    type FrameCallback = Rc<RefCell<Option<Closure<dyn FnMut(f64)>>>>;
    let f: FrameCallback = Rc::new(RefCell::new(None));
    let g = f.clone();
    *g.borrow_mut() = Some(Closure::new(move |t: f64| {
        let hidden = window().document().is_some_and(|d| d.hidden());
        if hidden {
            // A hidden tab pauses: no ticks, and no catch-up when it comes back.
            app.borrow_mut().last_time = None;
        } else {
            app.borrow_mut().frame(t);
        }
        if let Some(cb) = f.borrow().as_ref() {
            let _ = window().request_animation_frame(cb.as_ref().unchecked_ref());
        }
    }));
    if let Some(cb) = g.borrow().as_ref() {
        let _ = window().request_animation_frame(cb.as_ref().unchecked_ref());
    }
}
