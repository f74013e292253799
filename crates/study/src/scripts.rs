//! What `sa analyze` writes beside its report for a researcher to extend: `model.csv` (one
//! row per counted test episode, outcomes from the replay), `analysis.R` (the report's mixed
//! model, refit with lme4's `glmer`) and `analysis.py` (statsmodels: a GEE with exchangeable
//! correlation, a population-averaged model and so not the same estimator as the mixed
//! model; its odds ratios are the marginal ones, nearer 1).
//!
//! Contract: the scripts read `model.csv` from their own folder, fit each study's model
//! with the levels, reference and terms the report used, and print one tab-separated line
//! per term (`term`, study, measure, name, estimate, standard error) that a test compares
//! with `analysis.json`. Ids are written as CSV cells and the study ids as quoted string
//! literals, never as code.

use std::fmt::Write;

use super::analysis::SceneAnalysis;
use super::design::GLMM_AGQ;

/// `model.csv`: study, participant, condition, position, success, crash.
pub fn model_csv(analyses: &[SceneAnalysis]) -> String {
    let mut out = csv::Writer::from_writer(Vec::new());
    out.write_record([
        "study",
        "participant",
        "condition",
        "position",
        "success",
        "crash",
    ])
    .expect("writing to memory");
    for a in analyses {
        let study = a.studies.first().map_or("", String::as_str);
        for r in &a.design.rows {
            out.write_record([
                study,
                &r.participant,
                r.condition.name(),
                &r.position.to_string(),
                &u8::from(r.success).to_string(),
                &u8::from(r.crash).to_string(),
            ])
            .expect("writing to memory");
        }
    }
    String::from_utf8(out.into_inner().expect("in memory")).expect("CSV of UTF-8 cells")
}

/// A string as a double-quoted literal both R and Python read back as itself.
fn literal(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' | '\\' => {
                out.push('\\');
                out.push(c);
            }
            c if c.is_ascii_graphic() || c == ' ' => out.push(c),
            c => {
                // Eight hex digits after \U: a code point in both R and Python.
                let _ = write!(out, "\\U{:08x}", c as u32);
            }
        }
    }
    out.push('"');
    out
}

/// Each model the report fit: (study id, measure, its conditions in order, every compared
/// condition, whether it has the position term), the strings as literals.
fn models(analyses: &[SceneAnalysis]) -> Vec<(String, String, String, String, bool)> {
    analyses
        .iter()
        .flat_map(|a| {
            let study = literal(a.studies.first().map_or("", String::as_str));
            let compared = a
                .design
                .compared
                .iter()
                .map(|c| literal(c.name()))
                .collect::<Vec<_>>()
                .join(", ");
            a.design
                .glmm_models
                .iter()
                .filter(|m| m.not_fit.is_none())
                .map(move |m| {
                    (
                        study.clone(),
                        literal(m.measure),
                        m.levels
                            .iter()
                            .map(|c| literal(c.name()))
                            .collect::<Vec<_>>()
                            .join(", "),
                        compared.clone(),
                        m.position_term,
                    )
                })
        })
        .collect()
}

/// `analysis.R`.
pub fn analysis_r(analyses: &[SceneAnalysis]) -> String {
    let mut out = format!(
        r#"# The mixed-effects logistic regressions of `sa analyze`'s report, refit with lme4 from
# model.csv (one row per counted test episode; outcomes from the replay).
# Run: Rscript analysis.R (Debian: apt-get install r-cran-lme4). Extend freely: add terms,
# random slopes, or another family.
suppressMessages(library(lme4))
args <- commandArgs(trailingOnly = FALSE)
here <- dirname(sub("^--file=", "", args[grep("^--file=", args)][1]))
d <- read.csv(file.path(if (is.na(here)) "." else here, "model.csv"), stringsAsFactors = FALSE)
fit <- function(study, measure, levels, position) {{
  s <- d[d$study == study & d$condition %in% levels, ]
  s$condition <- factor(s$condition, levels = levels)
  s$participant <- factor(s$participant)
  terms <- if (length(levels) < 2) "position" else if (position) "condition + position" else "condition"
  f <- as.formula(paste(measure, "~", terms, "+ (1 | participant)"))
  m <- tryCatch(glmer(f, data = s, family = binomial, nAGQ = {GLMM_AGQ}),
                error = function(e) {{ message(study, " ", measure, ": ", conditionMessage(e)); NULL }})
  if (is.null(m)) return(invisible(NULL))
  cf <- summary(m)$coefficients
  cat(sprintf("\n%s, %s: sd of the participants' intercepts %.4f\n", study, measure,
              attr(VarCorr(m)$participant, "stddev")))
  print(cbind(cf, odds_ratio = exp(cf[, 1]), ci_low = exp(cf[, 1] - qnorm(0.975) * cf[, 2]),
              ci_high = exp(cf[, 1] + qnorm(0.975) * cf[, 2])))
  for (i in seq_len(nrow(cf))) {{
    cat(sprintf("term\t%s\t%s\t%s\t%.10f\t%.10f\n", study, measure, rownames(cf)[i], cf[i, 1], cf[i, 2]))
  }}
}}
# The condition's likelihood-ratio test over every compared condition (one the report left
# out for separation included: glmer then nears the supremum, with a warning).
lrt <- function(study, measure, levels, position) {{
  s <- d[d$study == study & d$condition %in% levels, ]
  s$condition <- factor(s$condition, levels = levels)
  s$participant <- factor(s$participant)
  rest <- if (position) "position + (1 | participant)" else "(1 | participant)"
  fit1 <- function(terms) suppressWarnings(glmer(as.formula(paste(measure, "~", terms)), data = s,
                                                  family = binomial, nAGQ = {GLMM_AGQ}))
  with <- fit1(paste("condition +", rest))
  without <- fit1(rest)
  a <- anova(without, with)
  cat(sprintf("\n%s, %s: the condition, likelihood ratio chi2(%d) = %.4f, p = %.4g\n", study, measure,
              a$Df[2], a$Chisq[2], a[["Pr(>Chisq)"]][2]))
  cat(sprintf("lrt\t%s\t%s\t%.10f\t%d\n", study, measure, a$Chisq[2], a$Df[2]))
}}
"#
    );
    for (study, measure, levels, compared, position) in models(analyses) {
        let position = if position { "TRUE" } else { "FALSE" };
        let _ = writeln!(out, "fit({study}, {measure}, c({levels}), {position})");
        if compared.contains(',') {
            let _ = writeln!(out, "lrt({study}, {measure}, c({compared}), {position})");
        }
    }
    out
}

/// `analysis.py`.
pub fn analysis_py(analyses: &[SceneAnalysis]) -> String {
    let mut out = String::from(
        r#""""The episodes of `sa analyze`'s report as a population-averaged model: a GEE (statsmodels)
with exchangeable correlation within each participant, fit to model.csv. Not the report's
estimator: the mixed model (analysis.R, lme4's glmer) gives odds ratios for a given
participant, this one for the population on average, nearer 1. For the mixed model in
Python, statsmodels' BinomialBayesMixedGLM is the nearest (a Bayesian approximation).
Run: python analysis.py (pip install statsmodels pandas)."""
from pathlib import Path

import numpy as np
import pandas as pd
import statsmodels.api as sm
import statsmodels.formula.api as smf

pd.set_option("display.width", 200)
pd.set_option("display.max_columns", 10)
d = pd.read_csv(Path(__file__).with_name("model.csv"))


def fit(study, measure, levels, position):
    s = d[(d["study"] == study) & d["condition"].isin(levels)].copy()
    s["condition"] = pd.Categorical(s["condition"], categories=levels)
    terms = ("condition + position" if position else "condition") if len(levels) > 1 else "position"
    model = smf.gee(f"{measure} ~ {terms}", groups="participant", data=s,
                    family=sm.families.Binomial(), cov_struct=sm.cov_struct.Exchangeable())
    try:
        r = model.fit()
    except Exception as e:  # a separated outcome, say: named, and the next model runs
        print(f"{study}, {measure}: {e}")
        return
    ci = np.exp(r.conf_int())
    print(f"\n{study}, {measure} (GEE, exchangeable)")
    print(pd.DataFrame({"odds_ratio": np.exp(r.params), "ci_low": ci[0], "ci_high": ci[1],
                        "p": r.pvalues}))
    for name, est, se in zip(r.params.index, r.params, r.bse):
        print(f"term\t{study}\t{measure}\t{name}\t{est:.10f}\t{se:.10f}")


"#,
    );
    for (study, measure, levels, _, position) in models(analyses) {
        let _ = writeln!(
            out,
            "fit({study}, {measure}, [{levels}], {})",
            if position { "True" } else { "False" }
        );
    }
    out
}
