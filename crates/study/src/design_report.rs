//! The report's sections on the study's own design (`study::design`): every compared
//! condition together and in pairs, the mixed model, the order, the questionnaires'
//! comparisons and the pace the sessions kept.
//!
//! Contract: a number is printed only where its test was made; everywhere else the
//! section says why not. Conditions are named by their study names and rules.

use std::fmt::Write;

use super::analysis::SceneAnalysis;
use super::definition::Condition;
use super::design::{Design, GLMM_AGQ};
use super::markdown::fmt_p;

fn opt(v: Option<f64>, f: impl Fn(f64) -> String) -> String {
    v.map_or("-".into(), f)
}

fn arrow(order: &[Condition]) -> String {
    order
        .iter()
        .map(|c| c.name())
        .collect::<Vec<_>>()
        .join(" → ")
}

/// The design sections of one study's analysis.
pub fn section(a: &SceneAnalysis) -> String {
    let d = &a.design;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "\n## Every condition compared ({})\n",
        d.titles.join("; ")
    );
    if let Some(why) = &d.no_test {
        let _ = writeln!(out, "No test: {why}.");
    } else {
        anova(d, &mut out);
        pairs(d, &mut out);
        glmm(d, &mut out);
    }
    order(d, &mut out);
    questionnaires(d, &mut out);
    pace(d, &mut out);
    out
}

fn anova(d: &Design, out: &mut String) {
    let n = d.anova_k.first().map_or(0, |m| m.participants);
    let _ = writeln!(
        out,
        "### Repeated-measures ANOVA over the {} conditions ({n} participants who flew all)\n",
        d.compared.len()
    );
    if d.anova_k.is_empty() {
        let _ = writeln!(
            out,
            "Not computable: no variance left for the error term.\n"
        );
        return;
    }
    let _ = writeln!(
        out,
        "| measure | F | p | Greenhouse-Geisser ε, p | Huynh-Feldt ε, p | Mauchly's W (p) | partial η² [95% CI] | Friedman Q (p), Kendall's W |\n|---|---|---|---|---|---|---|---|"
    );
    for m in &d.anova_k {
        let _ = writeln!(
            out,
            "| {} | F({:.0}, {:.0}) = {:.3} | {} | {:.3}, {} | {:.3}, {} | {} | {:.3} [{:.3}, {:.3}] | {} |",
            m.measure,
            m.df1,
            m.df2,
            m.f,
            fmt_p(m.p),
            m.epsilon_gg,
            fmt_p(m.p_gg),
            m.epsilon_hf,
            fmt_p(m.p_hf),
            match (m.mauchly_w, m.mauchly_p) {
                (Some(w), Some(p)) => format!("{w:.3} ({})", fmt_p(p)),
                _ => "- (two conditions: sphericity holds)".into(),
            },
            m.np2,
            m.np2_ci_low,
            m.np2_ci_high,
            match (m.friedman_q, m.friedman_p, m.kendall_w) {
                (Some(q), Some(p), Some(w)) => format!("{q:.3} ({}), {w:.3}", fmt_p(p)),
                _ => "- (needs three participants)".into(),
            }
        );
    }
}

fn pairs(d: &Design, out: &mut String) {
    let _ = writeln!(
        out,
        "\n### Pairs: paired t-tests (Holm over each measure's pairs), Wilcoxon signed-rank beside\n"
    );
    if d.contrasts.is_empty() {
        let _ = writeln!(out, "No pair has variance in its differences.");
        return;
    }
    let _ = writeln!(
        out,
        "| measure | a − b | mean difference [95% CI] | t | p | p (Holm) | d_z [95% CI] | Wilcoxon W, p (Holm) |\n|---|---|---|---|---|---|---|---|"
    );
    for c in &d.contrasts {
        let _ = writeln!(
            out,
            "| {} | {} − {} | {:.3} [{:.3}, {:.3}] | t({:.0}) = {:.3} | {} | {} | {:.2} [{:.2}, {:.2}] | {} |",
            c.measure,
            c.a.name(),
            c.b.name(),
            c.mean_diff,
            c.ci_low,
            c.ci_high,
            c.df,
            c.t,
            fmt_p(c.p),
            fmt_p(c.p_holm),
            c.dz,
            c.dz_ci_low,
            c.dz_ci_high,
            match (c.wilcoxon_w, c.wilcoxon_p_holm) {
                (Some(w), Some(p)) => format!("{w:.1}, {}", fmt_p(p)),
                _ => "- (every difference zero)".into(),
            }
        );
    }
}

fn glmm(d: &Design, out: &mut String) {
    let _ = writeln!(
        out,
        "\n### Episodes: mixed-effects logistic regression\n\n`outcome ~ condition + position + (1 | participant)`, binomial, adaptive Gauss-Hermite quadrature with {GLMM_AGQ} nodes (lme4's `glmer(nAGQ = {GLMM_AGQ})`; `analysis.R` fits the same model to `model.csv`). Each model's reference is its first condition; position is the block's place among the test blocks.\n"
    );
    for m in &d.glmm_models {
        match &m.not_fit {
            Some(why) => {
                let _ = writeln!(out, "- {}: not fit: {why}.", m.measure);
            }
            None => {
                let _ = writeln!(
                    out,
                    "- {}: {}{} episodes of {} participants; participants' intercepts sd {:.3}; the condition: {}{}{}",
                    m.measure,
                    if m.left_out.is_empty() {
                        format!("reference {}; ", m.levels.first().map_or("-", |c| c.name()))
                    } else {
                        format!(
                            "left out: {}; reference {}; ",
                            m.left_out.join("; "),
                            m.levels.first().map_or("-", |c| c.name())
                        )
                    },
                    m.episodes,
                    m.participants,
                    m.sigma.unwrap_or(f64::NAN),
                    m.condition_lrt.map_or("-".into(), |(chi2, df, p)| format!(
                        "likelihood ratio χ²({df:.0}) = {chi2:.3}, p = {}",
                        fmt_p(p)
                    )),
                    m.condition_wald
                        .map_or(String::new(), |(chi2, df, p)| format!(
                            " (Wald χ²({df:.0}) = {chi2:.3}, p = {})",
                            fmt_p(p)
                        )),
                    if m.position_term {
                        ""
                    } else {
                        " (every session flew one order: position left out)"
                    }
                );
            }
        }
    }
    if d.glmm.is_empty() {
        return;
    }
    let _ = writeln!(
        out,
        "\n| measure | term | odds ratio [95% Wald CI] | log odds ± se | z | p |\n|---|---|---|---|---|---|"
    );
    for t in &d.glmm {
        let _ = writeln!(
            out,
            "| {} | {} | {:.3} [{:.3}, {:.3}] | {:.3} ± {:.3} | {:.3} | {} |",
            t.measure,
            t.term.term,
            t.term.odds_ratio,
            t.term.ci_low,
            t.term.ci_high,
            t.term.estimate,
            t.term.se,
            t.term.z,
            fmt_p(t.term.p)
        );
    }
}

fn order(d: &Design, out: &mut String) {
    let _ = writeln!(out, "\n### Order and learning\n");
    let flown: usize = d.orders.iter().map(|o| o.participants).sum();
    let _ = writeln!(
        out,
        "{flown} participants over {} of the counterbalancing's {} orders: {}.",
        d.orders.len(),
        d.orders_expected,
        if d.orders_even {
            "each flown equally often"
        } else {
            "not evenly filled (an order effect can then pass for a condition effect)"
        }
    );
    for o in &d.orders {
        let _ = writeln!(out, "- {}: {}", arrow(&o.order), o.participants);
    }
    if !d.positions.is_empty() {
        let _ = writeln!(
            out,
            "\n| position | participants | success (mean) | crash (mean) |\n|---|---|---|---|"
        );
        for p in &d.positions {
            let _ = writeln!(
                out,
                "| {} | {} | {:.3} | {:.3} |",
                p.position, p.participants, p.success_mean, p.crash_mean
            );
        }
    }
    for t in d.glmm.iter().filter(|t| t.term.term == "position") {
        let _ = writeln!(
            out,
            "\nEach later block, {}: odds ratio {:.3} [{:.3}, {:.3}], p = {} (the mixed model's position term).",
            t.measure,
            t.term.odds_ratio,
            t.term.ci_low,
            t.term.ci_high,
            fmt_p(t.term.p)
        );
    }
}

fn questionnaires(d: &Design, out: &mut String) {
    let _ = writeln!(
        out,
        "\n### Questionnaires compared between conditions (Wilcoxon signed-rank, Holm over every item and pair)\n"
    );
    if let Some(why) = &d.questionnaire_no_test {
        let _ = writeln!(out, "No test: {why}.");
        return;
    }
    let _ = writeln!(
        out,
        "| item | a − b | participants | median difference | W | p | p (Holm) |\n|---|---|---|---|---|---|---|"
    );
    for t in &d.questionnaire_tests {
        let _ = writeln!(
            out,
            "| {} | {} − {} | {} | {:.1} | {} | {} | {} |",
            super::markdown::md(&t.item),
            t.a.name(),
            t.b.name(),
            t.participants,
            t.median_diff,
            opt(t.w, |w| format!("{w:.1}")),
            opt(t.p, fmt_p),
            opt(t.p_holm, fmt_p)
        );
    }
}

fn pace(d: &Design, out: &mut String) {
    let _ = writeln!(
        out,
        "\n### Pace (the counted episodes, as the pages measured them)\n\n| condition | episodes | share of real time (mean, lowest) | pause between episodes (s) | wait for the copilot's training (mean, longest ms) |\n|---|---|---|---|---|"
    );
    for t in &d.timing {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} |",
            t.condition.name(),
            t.episodes,
            match (t.realtime_mean, t.realtime_min) {
                (Some(m), Some(lo)) => format!("{m:.3}, {lo:.3}"),
                _ => "-".into(),
            },
            opt(t.pause_mean_s, |v| format!("{v:.2}")),
            match (t.learner_wait_mean_ms, t.learner_wait_max_ms) {
                (Some(m), Some(hi)) => format!("{m:.0}, {hi:.0}"),
                _ => "-".into(),
            }
        );
    }
}
