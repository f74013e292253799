//! The study analysis' figures (native only): rates per condition, Figure 3's plots and
//! the questionnaires, drawn from a [`SceneAnalysis`] as `sa analyze` writes them.
//!
//! Contract: reads only the analysis given; writes `SCENE-*.svg` files into the folder and
//! nothing else; a failure names the file.

use std::path::Path;

use crate::plot::{self, PlotError};
use sa_study::Condition;
use sa_study::analysis::SceneAnalysis;

/// Draws every figure of one scene's analysis into `out` as `SCENE-*.svg`.
pub fn draw(a: &SceneAnalysis, out: &Path) -> Result<(), PlotError> {
    let scene = a.scene.name();
    let groups: Vec<String> = a
        .conditions
        .iter()
        .map(|c| c.condition.name().to_string())
        .collect();
    plot::grouped_bars(
        &out.join(format!("{scene}-rates.svg")),
        &format!("{scene}: success and crash rate per condition (mean ± s.e. over participants)"),
        "rate",
        &groups,
        &[
            (
                "success".into(),
                a.conditions
                    .iter()
                    .map(|c| (c.success_mean, c.success_se))
                    .collect(),
            ),
            (
                "crash".into(),
                a.conditions
                    .iter()
                    .map(|c| (c.crash_mean, c.crash_se))
                    .collect(),
            ),
        ],
    )?;
    plot::grouped_bars(
        &out.join(format!("{scene}-action-changes.svg")),
        &format!("{scene}: executed-action changes per step"),
        "changes per step",
        &groups,
        &[(
            "action changes".into(),
            a.conditions
                .iter()
                .map(|c| (c.action_change_mean, c.action_change_se))
                .collect(),
        )],
    )?;
    // Figure 3's other plots: each participant's success against crash, solo and assisted,
    // with the solo copilot's point (and the paper's, where it prints one).
    let f3 = &a.figure3;
    let mut points: Vec<plot::PointGroup> = [Condition::Pilot, Condition::PilotCopilot]
        .into_iter()
        .map(|c| {
            (
                format!("participants, {}", c.name()),
                f3.points
                    .iter()
                    .filter(|p| p.condition == c)
                    .map(|p| (p.crash, p.success))
                    .collect(),
            )
        })
        .collect();
    if let Some(solo) = &a.solo_copilot {
        let n = f64::from(solo.counts.episodes.max(1));
        points.push((
            format!("copilot alone ({})", solo.source),
            vec![(
                f64::from(solo.counts.crashes) / n,
                f64::from(solo.counts.successes) / n,
            )],
        ));
        if let Some([s, c]) = solo.paper {
            points.push(("copilot alone (the paper's Figure 3)".into(), vec![(c, s)]));
        }
    }
    plot::scatter(
        &out.join(format!("{scene}-participants.svg")),
        &format!("{scene}: success against crash, per participant"),
        "crash rate",
        "success rate",
        &points,
    )?;
    let bins = sa_study::figure3::change_bin_labels();
    plot::grouped_bars(
        &out.join(format!("{scene}-action-change-histogram.svg")),
        &format!(
            "{scene}: fraction of actions that differ from the previous one (share of episodes)"
        ),
        "share of episodes",
        &bins,
        &f3.curves
            .iter()
            .map(|c| {
                (
                    c.condition.name().to_string(),
                    c.change_histogram.iter().map(|&v| (v, 0.0)).collect(),
                )
            })
            .collect::<Vec<_>>(),
    )?;
    plot::line_chart(
        &out.join(format!("{scene}-input-frequency.svg")),
        &format!("{scene}: share of steps with a key held, over normalised episode time"),
        "episode time (fraction)",
        "key held",
        &f3.curves
            .iter()
            .map(|c| plot::Series {
                name: c.condition.name().to_string(),
                points: c
                    .input_frequency
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| ((i as f64 + 0.5) / c.input_frequency.len() as f64, v, 0.0))
                    .collect(),
            })
            .collect::<Vec<_>>(),
    )?;
    // Paths relative to the pad, so episodes of different terrains overlay.
    let rel = |p: &sa_study::analysis::PathSample| -> Vec<(f64, f64)> {
        p.path
            .iter()
            .map(|q| (f64::from(q[0] - p.pad[0]), f64::from(q[1])))
            .collect()
    };
    let background: Vec<(f64, f64)> = a
        .paths
        .first()
        .map(|p| {
            p.terrain
                .iter()
                .map(|q| (f64::from(q[0] - p.pad[0]), f64::from(q[1])))
                .collect()
        })
        .unwrap_or_default();
    let groups: Vec<plot::PathGroup> = Condition::ALL
        .into_iter()
        .map(|c| {
            (
                c.name().to_string(),
                a.paths
                    .iter()
                    .filter(|p| p.condition == c)
                    .map(rel)
                    .collect(),
            )
        })
        .filter(|g: &plot::PathGroup| !g.1.is_empty())
        .collect();
    plot::paths_chart(
        &out.join(format!("{scene}-trajectories.svg")),
        &format!("{scene}: trajectories, x relative to the goal (terrain of the first)"),
        &background,
        &groups,
    )?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_study::fixtures::session;

    #[test]
    fn every_figure_of_an_analysis_is_drawn_for_its_scene() {
        let sessions: Vec<_> = (0..2u64).map(|i| session(&format!("P{i}"), i, 2)).collect();
        let analyses = sa_study::analysis::analyze(&sessions, 2);
        let dir = tempfile::tempdir().unwrap();
        for a in &analyses {
            draw(a, dir.path()).unwrap();
        }
        let mut drawn: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        drawn.sort();
        assert!(drawn.len() >= 4, "{drawn:?}");
        assert!(
            drawn
                .iter()
                .all(|f| f.starts_with("lander-") && f.ends_with(".svg"))
        );
        for f in &drawn {
            let text = std::fs::read_to_string(dir.path().join(f)).unwrap();
            assert!(text.starts_with("<svg"), "{f}");
        }
    }
}
