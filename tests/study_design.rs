//! A study's own design through `sa rehearse` and `sa analyze`: every condition compared
//! (the shipped three-condition study), the statistics recomputed by SciPy and statsmodels,
//! the mixed model refit by lme4 from the scripts the analysis writes, a one-condition
//! study's honest "no test", and files the analysis writes never read back as sessions.
//!
//! R (with lme4) and Python (with SciPy and statsmodels: `.venv`, or `SA_PYTHON`) are used
//! where present; with `SA_REQUIRE_STATS_TOOLS=1` (scripts/test.sh sets it, having installed
//! them) their absence fails the test instead of skipping those checks.
#![cfg(not(target_arch = "wasm32"))]

use std::path::{Path, PathBuf};
use std::process::Command;

mod support;
use support::{sa, temp};

fn required() -> bool {
    std::env::var("SA_REQUIRE_STATS_TOOLS").is_ok_and(|v| v == "1")
}

fn python() -> Option<PathBuf> {
    let p = std::env::var_os("SA_PYTHON").map_or_else(
        || Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python"),
        PathBuf::from,
    );
    let ok = Command::new(&p)
        .args(["-c", "import scipy, statsmodels, pandas"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(
        ok || !required(),
        "{} cannot import scipy, statsmodels and pandas",
        p.display()
    );
    ok.then_some(p)
}

fn rscript() -> bool {
    let ok = Command::new("Rscript")
        .args(["-e", "suppressMessages(library(lme4))"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(ok || !required(), "Rscript with lme4 is not installed");
    ok
}

/// The shipped study, shorter: `conditions` in its order, `episodes` per block.
fn study_file(dir: &Path, conditions: &[&str], episodes: u32) -> PathBuf {
    let mut def: serde_json::Value =
        serde_json::from_str(include_str!("../assets/studies/lander-assist-rules.json")).unwrap();
    def["practice_episodes"] = 1.into();
    def["episodes_per_condition"] = episodes.into();
    def["max_episode_steps"] = 400.into();
    def["conditions"] = conditions.into();
    let file = dir.join("study.json");
    std::fs::write(&file, def.to_string()).unwrap();
    file
}

fn run(args: &[&str]) -> String {
    let r = sa(args);
    assert!(
        r.status.success(),
        "sa {args:?}: {}",
        String::from_utf8_lossy(&r.stderr)
    );
    String::from_utf8_lossy(&r.stdout).into_owned()
}

/// `sa rehearse` of `file` with `participants` into DIR/reh (and `extra` flags), then `sa
/// analyze` into DIR/out: what each printed, and the analysis folder.
fn rehearse_and_analyze(
    dir: &Path,
    file: &Path,
    participants: &str,
    extra: &[&str],
) -> (String, String, PathBuf) {
    let (reh, out) = (dir.join("reh"), dir.join("out"));
    let mut args = vec![
        "rehearse",
        file.to_str().unwrap(),
        "--participants",
        participants,
        "--out",
        reh.to_str().unwrap(),
    ];
    args.extend(extra);
    let rehearsed = run(&args);
    let report = run(&[
        "analyze",
        reh.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    (rehearsed, report, out)
}

/// The lines `analysis.R` / `analysis.py` print per term: (measure, term) -> (estimate, se).
fn terms(out: &str) -> Vec<(String, String, f64, f64)> {
    out.lines()
        .filter_map(|l| {
            let c: Vec<&str> = l.split('\t').collect();
            (c.len() == 6 && c[0] == "term").then(|| {
                (
                    c[2].to_string(),
                    c[3].to_string(),
                    c[4].parse().unwrap(),
                    c[5].parse().unwrap(),
                )
            })
        })
        .collect()
}

#[test]
fn every_condition_of_a_three_condition_study_is_compared_and_the_scripts_refit_it() {
    let dir = temp("design");
    let file = study_file(&dir, &["pilot", "pilot-copilot", "pilot-intervention"], 10);
    let (_, report, out) = rehearse_and_analyze(&dir, &file, "6", &["--seed", "4242"]);
    assert!(report.contains("## Every condition compared (pilot (the pilot alone); pilot-copilot (equation3 at alpha 0.6); pilot-intervention (intervention))"), "{report}");
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    let a = &json[0];
    let anova = a["anova_k"].as_array().unwrap();
    assert_eq!(anova.len(), 2, "{a:#}");
    for m in anova {
        assert_eq!(
            (m["df1"].as_f64(), m["df2"].as_f64()),
            (Some(2.0), Some(10.0))
        );
        for key in ["F", "p", "epsilon_gg", "p_gg", "np2"] {
            assert!(m[key].is_f64(), "{key} in {m}");
        }
    }
    let contrasts = a["contrasts"].as_array().unwrap();
    for measure in ["success", "crash"] {
        let mine: Vec<_> = contrasts
            .iter()
            .filter(|c| c["measure"] == measure)
            .collect();
        assert_eq!(mine.len(), 3, "{measure}: {contrasts:?}");
        for c in mine {
            assert!(c["p_holm"].as_f64() >= c["p"].as_f64());
        }
    }
    // A model per measure, or the reason there is none, and the data it was fit to.
    let models = a["glmm_models"].as_array().unwrap();
    assert_eq!(models.len(), 2);
    let glmm = a["glmm"].as_array().unwrap();
    for m in models {
        if m["not_fit"].is_null() {
            assert!(
                glmm.iter()
                    .any(|t| t["measure"] == m["measure"] && t["term"] == "position")
            );
        }
    }
    let csv = std::fs::read_to_string(out.join("model.csv")).unwrap();
    assert_eq!(
        csv.lines().count(),
        1 + 6 * 3 * 10,
        "one row per counted test episode"
    );
    assert_eq!(
        a["orders_even"], true,
        "six participants fill the six orders once"
    );

    if let Some(py) = python() {
        let r = Command::new(&py)
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/check_design_stats.py"))
            .arg(out.join("analysis.json"))
            .output()
            .unwrap();
        assert!(
            r.status.success(),
            "{}{}",
            String::from_utf8_lossy(&r.stdout),
            String::from_utf8_lossy(&r.stderr)
        );
        let r = Command::new(&py)
            .arg(out.join("analysis.py"))
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let gee = terms(&String::from_utf8_lossy(&r.stdout));
        let fitted = models.iter().filter(|m| m["not_fit"].is_null()).count();
        let measures: std::collections::BTreeSet<_> = gee.iter().map(|t| t.0.clone()).collect();
        assert_eq!(measures.len(), fitted, "{gee:?}");
    }
    if rscript() {
        let r = Command::new("Rscript")
            .arg(out.join("analysis.R"))
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let stdout = String::from_utf8_lossy(&r.stdout);
        let lme4 = terms(&stdout);
        // The condition's likelihood-ratio test, as lme4's anova() of the two models.
        let lrts: Vec<(String, f64)> = stdout
            .lines()
            .filter_map(|l| {
                let c: Vec<&str> = l.split('\t').collect();
                (c.len() == 5 && c[0] == "lrt").then(|| (c[2].to_string(), c[3].parse().unwrap()))
            })
            .collect();
        assert_eq!(lrts.len(), 2, "{stdout}");
        for (measure, chi2) in lrts {
            let m = models
                .iter()
                .find(|m| m["measure"] == measure.as_str())
                .unwrap();
            let ours = m["condition_lrt"][0].as_f64().unwrap();
            assert!(
                (ours - chi2).abs() < 1e-3 * chi2.max(1.0),
                "{measure}: sa {ours}, lme4 {chi2}"
            );
        }
        assert_eq!(lme4.len(), glmm.len(), "{lme4:?} vs {glmm:?}");
        for (measure, term, est, se) in lme4 {
            let ours = glmm
                .iter()
                .find(|t| t["measure"] == measure.as_str() && t["term"] == term.as_str())
                .unwrap_or_else(|| panic!("{measure} {term} not in analysis.json"));
            let (e, s) = (
                ours["estimate"].as_f64().unwrap(),
                ours["se"].as_f64().unwrap(),
            );
            assert!(
                (e - est).abs() < 1e-3 && (s - se).abs() < 1e-3,
                "{measure} {term}: sa {e} ± {s}, lme4 {est} ± {se}"
            );
        }
    }
}

#[test]
fn a_study_of_one_condition_gets_its_rates_and_says_why_there_is_no_test() {
    let dir = temp("design-one");
    let file = study_file(&dir, &["pilot"], 2);
    let (_, report, out) = rehearse_and_analyze(&dir, &file, "2", &[]);
    assert!(
        report.contains(
            "No test: the study has one condition the participants fly (pilot (the pilot alone))"
        ),
        "{report}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("analysis.json")).unwrap()).unwrap();
    assert_eq!(json[0]["anova_k"], serde_json::json!([]));
    assert_eq!(json[0]["rates"].as_array().unwrap().len(), 2);
    assert!(!report.contains("F(2"), "{report}");
}

#[test]
fn an_episodes_csv_edited_by_hand_is_not_read_as_a_session() {
    let dir = temp("design-csv");
    let file = study_file(&dir, &["pilot", "pilot-copilot"], 2);
    let (_, _, out) = rehearse_and_analyze(&dir, &file, "2", &[]);
    let csv = out.join("episodes.csv");
    let edited = std::fs::read_to_string(&csv)
        .unwrap()
        .replace(",0,1,", ",1,0,");
    std::fs::write(&csv, edited).unwrap();
    let again = dir.join("again");
    // Named as an input: refused with the file's name, nothing written.
    let r = sa(&[
        "analyze",
        csv.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("episodes.csv is not a study export"), "{err}");
    assert!(!again.exists());
    // In a folder of inputs, the analysis's own files are not sessions either.
    let r = sa(&[
        "analyze",
        out.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("analysis.json is not a study export"));
    assert!(!again.exists());
}

#[test]
fn rehearsal_power_covers_every_condition_and_the_mixed_model() {
    let dir = temp("design-power");
    let file = study_file(&dir, &["pilot", "pilot-copilot", "pilot-intervention"], 4);
    let (text, _, _) = rehearse_and_analyze(
        &dir,
        &file,
        "2",
        &[
            "--power",
            "--power-pool",
            "6",
            "--power-draws",
            "40",
            "--power-glmm-draws",
            "8",
        ],
    );
    assert!(text.contains("RM-ANOVA over the 3 conditions"), "{text}");
    assert!(
        text.contains("40 groups per size (8 for the mixed model)"),
        "{text}"
    );
    for n in [4, 8, 12, 24] {
        let row = text
            .lines()
            .find(|l| l.starts_with(&format!("| {n} |")))
            .unwrap_or_else(|| panic!("no row for {n}: {text}"));
        let cells: Vec<f64> = row
            .split('|')
            .skip(2)
            .filter_map(|c| c.trim().parse().ok())
            .collect();
        assert_eq!(cells.len(), 7, "{row}");
        assert!(cells.iter().all(|v| (0.0..=1.0).contains(v)), "{row}");
    }
}
