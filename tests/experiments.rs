//! The experiment commands at their quick size: every output file is written, the tables
//! have a row per pilot, records hold one line per episode, and a run is reproducible.
#![cfg(not(target_arch = "wasm32"))]

use std::path::Path;
use std::process::Command;

fn experiment(which: &str, scene: &str, out: &Path, extra: &[&str]) -> String {
    let mut args = vec![which, "--quick", "--scene", scene];
    args.extend_from_slice(extra);
    sa_experiment(out, &args)
}

/// `sa experiment ARGS --out OUT`, which must succeed; its standard output.
fn sa_experiment(out: &Path, args: &[&str]) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_sa"))
        .arg("experiment")
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run sa");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn lines(path: &Path) -> usize {
    std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .lines()
        .count()
}

#[test]
fn table1_quick_writes_records_table_summary_and_figures() {
    let out = tempdir("table1");
    let stdout = experiment("table1", "lander", &out, &[]);
    let dir = out.join("lander-table1");
    for pilot in ["none", "sensor", "laggy", "noisy", "optimal"] {
        assert!(stdout.contains(&format!("| {pilot} |")), "{stdout}");
    }
    // Quick size: 12 training episodes, 6 solo episodes, 2 seeds.
    assert_eq!(lines(&dir.join("runs/laggy-copilot-a0.80-seed1.jsonl")), 12);
    assert_eq!(lines(&dir.join("runs/optimal-solo-seed0.jsonl")), 6);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["seeds"], serde_json::json!([0, 1]));
    assert!(summary["wall_seconds"].as_f64().unwrap() > 0.0);
    for svg in ["figure2-reward.svg", "figure2-success.svg"] {
        let text = std::fs::read_to_string(dir.join(svg)).unwrap();
        assert!(text.starts_with("<svg") && text.contains("laggy"), "{svg}");
    }
    assert!(lines(&dir.join("curves.csv")) > 1);
}

#[test]
fn the_same_experiment_gives_the_same_records() {
    let (a, b) = (tempdir("repro-a"), tempdir("repro-b"));
    experiment("table2", "quadrotor", &a, &["--seeds", "1"]);
    experiment(
        "table2",
        "quadrotor",
        &b,
        &["--seeds", "1", "--threads", "1"],
    );
    let name = "quadrotor-table2/runs/laggy-copilot-a0.80-seed0-eval-noisy.jsonl";
    let read = |d: &Path| std::fs::read_to_string(d.join(name)).unwrap();
    assert_eq!(read(&a), read(&b));
    let table = std::fs::read_to_string(a.join("quadrotor-table2/table2.md")).unwrap();
    assert!(table.contains("| goal-signal |"), "{table}");
}

#[test]
fn alpha_sweep_quick_draws_its_figure() {
    let out = tempdir("sweep");
    experiment(
        "alpha-sweep",
        "quadrotor",
        &out,
        &["--alphas", "0,1", "--seeds", "1", "--pilots", "laggy,noisy"],
    );
    let dir = out.join("quadrotor-alpha-sweep");
    assert!(dir.join("alpha-sweep.svg").exists());
    assert!(lines(&dir.join("alpha-sweep.md")) >= 4);
}

#[test]
fn tables_under_the_authors_preset_give_both_tables_and_both_statistics() {
    let out = tempdir("authors");
    let stdout = experiment("tables", "lander", &out, &["--preset", "authors"]);
    let dir = out.join("lander-authors-tables");
    assert!(
        stdout.contains("### Table 1") && stdout.contains("### Table 2"),
        "{stdout}"
    );
    assert!(stdout.contains("best window"), "{stdout}");
    // Quick runs are counted in episodes even under the authors' preset.
    assert_eq!(
        lines(&dir.join("runs/authors-laggy-copilot-a0.80-seed1.jsonl")),
        12
    );
    assert_eq!(
        lines(&dir.join("runs/authors-laggy-copilot-a0.80-seed1-eval-noisy.jsonl")),
        6
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["preset"], "authors");
    let rows = summary["rows"]["table1"].as_array().unwrap();
    // A window of 6 (the quick tail) within the 12 training episodes.
    for r in rows.iter().filter(|r| !r["best_window"].is_null()) {
        let end = r["best_window"]["end"].as_u64().unwrap();
        assert!((6..=12).contains(&end), "{r}");
        assert_eq!(r["best_window"]["window"], 6);
    }
    assert!(rows.iter().any(|r| !r["best_window"].is_null()));
}

#[test]
fn a_run_counted_in_steps_resumes_and_a_truncated_one_is_rerun() {
    let out = tempdir("steps");
    let args = [
        "experiment",
        "table1",
        "--preset",
        "authors",
        "--seeds",
        "1",
        "--steps",
        "400",
        "--eval-episodes",
        "2",
    ];
    let run = || {
        let o = Command::new(env!("CARGO_BIN_EXE_sa"))
            .args(args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run();
    let file =
        out.join("lander-authors-table1/runs/authors-laggy-copilot-a0.80-400steps-seed0.jsonl");
    let full = std::fs::read_to_string(&file).unwrap();
    let steps: u64 = full
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["steps"]
                .as_u64()
                .unwrap()
        })
        .sum();
    assert!(steps >= 400, "{steps}");
    // Drop the last episode: the run no longer reaches its budget and is played again.
    let cut: String = full
        .lines()
        .take(full.lines().count() - 1)
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(&file, cut).unwrap();
    run();
    assert_eq!(std::fs::read_to_string(&file).unwrap(), full);
}

#[test]
fn bad_experiment_arguments_are_refused_before_anything_runs() {
    let out = tempdir("bad");
    for args in [
        vec!["experiment", "table1", "--alphas", "0,2"],
        vec!["experiment", "table1", "--seeds", "0"],
        vec!["experiment", "nonsense"],
        vec!["experiment", "table1", "--preset", "theirs"],
        vec!["experiment", "table1", "--steps", "0"],
        vec!["experiment", "decoders", "--scene", "quadrotor"],
        vec!["experiment", "decoders", "--pilots", "laggy,nobody"],
        vec!["experiment", "decoders", "--beta=-3"],
        vec!["experiment", "decoders", "--variants", "bayes,psychic"],
        vec!["experiment", "table1", "--alphas", "chosen"],
        vec!["experiment", "table1", "--shard", "2/2"],
        vec!["experiment", "table1", "--shard", "0/0"],
        vec!["experiment", "table1", "--shard", "1"],
        vec!["experiment", "alpha-sweep", "--sharing", "intervention"],
        vec!["experiment", "assistance", "--sharing", "equation3,bogus"],
        vec!["experiment", "table1", "--sharing", "equation3,cascade"],
        vec!["experiment", "alpha-sweep", "--sharing", "diffusion"],
        vec!["experiment", "assistance", "--sharing", "diffusion-1.5"],
        vec![
            "experiment",
            "assistance",
            "--sharing",
            "diffusion",
            "--gamma",
            "-0.1",
        ],
        vec![
            "experiment",
            "assistance",
            "--sharing",
            "equation3",
            "--gamma",
            "0.5",
        ],
    ] {
        let o = Command::new(env!("CARGO_BIN_EXE_sa"))
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        assert!(!out.join("lander-table1").exists(), "{args:?} wrote output");
        assert!(
            !out.join("lander-alpha-sweep").exists(),
            "{args:?} wrote output"
        );
        assert!(
            !out.join("lander-assistance").exists(),
            "{args:?} wrote output"
        );
        assert!(
            !out.join("quadrotor-decoders").exists(),
            "{args:?} wrote output"
        );
        assert!(
            !out.join("lander-decoders").exists(),
            "{args:?} wrote output"
        );
    }
}

#[test]
fn assistance_quick_compares_every_rule_for_every_pilot_with_intervention_rates() {
    let out = tempdir("assistance");
    let stdout = experiment("assistance", "lander", &out, &["--seeds", "1"]);
    let dir = out.join("lander-assistance");
    let md = std::fs::read_to_string(dir.join("assistance.md")).unwrap();
    assert!(stdout.contains(&md[..md.find('\n').unwrap()]));
    for rule in [
        "equation3",
        "cascade",
        "intervention",
        "intervention-goal-average",
    ] {
        assert!(md.lines().next().unwrap().contains(rule), "{rule}: {md}");
    }
    for pilot in ["none", "sensor", "laggy", "noisy", "optimal", "keyboard"] {
        assert!(md.contains(&format!("| {pilot} |")), "{pilot}: {md}");
    }
    assert!(md.contains("rate "), "intervention's rate: {md}");
    for f in [
        "assistance-success.svg",
        "assistance-crash.svg",
        "summary.json",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    std::fs::remove_dir_all(&out).ok();
}

/// The diffusion copilot at two levels and IDA, for a pilot with an alpha and one without
/// (the optimal pilot: the diffusion rules run for it, equation 3 would not), with the
/// gamma figures; `--gamma` sets the level of the rules named without one.
#[test]
fn assistance_runs_the_diffusion_rules_for_every_pilot_and_draws_gamma() {
    // Smaller than --quick (two seeds of 12 episodes): a diffusion tick is 25 network passes.
    let run = |out: &Path, extra: &[&str]| -> String {
        let mut args = vec!["assistance", "--seeds", "1", "--episodes", "2"];
        args.extend_from_slice(&["--eval-episodes", "2"]);
        args.extend_from_slice(extra);
        sa_experiment(out, &args)
    };
    let out = tempdir("assistance-diffusion");
    let stdout = run(
        &out,
        &[
            "--pilots",
            "laggy,optimal",
            "--sharing",
            "diffusion-0.3,diffusion,ida",
        ],
    );
    let dir = out.join("lander-assistance");
    let md = std::fs::read_to_string(dir.join("assistance.md")).unwrap();
    let header = md.lines().next().unwrap();
    for rule in ["diffusion-0.300", "diffusion", "ida"] {
        assert!(header.contains(&format!(" {rule} |")), "{rule}: {md}");
    }
    let optimal = md.lines().find(|l| l.starts_with("| optimal |")).unwrap();
    assert!(
        !optimal.contains(" - |"),
        "every rule ran for the optimal pilot: {optimal}"
    );
    assert!(optimal.contains("rate "), "{optimal}");
    for f in ["diffusion-gamma-success.svg", "diffusion-gamma-crash.svg"] {
        assert!(dir.join(f).exists(), "{f}");
    }
    assert!(stdout.contains("| laggy |"), "{stdout}");
    let again = tempdir("assistance-gamma");
    run(
        &again,
        &[
            "--pilots",
            "noisy",
            "--sharing",
            "diffusion",
            "--gamma",
            "0.7",
        ],
    );
    let md = std::fs::read_to_string(again.join("lander-assistance/assistance.md")).unwrap();
    assert!(
        md.lines().next().unwrap().contains(" diffusion-0.700 |"),
        "{md}"
    );
    std::fs::remove_dir_all(&out).ok();
    std::fs::remove_dir_all(&again).ok();
}

#[test]
fn decoders_quick_compares_the_four_copilots_against_alpha() {
    let out = tempdir("decoders");
    let stdout = experiment(
        "decoders",
        "lander",
        &out,
        &["--alphas", "0.3,0.8", "--pilots", "laggy", "--seeds", "1"],
    );
    let dir = out.join("lander-decoders");
    for row in [
        "laggy: raw action, from scratch",
        "laggy: Bayesian goal, from scratch",
        "laggy: Bayesian goal, warm start, fine-tuned",
        "laggy: Bayesian goal, warm start, not trained",
        "laggy: LSTM goal, from scratch",
        "laggy: LSTM goal, warm start, fine-tuned",
        "laggy: LSTM goal, warm start, not trained",
    ] {
        assert!(stdout.contains(&format!("| {row} |")), "{stdout}");
    }
    for run in [
        "laggy-copilot-a0.30-seed0",
        "laggy-copilot-a0.80-bayes3-seed0",
        "laggy-copilot-a0.30-bayes3-warm-seed0",
        "laggy-copilot-a0.80-bayes3-warm-frozen-seed0",
        "laggy-copilot-a0.30-lstm-warm-seed0",
    ] {
        assert_eq!(lines(&dir.join(format!("runs/{run}.jsonl"))), 12, "{run}");
    }
    let svg = std::fs::read_to_string(dir.join("decoders.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("warm start"));
    // Each copilot at its documented alpha, a row each.
    let chosen = tempdir("decoders-chosen");
    let stdout = experiment(
        "decoders",
        "lander",
        &chosen,
        &[
            "--alphas",
            "chosen",
            "--variants",
            "raw,bayes-warm,lstm-frozen",
            "--seeds",
            "1",
        ],
    );
    for row in [
        "| laggy: raw action, from scratch | 0.5 |",
        "| laggy: Bayesian goal, warm start, fine-tuned | 0.3 |",
        "| noisy: LSTM goal, warm start, not trained | 0.8 |",
    ] {
        assert!(stdout.contains(row), "{row} in {stdout}");
    }
}

#[test]
fn slices_add_up_to_the_whole_and_records_made_another_way_are_not_reused() {
    let out = tempdir("shards");
    let sa = |extra: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_sa"))
            .args(["experiment", "table1", "--quick", "--threads", "1", "--out"])
            .arg(&out)
            .args(extra)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        (
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (s0, _) = sa(&["--shard", "0/2"]);
    let (s1, _) = sa(&["--shard", "1/2"]);
    assert!(
        s0.contains("slice 0/2: 9 of 18 runs") && !s0.contains("| laggy |"),
        "{s0}"
    );
    assert!(s1.contains("slice 1/2: 9 of 18 runs"), "{s1}");
    let (table, log) = sa(&[]);
    assert!(log.contains("18 of 18 runs reused"), "{log}");
    assert!(table.contains("| laggy |"));
    // One record made by another version, one with no provenance at all (older code): both
    // run again, to the same records, and the reader says why.
    let runs = out.join("lander-table1/runs");
    let prov = runs.join("laggy-copilot-a0.80-seed0.provenance.json");
    let text = std::fs::read_to_string(&prov).unwrap();
    let mut p: serde_json::Value = serde_json::from_str(&text).unwrap();
    p["crate_version"] = "0.0.0".into();
    std::fs::write(&prov, p.to_string()).unwrap();
    std::fs::remove_file(runs.join("noisy-copilot-a0.50-seed1.provenance.json")).unwrap();
    let before = std::fs::read_to_string(runs.join("laggy-copilot-a0.80-seed0.jsonl")).unwrap();
    let (again, log) = sa(&[]);
    assert!(log.contains("16 of 18 runs reused"), "{log}");
    assert!(log.contains("made by version 0.0.0"), "{log}");
    assert!(log.contains("no provenance record"), "{log}");
    let no_wall = |t: &str| t.split("wall time").next().unwrap().to_string();
    assert_eq!(no_wall(&again), no_wall(&table));
    let after = std::fs::read_to_string(runs.join("laggy-copilot-a0.80-seed0.jsonl")).unwrap();
    assert_eq!(before, after);
    assert_eq!(std::fs::read_to_string(&prov).unwrap(), text);
}

fn tempdir(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("sa-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}
