//! The analysis's Markdown tables that both the report and `sa rehearse`'s summary print
//! (its own file, so that neither of those imports the other).

use super::analysis::SceneAnalysis;

/// The rates by condition as a Markdown table (mean ± standard error over participants):
/// the report's overall table, and what `sa rehearse` prints.
pub fn conditions_table(a: &SceneAnalysis) -> String {
    use std::fmt::Write;
    let mut out = String::from(
        "| condition | participants | episodes | success | crash | action changes / step | copilot's action / step (intervention rate) |\n|---|---|---|---|---|---|---|\n",
    );
    for c in &a.conditions {
        let rate = match (c.intervention_mean, c.intervention_se) {
            (Some(m), Some(se)) => format!("{m:.3} ± {se:.3}"),
            _ => "-".into(),
        };
        let _ = writeln!(
            out,
            "| {} | {} | {} | {:.3} ± {:.3} | {:.3} ± {:.3} | {:.3} ± {:.3} | {rate} |",
            c.condition.name(),
            c.participants,
            c.episodes,
            c.success_mean,
            c.success_se,
            c.crash_mean,
            c.crash_se,
            c.action_change_mean,
            c.action_change_se
        );
    }
    out
}
