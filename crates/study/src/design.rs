//! Any study's design analysed as researchers analyse one now: every condition the
//! participants fly compared together (the repeated-measures ANOVA with its sphericity
//! corrections, Friedman beside it), every pair (paired t-tests and Wilcoxon signed-rank
//! tests, Holm-adjusted, with d_z), the episodes modelled by a mixed-effects logistic
//! regression (condition and the block's position, a random intercept per participant),
//! the order's effect and balance, and the questionnaires' items compared between
//! conditions.
//!
//! Contract: the conditions compared are the study's own, in its order, less `copilot` (a
//! block the participant only watches; it is the solo copilot the binomial tests use). The
//! first is every model's reference. Rates come from replayed, checked episodes only (what
//! `analysis` counts); the ANOVA, the t-tests and Friedman take the participants who flew
//! every compared condition, the mixed model every counted episode. Where a test cannot be
//! made, the analysis says why instead of printing a number.

use std::collections::BTreeMap;

use serde::Serialize;

use super::definition::{Condition, StudyDef};
use super::plan::{BlockKind, Plan};
use super::rates::ParticipantRates;
use super::record::{EpisodeLog, Session};
use sa_sim::Outcome;
use sa_stats::{
    GlmmError, Term, fit_logistic_glmm, friedman, holm, np2_interval, paired_t, rm_anova_k,
    wald_joint, wald_terms, wilcoxon,
};

/// Quadrature nodes per participant in the mixed model (`nAGQ` in `analysis.R`).
pub const GLMM_AGQ: usize = 9;

/// What a condition is called in the report: its study name and, for an assisted one, the
/// rule that shares control.
pub fn condition_title(def: &StudyDef, c: Condition) -> String {
    match c {
        Condition::Pilot => "pilot (the pilot alone)".into(),
        Condition::Copilot => "copilot (the copilot alone, watched)".into(),
        Condition::PilotCopilot if def.assist.takes_alpha() => format!(
            "pilot-copilot ({} at alpha {})",
            def.assist.name(),
            def.alpha
        ),
        Condition::PilotCopilot => format!("pilot-copilot ({})", def.assist.name()),
        Condition::PilotIntervention => "pilot-intervention (intervention)".into(),
    }
}

/// The k-condition ANOVA of one measure, as `analysis.json`'s `anova_k` holds it.
#[derive(Clone, Debug, Serialize)]
pub struct MeasureAnova {
    pub measure: &'static str,
    pub participants: usize,
    #[serde(rename = "F")]
    pub f: f64,
    pub df1: f64,
    pub df2: f64,
    pub p: f64,
    pub epsilon_gg: f64,
    pub p_gg: f64,
    pub epsilon_hf: f64,
    pub p_hf: f64,
    /// Mauchly's W and p (three conditions or more).
    pub mauchly_w: Option<f64>,
    pub mauchly_p: Option<f64>,
    pub np2: f64,
    pub np2_ci_low: f64,
    pub np2_ci_high: f64,
    pub friedman_q: Option<f64>,
    pub friedman_p: Option<f64>,
    pub kendall_w: Option<f64>,
}

/// One pair of conditions on one measure (`contrasts`): a - b.
#[derive(Clone, Debug, Serialize)]
pub struct Contrast {
    pub measure: &'static str,
    pub a: Condition,
    pub b: Condition,
    pub mean_diff: f64,
    pub t: f64,
    pub df: f64,
    pub p: f64,
    /// Holm-adjusted over this measure's pairs.
    pub p_holm: f64,
    pub dz: f64,
    /// The 95% interval of the mean difference.
    pub ci_low: f64,
    pub ci_high: f64,
    pub dz_ci_low: f64,
    pub dz_ci_high: f64,
    pub wilcoxon_w: Option<f64>,
    pub wilcoxon_p: Option<f64>,
    pub wilcoxon_p_holm: Option<f64>,
}

/// One fixed effect of one measure's mixed model (`glmm`).
#[derive(Clone, Debug, Serialize)]
pub struct GlmmTerm {
    pub measure: &'static str,
    #[serde(flatten)]
    pub term: Term,
}

/// One measure's mixed model as a whole.
#[derive(Clone, Debug, Serialize)]
pub struct GlmmModel {
    pub measure: &'static str,
    pub episodes: usize,
    pub participants: usize,
    /// The random intercepts' standard deviation (log odds).
    pub sigma: Option<f64>,
    pub log_likelihood: Option<f64>,
    /// The joint Wald test of the condition terms: (chi-square, df, p).
    pub condition_wald: Option<(f64, f64, f64)>,
    /// The likelihood-ratio test of the condition (every compared one, left-out ones
    /// included) against the model without it (lme4: `anova(without, with)`): (chi-square,
    /// df, p).
    pub condition_lrt: Option<(f64, f64, f64)>,
    /// Whether the block's position is in the model (not when the order never varies).
    pub position_term: bool,
    /// The conditions in the model, the first its reference: the compared conditions less
    /// those in `left_out`.
    pub levels: Vec<Condition>,
    /// Conditions left out of the model, each with why: an outcome that never (or always)
    /// happens in a condition has an infinite odds ratio (the data are separated), and
    /// lme4 would print a meaningless estimate with a huge standard error.
    pub left_out: Vec<String>,
    /// Why there is no model, when there is none.
    pub not_fit: Option<String>,
}

/// How often each order of the test blocks was flown.
#[derive(Clone, Debug, Serialize)]
pub struct OrderCount {
    pub order: Vec<Condition>,
    pub participants: usize,
}

/// Rates at each position of the test blocks, whatever the condition there.
#[derive(Clone, Debug, Serialize)]
pub struct PositionRates {
    pub position: u32,
    pub participants: usize,
    pub success_mean: f64,
    pub crash_mean: f64,
}

/// One questionnaire item compared between two conditions' blocks.
#[derive(Clone, Debug, Serialize)]
pub struct ItemTest {
    pub item: String,
    pub a: Condition,
    pub b: Condition,
    pub participants: usize,
    pub median_diff: f64,
    pub w: Option<f64>,
    pub p: Option<f64>,
    /// Holm-adjusted over every item and pair.
    pub p_holm: Option<f64>,
}

/// One validated 7-point answer: (participant's session, condition of the block, item, value).
pub type Likert = (String, Condition, String, u8);

/// One counted episode as the mixed model and `model.csv` see it.
#[derive(Clone, Debug, Serialize)]
pub struct ModelRow {
    pub participant: String,
    pub condition: Condition,
    /// The block's place among the session's test blocks, from 1.
    pub position: u32,
    pub success: bool,
    pub crash: bool,
}

#[derive(Clone, Debug, Default, Serialize)]
pub struct Design {
    /// The conditions compared, in the study's order; the first is the reference.
    pub compared: Vec<Condition>,
    pub titles: Vec<String>,
    /// Why the conditions are not compared, when they are not.
    pub no_test: Option<String>,
    pub anova_k: Vec<MeasureAnova>,
    pub contrasts: Vec<Contrast>,
    pub glmm: Vec<GlmmTerm>,
    pub glmm_models: Vec<GlmmModel>,
    pub orders: Vec<OrderCount>,
    /// How many orders the counterbalancing has, and whether each was flown equally often.
    pub orders_expected: usize,
    pub orders_even: bool,
    pub positions: Vec<PositionRates>,
    pub questionnaire_tests: Vec<ItemTest>,
    /// Why the questionnaires are not compared, when they are not.
    pub questionnaire_no_test: Option<String>,
    /// The pace the sessions kept, per condition.
    pub timing: Vec<super::pace::Timing>,
    #[serde(skip)]
    pub rows: Vec<ModelRow>,
}

const MEASURES: [&str; 2] = ["success", "crash"];

fn measure(r: &ParticipantRates, m: &str) -> f64 {
    if m == "success" {
        r.success()
    } else {
        r.crash()
    }
}

/// The design analysis of one study's sessions (see the module's contract). `episodes[i]`
/// are `group[i]`'s counted test episodes with their replayed outcomes.
pub fn analyze(
    def: &StudyDef,
    group: &[&Session],
    episodes: &[Vec<(&EpisodeLog, Outcome)>],
    rates: &[ParticipantRates],
    answers: &[Likert],
) -> Design {
    let compared: Vec<Condition> = def
        .conditions
        .iter()
        .copied()
        .filter(|&c| c != Condition::Copilot)
        .collect();
    let mut d = Design {
        titles: compared.iter().map(|&c| condition_title(def, c)).collect(),
        compared: compared.clone(),
        ..Design::default()
    };
    d.rows = model_rows(group, episodes, &compared);
    orders(def, group, &mut d);
    positions(&mut d);
    d.timing = super::pace::timing(&compared, episodes);
    let complete: Vec<Vec<&ParticipantRates>> = group
        .iter()
        .filter_map(|s| {
            compared
                .iter()
                .map(|&c| {
                    rates
                        .iter()
                        .find(|r| r.participant == s.session_id && r.condition == c)
                })
                .collect::<Option<Vec<_>>>()
        })
        .collect();
    d.no_test = if compared.len() < 2 {
        Some(format!(
            "the study has one condition the participants fly ({}): its rates are above, and there is nothing to compare them with",
            d.titles.first().map_or("none", String::as_str)
        ))
    } else if complete.len() < 2 {
        Some(format!(
            "{} participant(s) flew every compared condition; the tests need two at least",
            complete.len()
        ))
    } else {
        None
    };
    if d.no_test.is_none() {
        within_tests(&compared, &complete, &mut d);
        for m in MEASURES {
            let (model, terms) = fit_measure(m, &compared, &d.rows);
            d.glmm.extend(terms);
            d.glmm_models.push(model);
        }
    }
    questionnaire_tests(&compared, answers, &mut d);
    d
}

fn model_rows(
    group: &[&Session],
    episodes: &[Vec<(&EpisodeLog, Outcome)>],
    compared: &[Condition],
) -> Vec<ModelRow> {
    let mut rows = Vec::new();
    for (s, eps) in group.iter().zip(episodes) {
        let plan = Plan::new(&s.study, s.participant_number);
        let tests: Vec<usize> = plan
            .blocks
            .iter()
            .filter(|b| b.kind == BlockKind::Test)
            .map(|b| b.index)
            .collect();
        for (e, o) in eps {
            let Some(at) = tests.iter().position(|&b| b == e.block) else {
                continue;
            };
            if compared.contains(&e.condition) {
                rows.push(ModelRow {
                    participant: s.session_id.clone(),
                    condition: e.condition,
                    position: at as u32 + 1,
                    success: *o == Outcome::Success,
                    crash: o.is_crash(),
                });
            }
        }
    }
    rows
}

fn orders(def: &StudyDef, group: &[&Session], d: &mut Design) {
    for s in group {
        let order = Plan::new(&s.study, s.participant_number).order;
        match d.orders.iter_mut().find(|o| o.order == order) {
            Some(o) => o.participants += 1,
            None => d.orders.push(OrderCount {
                order,
                participants: 1,
            }),
        }
    }
    d.orders.sort_by(|a, b| {
        b.participants
            .cmp(&a.participants)
            .then(a.order.cmp(&b.order))
    });
    let k = def.conditions.len();
    d.orders_expected = match def.counterbalance {
        super::condition::Counterbalance::Latin => super::plan::williams_rows(k).len(),
        super::condition::Counterbalance::Alternate if k > 1 => 2,
        _ => 1,
    };
    let counts: Vec<usize> = d.orders.iter().map(|o| o.participants).collect();
    d.orders_even =
        d.orders.len() == d.orders_expected && counts.iter().max() == counts.iter().min();
}

fn positions(d: &mut Design) {
    // Per participant and position: (episodes, successes, crashes).
    let mut cells: BTreeMap<(u32, &str), [u32; 3]> = BTreeMap::new();
    for r in &d.rows {
        let c = cells
            .entry((r.position, r.participant.as_str()))
            .or_default();
        c[0] += 1;
        c[1] += u32::from(r.success);
        c[2] += u32::from(r.crash);
    }
    let mut by_position: BTreeMap<u32, Vec<[u32; 3]>> = BTreeMap::new();
    for ((p, _), c) in cells {
        by_position.entry(p).or_default().push(c);
    }
    d.positions = by_position
        .into_iter()
        .map(|(position, cs)| {
            let rate = |i: usize| {
                sa_stats::mean(
                    &cs.iter()
                        .map(|c| f64::from(c[i]) / f64::from(c[0]))
                        .collect::<Vec<_>>(),
                )
            };
            PositionRates {
                position,
                participants: cs.len(),
                success_mean: rate(1),
                crash_mean: rate(2),
            }
        })
        .collect();
}

fn within_tests(compared: &[Condition], complete: &[Vec<&ParticipantRates>], d: &mut Design) {
    let k = compared.len();
    let pairs: Vec<(usize, usize)> = (0..k)
        .flat_map(|a| (a + 1..k).map(move |b| (a, b)))
        .collect();
    for m in MEASURES {
        let table: Vec<Vec<f64>> = complete
            .iter()
            .map(|row| row.iter().map(|r| measure(r, m)).collect())
            .collect();
        if let Some(a) = rm_anova_k(&table) {
            let fr = friedman(&table);
            let np2_ci = np2_interval(&a);
            d.anova_k.push(MeasureAnova {
                measure: m,
                participants: table.len(),
                f: a.f,
                df1: a.df1,
                df2: a.df2,
                p: a.p,
                epsilon_gg: a.epsilon_gg,
                p_gg: a.p_gg,
                epsilon_hf: a.epsilon_hf,
                p_hf: a.p_hf,
                mauchly_w: a.sphericity.map(|s| s.w),
                mauchly_p: a.sphericity.map(|s| s.p),
                np2: a.np2,
                np2_ci_low: np2_ci[0],
                np2_ci_high: np2_ci[1],
                friedman_q: fr.map(|f| f.q),
                friedman_p: fr.map(|f| f.p),
                kendall_w: fr.map(|f| f.w),
            });
        }
        let col = |j: usize| table.iter().map(|r| r[j]).collect::<Vec<f64>>();
        let tests: Vec<_> = pairs
            .iter()
            .filter_map(|&(a, b)| {
                let t = paired_t(&col(a), &col(b))?;
                Some((a, b, t, wilcoxon(&col(a), &col(b))))
            })
            .collect();
        let p_holm = holm(&tests.iter().map(|t| t.2.p).collect::<Vec<_>>());
        let w_holm = holm(
            &tests
                .iter()
                .map(|t| t.3.map_or(f64::NAN, |w| w.p))
                .collect::<Vec<_>>(),
        );
        for (i, (a, b, t, w)) in tests.into_iter().enumerate() {
            d.contrasts.push(Contrast {
                measure: m,
                a: compared[a],
                b: compared[b],
                mean_diff: t.mean_diff,
                t: t.t,
                df: t.df,
                p: t.p,
                p_holm: p_holm[i],
                dz: t.dz,
                ci_low: t.ci[0],
                ci_high: t.ci[1],
                dz_ci_low: t.dz_ci[0],
                dz_ci_high: t.dz_ci[1],
                wilcoxon_w: w.map(|w| w.w),
                wilcoxon_p: w.map(|w| w.p),
                wilcoxon_p_holm: w.map(|_| w_holm[i]),
            });
        }
    }
}

/// The names of the model's terms, as R prints them for `analysis.R`'s model.
pub fn term_names(compared: &[Condition], position: bool) -> Vec<String> {
    let mut names = vec!["(Intercept)".to_string()];
    names.extend(
        compared[1..]
            .iter()
            .map(|c| format!("condition{}", c.name())),
    );
    if position {
        names.push("position".into());
    }
    names
}

/// The mixed model of outcome `m` over `rows`: `levels` as the condition's (the first the
/// reference; no condition term when `condition` is false), with the position when asked.
fn fit_rows(
    m: &str,
    rows: &[&ModelRow],
    levels: &[Condition],
    position: bool,
    condition: bool,
) -> Result<sa_stats::GlmmFit, GlmmError> {
    let mut ids: BTreeMap<&str, usize> = BTreeMap::new();
    for r in rows {
        let n = ids.len();
        ids.entry(r.participant.as_str()).or_insert(n);
    }
    let x: Vec<Vec<f64>> = rows
        .iter()
        .map(|r| {
            let mut x = vec![1.0];
            if condition {
                x.extend(
                    levels[1..]
                        .iter()
                        .map(|&c| f64::from(u8::from(r.condition == c))),
                );
            }
            if position {
                x.push(f64::from(r.position));
            }
            x
        })
        .collect();
    let y: Vec<bool> = rows.iter().map(|r| outcome(m, r)).collect();
    let g: Vec<usize> = rows.iter().map(|r| ids[r.participant.as_str()]).collect();
    fit_logistic_glmm(&x, &y, &g, GLMM_AGQ)
}

fn outcome(m: &str, r: &ModelRow) -> bool {
    if m == "success" { r.success } else { r.crash }
}

/// One measure's mixed model over `rows` (see the module's contract): the model as a whole
/// and its terms. `sa rehearse --power` fits the same on resampled groups.
pub fn fit_measure(
    m: &'static str,
    compared: &[Condition],
    rows: &[ModelRow],
) -> (GlmmModel, Vec<GlmmTerm>) {
    let mut left_out = Vec::new();
    let levels: Vec<Condition> = compared
        .iter()
        .copied()
        .filter(|&c| {
            let n = rows.iter().filter(|r| r.condition == c).count();
            let k = rows
                .iter()
                .filter(|r| r.condition == c && outcome(m, r))
                .count();
            let separated = n > 0 && (k == 0 || k == n);
            if separated {
                left_out.push(format!(
                    "{} has {} {m} in {n} episodes (an infinite odds ratio)",
                    c.name(),
                    if k == 0 { "no" } else { "only" }
                ));
            }
            n > 0 && !separated
        })
        .collect();
    let all: Vec<&ModelRow> = rows
        .iter()
        .filter(|r| compared.contains(&r.condition))
        .collect();
    let kept: Vec<&ModelRow> = all
        .iter()
        .copied()
        .filter(|r| levels.contains(&r.condition))
        .collect();
    let mut position = true;
    let mut fit = fit_rows(m, &kept, &levels, true, true);
    if fit == Err(GlmmError::Singular) {
        // A fixed order: the position is the condition's, so it leaves the model.
        position = false;
        fit = fit_rows(m, &kept, &levels, false, true);
    }
    let mut model = GlmmModel {
        measure: m,
        episodes: kept.len(),
        participants: kept
            .iter()
            .map(|r| r.participant.as_str())
            .collect::<std::collections::BTreeSet<_>>()
            .len(),
        sigma: None,
        log_likelihood: None,
        condition_wald: None,
        condition_lrt: None,
        position_term: position,
        levels: levels.clone(),
        left_out,
        not_fit: None,
    };
    let mut terms = Vec::new();
    match fit {
        _ if levels.is_empty() => {
            model.not_fit = Some("no condition is left to model".into());
        }
        Ok(fit) => {
            let names = term_names(&levels, position);
            terms.extend(
                wald_terms(&fit, &names)
                    .into_iter()
                    .map(|term| GlmmTerm { measure: m, term }),
            );
            model.sigma = Some(fit.sigma);
            model.log_likelihood = Some(fit.log_likelihood);
            model.condition_wald = (levels.len() > 1)
                .then(|| wald_joint(&fit, &(1..levels.len()).collect::<Vec<_>>()))
                .flatten();
            if compared.len() > 1 {
                // Against the model without the condition, over every compared condition's
                // episodes: a left-out condition's episodes add nothing to the full model's
                // log-likelihood at its supremum (its odds ratio gone to infinity), so the
                // test holds under separation, where the Wald test cannot.
                let reduced = fit_rows(m, &all, compared, position, false);
                model.condition_lrt = reduced.ok().map(|r| {
                    let chi2 = (2.0 * (fit.log_likelihood - r.log_likelihood)).max(0.0);
                    let df = (compared.len() - 1) as f64;
                    (chi2, df, sa_stats::chi2_sf(chi2, df))
                });
            }
        }
        Err(e) => model.not_fit = Some(e.to_string()),
    }
    (model, terms)
}

fn questionnaire_tests(compared: &[Condition], answers: &[Likert], d: &mut Design) {
    let asked: Vec<Condition> = compared
        .iter()
        .copied()
        .filter(|c| answers.iter().any(|a| a.1 == *c))
        .collect();
    if asked.len() < 2 {
        d.questionnaire_no_test = Some(match asked.first() {
            Some(c) => format!(
                "the block questionnaires follow one compared condition only ({}): nothing to compare",
                c.name()
            ),
            None => "no block questionnaire was answered".into(),
        });
        return;
    }
    let mut items: Vec<&str> = answers.iter().map(|a| a.2.as_str()).collect();
    items.sort_unstable();
    items.dedup();
    let value = |p: &str, c: Condition, item: &str| {
        answers
            .iter()
            .find(|a| a.0 == p && a.1 == c && a.2 == item)
            .map(|a| f64::from(a.3))
    };
    let mut people: Vec<&str> = answers.iter().map(|a| a.0.as_str()).collect();
    people.sort_unstable();
    people.dedup();
    for item in items {
        for (i, &a) in asked.iter().enumerate() {
            for &b in &asked[i + 1..] {
                let pairs: Vec<(f64, f64)> = people
                    .iter()
                    .filter_map(|p| Some((value(p, a, item)?, value(p, b, item)?)))
                    .collect();
                let (xa, xb): (Vec<f64>, Vec<f64>) = pairs.iter().copied().unzip();
                let w = wilcoxon(&xa, &xb);
                let diffs: Vec<f64> = pairs.iter().map(|(x, y)| x - y).collect();
                d.questionnaire_tests.push(ItemTest {
                    item: item.to_string(),
                    a,
                    b,
                    participants: pairs.len(),
                    median_diff: sa_stats::median(&diffs),
                    w: w.map(|w| w.w),
                    p: w.map(|w| w.p),
                    p_holm: None,
                });
            }
        }
    }
    let adjusted = holm(
        &d.questionnaire_tests
            .iter()
            .map(|t| t.p.unwrap_or(f64::NAN))
            .collect::<Vec<_>>(),
    );
    for (t, p) in d.questionnaire_tests.iter_mut().zip(adjusted) {
        t.p_holm = t.p.map(|_| p);
    }
}
