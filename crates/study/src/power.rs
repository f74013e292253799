//! How many participants a study needs: the power of its tests for the effect its sessions
//! show: the paper's repeated-measures ANOVA (the pilot alone against pilot-copilot), and,
//! for any design, the ANOVA over every compared condition and the mixed model.
//!
//! Contract: two methods, each stated where its figures are printed.
//! - [`noncentral`]: the noncentral F for the observed effect (`stats::rm_anova_power`),
//!   for any sessions, real or rehearsed; what `sa analyze` reports.
//! - [`resampled`]: simulation over rehearsal draws: groups of N participants drawn with
//!   replacement from a pool of rehearsed participants, in turn from each order flown (the
//!   first orders get the odd ones), each group tested as the analysis tests it; the power
//!   is the share of groups with p < 0.05. What `sa rehearse --power` prints.
//!
//! Both are pure and seeded; the statistics are those of [`sa_stats`].

use std::fmt::Write;

use serde::Serialize;

use super::StudyError;
use super::analysis::{ParticipantRates, SceneAnalysis, analyze};
use super::definition::Condition;
use super::record::Session;
use sa_sim::rng::SimRng;
use sa_stats::{Anova, participants_for_power, rm_anova, rm_anova_k, rm_anova_power};

/// The test level every power figure here is for.
pub const ALPHA: f64 = 0.05;
/// The power a researcher plans for.
pub const TARGET: f64 = 0.8;
/// The largest group [`noncentral`] searches.
pub const MAX_PARTICIPANTS: usize = 500;

/// The noncentral-F power of one measure's ANOVA.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Noncentral {
    pub measure: &'static str,
    pub participants: usize,
    /// The power at the sessions' own number of participants.
    pub power_here: f64,
    /// The fewest participants for [`TARGET`] power at [`ALPHA`], if at most
    /// [`MAX_PARTICIPANTS`] do.
    pub needed: Option<usize>,
}

/// The noncentral-F power of the analysis' two ANOVAs (see the module contract).
pub fn noncentral(a: &SceneAnalysis) -> Vec<Noncentral> {
    let n = a.anova_participants;
    [("success", &a.anova_success), ("crash", &a.anova_crash)]
        .into_iter()
        .filter_map(|(measure, anova)| {
            let anova = anova.as_ref()?;
            Some(Noncentral {
                measure,
                participants: n,
                power_here: rm_anova_power(anova, n, n, ALPHA),
                needed: participants_for_power(anova, n, TARGET, ALPHA, MAX_PARTICIPANTS),
            })
        })
        .collect()
}

/// One group size's resampled power: the share of groups whose test has p < [`ALPHA`].
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PowerRow {
    pub participants: usize,
    /// The paper's ANOVA (the pilot alone against pilot-copilot), where the study has both.
    pub success: Option<f64>,
    pub crash: Option<f64>,
    /// Both of the paper's ANOVAs below [`ALPHA`] in the same group.
    pub both: Option<f64>,
    /// The ANOVA over every compared condition (Greenhouse-Geisser corrected), where there
    /// are two or more.
    pub k_success: Option<f64>,
    pub k_crash: Option<f64>,
    /// The mixed model's likelihood-ratio test of the condition, over the first
    /// `glmm_draws` groups (a group whose model cannot be fit counts as no detection).
    pub glmm_success: Option<f64>,
    pub glmm_crash: Option<f64>,
    pub glmm_draws: u32,
}

/// What a drawn participant brings to a group.
struct Pooled {
    /// The paper's pair: [pilot success, pilot-copilot success, pilot crash, pilot-copilot crash].
    paper: Option<[f64; 4]>,
    /// Success and crash in every compared condition, in order.
    k: Option<[Vec<f64>; 2]>,
    rows: Vec<super::design::ModelRow>,
}

/// The pool's participants grouped by the order they flew.
fn by_order(pool: &[Session], a: &SceneAnalysis) -> Vec<Vec<Pooled>> {
    let find = |p: &str, c: Condition| -> Option<&ParticipantRates> {
        a.rates
            .iter()
            .find(|r| r.participant == p && r.condition == c)
    };
    let mut orders: Vec<(Vec<Condition>, Vec<Pooled>)> = Vec::new();
    for s in pool {
        let p = s.session_id.as_str();
        let paper = find(p, Condition::Pilot)
            .zip(find(p, Condition::PilotCopilot))
            .map(|(solo, with)| [solo.success(), with.success(), solo.crash(), with.crash()]);
        let k = a
            .design
            .compared
            .iter()
            .map(|&c| find(p, c).map(|r| (r.success(), r.crash())))
            .collect::<Option<Vec<_>>>()
            .map(|v| {
                [
                    v.iter().map(|x| x.0).collect(),
                    v.iter().map(|x| x.1).collect(),
                ]
            });
        let rows = a
            .design
            .rows
            .iter()
            .filter(|r| r.participant == p)
            .cloned()
            .collect();
        let pooled = Pooled { paper, k, rows };
        match orders.iter_mut().find(|(o, _)| *o == s.order) {
            Some((_, rows)) => rows.push(pooled),
            None => orders.push((s.order.clone(), vec![pooled])),
        }
    }
    orders.sort_by(|x, y| format!("{:?}", x.0).cmp(&format!("{:?}", y.0)));
    orders.into_iter().map(|(_, rows)| rows).collect()
}

/// Resampled power at each of `sizes` (see the module contract), `draws` groups each; the
/// mixed model on the first `glmm_draws` of them (it is the slow one).
pub fn resampled(
    pool: &[Session],
    sizes: &[usize],
    draws: u32,
    glmm_draws: u32,
    seed: u64,
) -> Result<Vec<PowerRow>, StudyError> {
    let analyses = analyze(pool, 0);
    let [a] = analyses.as_slice() else {
        return Err(StudyError::Record(format!(
            "a power pool is one study's sessions, not {}",
            analyses.len()
        )));
    };
    let compared = &a.design.compared;
    if compared.len() < 2 {
        return Err(StudyError::Record(format!(
            "the study has {} condition(s) the participants fly: there is no comparison to power",
            compared.len()
        )));
    }
    let groups = by_order(pool, a);
    if groups.is_empty() || groups.iter().any(Vec::is_empty) {
        return Err(StudyError::Record(
            "the power pool has no participant".into(),
        ));
    }
    let paper = groups.iter().flatten().all(|p| p.paper.is_some());
    let within = groups.iter().flatten().all(|p| p.k.is_some());
    let glmm_draws = glmm_draws.min(draws);
    let mut rng = SimRng::new(seed ^ 0x706f_7765);
    let below = |t: Option<Anova>| t.is_some_and(|t| t.p < ALPHA);
    Ok(sizes
        .iter()
        .map(|&n| {
            let mut hits = [0u32; 7];
            for draw in 0..draws {
                let group: Vec<&Pooled> = (0..n)
                    .map(|k| {
                        let g = &groups[k % groups.len()];
                        &g[rng.int_inclusive(0, g.len() as i64 - 1) as usize]
                    })
                    .collect();
                if paper {
                    let table = |i: usize| -> Vec<Vec<f64>> {
                        group
                            .iter()
                            .filter_map(|p| p.paper)
                            .map(|r| vec![r[i], r[i + 1]])
                            .collect()
                    };
                    let (s, c) = (below(rm_anova(&table(0))), below(rm_anova(&table(2))));
                    hits[0] += u32::from(s);
                    hits[1] += u32::from(c);
                    hits[2] += u32::from(s && c);
                }
                if within {
                    for m in 0..2 {
                        let table: Vec<Vec<f64>> = group
                            .iter()
                            .filter_map(|p| p.k.as_ref())
                            .map(|k| k[m].clone())
                            .collect();
                        hits[3 + m] +=
                            u32::from(rm_anova_k(&table).is_some_and(|t| t.p_gg < ALPHA));
                    }
                }
                if draw < glmm_draws {
                    // Each drawn participant is its own participant, even when drawn twice.
                    let rows: Vec<super::design::ModelRow> = group
                        .iter()
                        .enumerate()
                        .flat_map(|(k, p)| {
                            p.rows.iter().map(move |r| super::design::ModelRow {
                                participant: k.to_string(),
                                ..r.clone()
                            })
                        })
                        .collect();
                    for (m, measure) in ["success", "crash"].into_iter().enumerate() {
                        let (model, _) = super::design::fit_measure(measure, compared, &rows);
                        hits[5 + m] +=
                            u32::from(model.condition_lrt.is_some_and(|(_, _, p)| p < ALPHA));
                    }
                }
            }
            let share = |k: u32, of: u32| f64::from(k) / f64::from(of.max(1));
            let when = |on: bool, k: u32, of: u32| on.then(|| share(k, of));
            PowerRow {
                participants: n,
                success: when(paper, hits[0], draws),
                crash: when(paper, hits[1], draws),
                both: when(paper, hits[2], draws),
                k_success: when(within, hits[3], draws),
                k_crash: when(within, hits[4], draws),
                glmm_success: when(glmm_draws > 0, hits[5], glmm_draws),
                glmm_crash: when(glmm_draws > 0, hits[6], glmm_draws),
                glmm_draws,
            }
        })
        .collect())
}

/// The resampled power as a Markdown table, with its method.
pub fn resampled_table(rows: &[PowerRow], pool: u32, draws: u32) -> String {
    let glmm_draws = rows.first().map_or(0, |r| r.glmm_draws);
    let mut out = format!(
        "\nPower at p < {ALPHA}: {draws} groups per size ({glmm_draws} for the mixed model) drawn with replacement from {pool} rehearsed participants on fresh seeds, in turn from each order flown\n\n| participants | paper's ANOVA: success | crash | both | every condition (ANOVA, Greenhouse-Geisser): success | crash | mixed model (likelihood-ratio test of the condition): success | crash |\n|---|---|---|---|---|---|---|---|\n"
    );
    let cell = |v: Option<f64>| v.map_or("-".to_string(), |v| format!("{v:.2}"));
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {} | {} | {} |",
            r.participants,
            cell(r.success),
            cell(r.crash),
            cell(r.both),
            cell(r.k_success),
            cell(r.k_crash),
            cell(r.glmm_success),
            cell(r.glmm_crash)
        );
    }
    out
}

/// What `sa rehearse` prints of one study's analysis: the rates by condition, how many
/// participants did better assisted, the ANOVAs and the noncentral power.
pub fn rehearsal_summary(a: &SceneAnalysis) -> String {
    let mut out = format!(
        "\n{} ({} participants)\n\n{}",
        a.studies.join(", "),
        a.participants.len(),
        super::tables::conditions_table(a)
    );
    if let Some(solo) = &a.solo_copilot {
        let n = f64::from(solo.counts.episodes.max(1));
        let _ = writeln!(
            out,
            "| copilot alone ({}) | | {} | {:.3} | {:.3} | |",
            solo.source,
            solo.counts.episodes,
            f64::from(solo.counts.successes) / n,
            f64::from(solo.counts.crashes) / n
        );
    }
    let better = better_assisted(a);
    let _ = writeln!(
        out,
        "\nSuccess with the copilot above the pilot alone's for {} of {} participants, crash below it for {}; both for {}.",
        better.0, better.3, better.1, better.2
    );
    for (name, t) in [("success", &a.anova_success), ("crash", &a.anova_crash)] {
        match t {
            Some(t) => {
                let _ = writeln!(
                    out,
                    "RM-ANOVA on {name} (the pilot alone against pilot-copilot): F({}, {}) = {:.2}, p = {:.2e}",
                    t.df_effect, t.df_error, t.f, t.p
                );
            }
            None => {
                let _ = writeln!(
                    out,
                    "RM-ANOVA on {name}: not defined (no variance left, or fewer than 2 participants)"
                );
            }
        }
    }
    // The design's own comparison, where it has more than the paper's two conditions.
    if a.design.compared.len() > 2 {
        for m in &a.design.anova_k {
            let _ = writeln!(
                out,
                "RM-ANOVA over the {} conditions on {}: F({}, {}) = {:.2}, p = {:.2e}, Greenhouse-Geisser p = {:.2e}",
                a.design.compared.len(),
                m.measure,
                m.df1,
                m.df2,
                m.f,
                m.p,
                m.p_gg
            );
        }
        if let Some(why) = &a.design.no_test {
            let _ = writeln!(out, "The conditions are not compared: {why}.");
        } else if a.design.anova_k.is_empty() {
            let _ = writeln!(
                out,
                "RM-ANOVA over the {} conditions: not defined (no variance left for the error term)",
                a.design.compared.len()
            );
        }
    }
    for p in noncentral(a) {
        let _ = writeln!(
            out,
            "Power on {} at {} participants (noncentral F for this effect): {:.2}; {} for {:.0}% power",
            p.measure,
            p.participants,
            p.power_here,
            p.needed.map_or(
                format!("more than {MAX_PARTICIPANTS} participants"),
                |n| format!("{n} participants")
            ),
            100.0 * TARGET
        );
    }
    out
}

/// (success above solo, crash below solo, both, participants who flew both).
pub fn better_assisted(a: &SceneAnalysis) -> (usize, usize, usize, usize) {
    let find = |p: &str, c| {
        a.rates
            .iter()
            .find(|r| r.participant == p && r.condition == c)
    };
    let (mut s, mut c, mut both, mut n) = (0, 0, 0, 0);
    for p in &a.participants {
        let (Some(solo), Some(assisted)) =
            (find(p, Condition::Pilot), find(p, Condition::PilotCopilot))
        else {
            continue;
        };
        n += 1;
        let bs = assisted.success() > solo.success();
        let bc = assisted.crash() < solo.crash();
        s += usize::from(bs);
        c += usize::from(bc);
        both += usize::from(bs && bc);
    }
    (s, c, both, n)
}
