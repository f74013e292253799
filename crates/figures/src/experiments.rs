//! The experiments' figures (native only): Figure 2's curves with their CSV, the sweeps'
//! success against alpha, the assistance comparison's bars, and the diffusion copilot's
//! success and crash against gamma, drawn from the same runs and rows as the tables.
//!
//! Contract: each function writes its files into `dir` and nothing else; a failure names
//! the file.

use std::path::{Path, PathBuf};

use crate::plot::{PlotError, Series, grouped_bars, line_chart};
use sa_agent::sharing::SharingRule;
use sa_episode::episode::EpisodeRecord;
use sa_episode::pilots::PilotKind;
use sa_experiments::RunResult;
use sa_experiments::assistance;
use sa_experiments::files::{WriteError, write_atomic};
use sa_experiments::output::{FigureFailed, Rows};
use sa_experiments::plan::Plan;
use sa_experiments::tables::SweepRow;
use sa_stats::{band, moving_average};

/// Draws the experiment's figures into `dir`.
pub fn draw(
    plan: &Plan,
    results: &[RunResult],
    rows: &Rows,
    dir: &Path,
) -> Result<(), FigureFailed> {
    if plan.which.draws_curves() {
        curves(results, &plan.pilots, dir)?;
    }
    match rows {
        Rows::Sweep(r) => {
            sweep(r, dir, plan.which.name())?;
        }
        Rows::Assistance(r) => {
            assistance(r, &plan.rules, dir)?;
            gamma_sweep(r, &plan.rules, dir)?;
        }
        _ => {}
    }
    Ok(())
}

#[derive(Debug, thiserror::Error)]
pub enum FigureError {
    #[error(transparent)]
    Plot(#[from] PlotError),
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// Figure 2: reward and success against training episode, moving average of 20, mean and
/// standard-error band over seeds, one line per pilot; the numbers as `curves.csv`.
pub fn curves(results: &[RunResult], pilots: &[PilotKind], dir: &Path) -> Result<(), FigureError> {
    let mut csv = String::from("pilot,episode,reward_mean,reward_se,success_mean,success_se\n");
    let (mut reward, mut success) = (Vec::new(), Vec::new());
    for &p in pilots {
        let runs: Vec<&RunResult> = results
            .iter()
            .filter(|r| r.spec.pilot == p && r.spec.copilot.is_some())
            .collect();
        let ma = |f: &dyn Fn(&EpisodeRecord) -> f64| {
            band(
                &runs
                    .iter()
                    .map(|r| moving_average(&r.records.iter().map(f).collect::<Vec<_>>(), 20))
                    .collect::<Vec<_>>(),
            )
        };
        let rw = ma(&|r| r.return_general + r.return_feedback);
        let sc = ma(&|r| f64::from(u8::from(r.success)));
        for (i, ((rm, rs), (sm, ss))) in rw.iter().zip(&sc).enumerate() {
            csv.push_str(&format!("{p},{i},{rm:.4},{rs:.4},{sm:.4},{ss:.4}\n"));
        }
        let pts = |b: &[(f64, f64)]| -> Vec<(f64, f64, f64)> {
            b.iter()
                .enumerate()
                .map(|(i, &(m, s))| (i as f64, m, s))
                .collect()
        };
        reward.push(Series {
            name: p.name().into(),
            points: pts(&rw),
        });
        success.push(Series {
            name: p.name().into(),
            points: pts(&sc),
        });
    }
    write_atomic(&dir.join("curves.csv"), csv.as_bytes())?;
    line_chart(
        &dir.join("figure2-reward.svg"),
        "Reward with the copilot (moving average 20, ± SE over seeds)",
        "episode",
        "reward",
        &reward,
    )?;
    line_chart(
        &dir.join("figure2-success.svg"),
        "Success with the copilot (moving average 20, ± SE over seeds)",
        "episode",
        "success rate",
        &success,
    )?;
    Ok(())
}

/// A sweep's success against alpha, a line per row, as `dir/NAME.svg`.
pub fn sweep(rows: &[SweepRow], dir: &Path, name: &str) -> Result<PathBuf, FigureError> {
    let series: Vec<Series> = rows
        .iter()
        .map(|r| Series {
            name: r.row.clone(),
            points: r
                .points
                .iter()
                .map(|p| (f64::from(p.alpha), p.success.mean, p.success.se))
                .collect(),
        })
        .collect();
    let path = dir.join(format!("{name}.svg"));
    line_chart(
        &path,
        "Success rate against alpha",
        "alpha",
        "success rate",
        &series,
    )?;
    Ok(path)
}

/// The assistance table's figures: success and crash per pilot, one bar per condition.
pub fn assistance(
    rows: &[assistance::Row],
    rules: &[SharingRule],
    dir: &Path,
) -> Result<(), FigureError> {
    let groups: Vec<String> = rows.iter().map(|r| r.pilot.to_string()).collect();
    let conditions: Vec<String> = std::iter::once("solo".to_string())
        .chain(rules.iter().map(|r| r.name()))
        .collect();
    for (what, file) in [
        ("success", "assistance-success.svg"),
        ("crash", "assistance-crash.svg"),
    ] {
        let series: Vec<(String, Vec<(f64, f64)>)> = conditions
            .iter()
            .map(|c| {
                let v = rows
                    .iter()
                    .map(|r| {
                        r.figures
                            .iter()
                            .find(|f| &f.condition == c)
                            .map_or((0.0, 0.0), |f| {
                                let cell = if what == "success" {
                                    f.success
                                } else {
                                    f.crash
                                };
                                (cell.mean, cell.se)
                            })
                    })
                    .collect();
                (c.clone(), v)
            })
            .collect();
        grouped_bars(
            &dir.join(file),
            &format!("{what} rate by pilot and control-sharing rule (last 100 episodes)"),
            what,
            &groups,
            &series,
        )?;
    }
    Ok(())
}

/// The diffusion copilot's success and crash against its level gamma, a line per pilot (gamma
/// 0 is the pilot alone), as `dir/diffusion-gamma-success.svg` and `-crash.svg`: drawn when
/// the comparison holds the plain diffusion rule at two levels or more. Returns the files.
pub fn gamma_sweep(
    rows: &[assistance::Row],
    rules: &[SharingRule],
    dir: &Path,
) -> Result<Vec<PathBuf>, FigureError> {
    let levels: Vec<(f64, String)> = rules
        .iter()
        .filter_map(|r| match r {
            SharingRule::Diffusion(d) if !d.ida => Some((f64::from(d.gamma()), r.name())),
            _ => None,
        })
        .collect();
    if levels.len() < 2 {
        return Ok(Vec::new());
    }
    let mut files = Vec::new();
    for what in ["success", "crash"] {
        let series: Vec<Series> = rows
            .iter()
            .map(|row| {
                let cell = |cond: &str| {
                    row.figures.iter().find(|f| f.condition == cond).map(|f| {
                        let c = if what == "success" {
                            f.success
                        } else {
                            f.crash
                        };
                        (c.mean, c.se)
                    })
                };
                let mut points: Vec<(f64, f64, f64)> = std::iter::once((0.0, "solo".to_string()))
                    .chain(levels.iter().cloned())
                    .filter_map(|(g, cond)| cell(&cond).map(|(m, se)| (g, m, se)))
                    .collect();
                points.sort_by(|a, b| a.0.total_cmp(&b.0));
                Series {
                    name: row.pilot.to_string(),
                    points,
                }
            })
            .collect();
        let path = dir.join(format!("diffusion-gamma-{what}.svg"));
        line_chart(
            &path,
            &format!("The diffusion copilot: {what} rate against gamma (0: the pilot alone)"),
            "gamma",
            &format!("{what} rate"),
            &series,
        )?;
        files.push(path);
    }
    Ok(files)
}
