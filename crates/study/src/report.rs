//! The analysis as a Markdown report: per scene, the rates per condition and participant, the
//! paper's repeated-measures ANOVA and its power, the binomial tests against the copilot
//! alone, every compared condition (`design_report`), the questionnaires and the replay
//! check. One name for each thing: the pilot alone, the copilot alone, and each assisted
//! condition by its study name.

use super::analysis::SceneAnalysis;
use sa_stats::Anova;

use super::markdown::fmt_p;
pub use super::markdown::md;
pub use super::tables::conditions_table;

fn fmt_anova(a: &Option<Anova>) -> String {
    match a {
        Some(a) => format!(
            "F({:.0}, {:.0}) = {:.3}, p = {}",
            a.df_effect,
            a.df_error,
            a.f,
            fmt_p(a.p)
        ),
        None => "not computable (fewer than two participants with both conditions, or no error variance)".into(),
    }
}

/// "1 participant", "12 participants".
fn participants(n: usize) -> String {
    if n == 1 {
        "1 participant".into()
    } else {
        format!("{n} participants")
    }
}

/// The report the analysis command prints, as Markdown.
pub fn report(analyses: &[SceneAnalysis]) -> String {
    use std::fmt::Write;
    let mut out = String::new();
    for a in analyses {
        let _ = writeln!(
            out,
            "# {} ({}; studies: {})\n",
            a.scene.name(),
            participants(a.participants.len()),
            a.studies
                .iter()
                .map(|s| md(s))
                .collect::<Vec<_>>()
                .join(", ")
        );
        let _ = writeln!(out, "## Per participant (test blocks)\n");
        let _ = writeln!(
            out,
            "| participant | condition | episodes | success | crash | action changes / step | copilot's action / step |"
        );
        let _ = writeln!(out, "|---|---|---|---|---|---|---|");
        for r in &a.rates {
            let _ = writeln!(
                out,
                "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {} |",
                md(&r.participant),
                r.condition.name(),
                r.episodes,
                r.success(),
                r.crash(),
                r.action_change_rate,
                r.intervention_rate
                    .map_or("-".into(), |v| format!("{v:.3}"))
            );
        }
        let _ = writeln!(
            out,
            "\n## Overall (mean ± standard error over participants)\n"
        );
        out.push_str(&conditions_table(a));
        let _ = writeln!(
            out,
            "\n## The paper's test: the pilot alone against pilot-copilot (repeated-measures ANOVA, {})\n",
            participants(a.anova_participants)
        );
        let _ = writeln!(out, "- success rate: {}", fmt_anova(&a.anova_success));
        let _ = writeln!(out, "- crash rate: {}", fmt_anova(&a.anova_crash));
        let (better_s, better_c, better_both, paired) = super::power::better_assisted(a);
        let _ = writeln!(
            out,
            "- success with the copilot above the pilot alone's for {better_s} of {paired} participants, crash below it for {better_c}, both for {better_both}"
        );
        let _ = writeln!(
            out,
            "\n## Power of the paper's test\n\nFor the effect these sessions show, by the noncentral F (noncentrality N x F / {} for N participants; p < {}):\n",
            a.anova_participants,
            super::power::ALPHA
        );
        let power = super::power::noncentral(a);
        if power.is_empty() {
            let _ = writeln!(
                out,
                "None: the ANOVA above needs two participants who flew both conditions and some variance; `sa rehearse --power` simulates it for any design."
            );
        }
        for p in power {
            let _ = writeln!(
                out,
                "- {}: power {:.2} at {} participants; {} for {:.0}% power",
                p.measure,
                p.power_here,
                p.participants,
                p.needed.map_or(
                    format!("more than {} participants", super::power::MAX_PARTICIPANTS),
                    |n| format!("{n} participants")
                ),
                100.0 * super::power::TARGET
            );
        }
        let _ = writeln!(
            out,
            "\n## Binomial tests of pilot-copilot against the copilot alone (two-sided, exact)\n"
        );
        if let Some(solo) = &a.solo_copilot {
            let c = solo.counts;
            let n = f64::from(c.episodes.max(1));
            let _ = writeln!(
                out,
                "The copilot alone ({}): success {:.3}, crash {:.3} over {} episodes{}.{}\n",
                solo.source,
                f64::from(c.successes) / n,
                f64::from(c.crashes) / n,
                c.episodes,
                if solo.source == super::analysis::SoloSource::Simulated {
                    ": the study's starting copilot alone on the assisted block's seeds"
                } else {
                    ", pooled over the blocks where participants watched it"
                },
                solo.paper.map_or(String::new(), |[s, k]| format!(
                    " The paper's Figure 3 point (the authors' analysis constant, from \
                     simulation): success {s:.3}, crash {k:.3}."
                ))
            );
        }
        if a.binomial.is_empty() {
            let _ = writeln!(out, "No copilot alone to test against.");
        } else {
            let _ = writeln!(
                out,
                "| participant | measure | k / n | the copilot alone's rate | p |"
            );
            let _ = writeln!(out, "|---|---|---|---|---|");
            for b in &a.binomial {
                let _ = writeln!(
                    out,
                    "| {} | {} | {} / {} | {:.3} | {} |",
                    md(&b.participant),
                    b.measure,
                    b.k,
                    b.n,
                    b.p0,
                    match (b.p_value, &b.no_test) {
                        (Some(p), _) => fmt_p(p),
                        (None, Some(why)) => format!("no test: {why}"),
                        (None, None) => "-".into(),
                    }
                );
            }
        }
        out.push_str(&super::design_report::section(a));
        let _ = writeln!(
            out,
            "\n## Questionnaires (7-point, 1 = strongly disagree)\n"
        );
        if a.questionnaire.is_empty() {
            let _ = writeln!(out, "No answers.");
        } else {
            let _ = writeln!(
                out,
                "| after | item | n | mean ± se | median | counts 1..7 |"
            );
            let _ = writeln!(out, "|---|---|---|---|---|---|");
            for q in &a.questionnaire {
                let _ = writeln!(
                    out,
                    "| {} | {} | {} | {:.2} ± {:.2} | {} | {:?} |",
                    md(&q.after),
                    md(&q.item),
                    q.answers,
                    q.mean,
                    q.se,
                    q.median,
                    q.counts
                );
            }
        }
        let _ = writeln!(
            out,
            "\nReplayed {} test episodes through the simulator: {} did not reproduce their recorded observations.{}\n",
            a.replayed,
            a.replay_mismatches.len(),
            a.replay_mismatches
                .iter()
                .map(|m| format!("\n- {}", md(&m.to_string())))
                .collect::<String>()
        );
        if !a.problems.is_empty() {
            let _ = writeln!(
                out,
                "Records refused or corrected before counting ({}):\n{}",
                a.problems.len(),
                a.problems
                    .iter()
                    .map(|m| format!("- {}\n", md(&m.to_string())))
                    .collect::<String>()
            );
        }
    }
    out
}
