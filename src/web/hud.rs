//! The side panel's figures: episode, outcomes, alpha, overrides, training, backend.

use super::dom::set_text;
use crate::game::Game;
use crate::sim::Outcome;

/// Refreshes the HUD (the page calls it every few frames).
pub fn show(g: &Game, alpha_now: f32, overrode: bool, backend: &str) {
    let t = g.training();
    set_text("hud-episode", &format!("{}", g.episode() + 1));
    set_text("hud-success", &g.successes().to_string());
    set_text("hud-crash", &g.crashes().to_string());
    set_text("hud-alpha", &format!("{alpha_now:.2}"));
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
