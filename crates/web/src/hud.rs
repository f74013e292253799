//! The side panel's figures (episode, outcomes, alpha, overrides, training, backend) and the
//! banner over the game (the task, why the episode ended, the quadrotor's instruments).

use wasm_bindgen::JsCast;

use super::dom::{by_id, set_text};
use sa_game::Game;
use sa_game::task::{instruments_text, outcome_text, task_text};
use sa_render::draw::OBJECT_COLOURS;
use sa_sim::{Outcome, SceneView};

/// The banner over the game: what to do (the quadrotor's target named, with its colour) and,
/// once the episode has ended, why. Shown in every mode, the study's included; the copilot
/// never reads it.
pub fn banner(view: &SceneView) {
    set_text("banner-task", &task_text(view));
    set_text("banner-why", &outcome_text(view).unwrap_or_default());
    set_text(
        "banner-instruments",
        &instruments_text(view).unwrap_or_default(),
    );
    if let Some(e) = by_id("banner-swatch")
        .ok()
        .and_then(|e| e.dyn_into::<web_sys::HtmlElement>().ok())
    {
        let style = e.style();
        match view {
            SceneView::Quadrotor(v) => {
                let [r, g, b, _] = OBJECT_COLOURS[v.target].map(|c| (c * 255.0).round() as u8);
                let _ = style.set_property("background", &format!("rgb({r}, {g}, {b})"));
                let _ = style.set_property("display", "inline-block");
            }
            SceneView::Lander(_) => {
                let _ = style.set_property("display", "none");
            }
        }
    }
}

/// Refreshes the HUD (the page calls it every few frames).
pub fn show(g: &Game, alpha_now: f32, overrode: bool, backend: &str) {
    let t = g.training();
    set_text("hud-episode", &format!("{}", g.episode() + 1));
    set_text("hud-success", &g.successes().to_string());
    set_text("hud-crash", &g.crashes().to_string());
    // Intervention and the diffusion rules read no alpha: the HUD says so rather than show
    // one (the diffusion rules show their level instead).
    match g.copilot().sharing() {
        r if r.takes_alpha() => set_text("hud-alpha", &format!("{alpha_now:.2}")),
        sa_agent::sharing::SharingRule::Diffusion(d) => set_text(
            "hud-alpha",
            &format!("none ({}, gamma {:.2})", d.name(), d.gamma()),
        ),
        _ => set_text("hud-alpha", "none (intervention)"),
    }
    let assisted = g.mode.assisted();
    set_text(
        "hud-override",
        if assisted && overrode { "yes" } else { "no" },
    );
    let status = if !assisted {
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
            Outcome::Success => '✔',
            o if o.is_crash() => '✖',
            _ => '·',
        })
        .collect();
    set_text("hud-history", &history);
    set_text("hud-backend", backend);
}
