//! The `sa` binary: bad arguments and malformed driver lines get clear messages, never a
//! panic; good ones do the work.
#![cfg(not(target_arch = "wasm32"))]

use std::io::Write;
use std::process::{Command, Stdio};

fn sa(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sa"))
        .args(args)
        .output()
        .expect("run sa")
}

fn stderr(o: &std::process::Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

#[test]
fn play_prints_one_line_per_episode_and_a_summary() {
    let o = sa(&["play", "--episodes", "3", "--seed", "7"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(out.lines().count(), 1 + 3 + 1, "{out}");
    assert!(out.contains("3 episodes, mean return"));
}

#[test]
fn play_json_is_reproducible_for_a_seed() {
    let args = [
        "play",
        "--policy",
        "random",
        "--episodes",
        "2",
        "--seed",
        "3",
        "--json",
    ];
    let (a, b) = (sa(&args), sa(&args));
    assert!(a.status.success());
    assert_eq!(a.stdout, b.stdout);
    for line in String::from_utf8_lossy(&a.stdout).lines() {
        let v: serde_json::Value = serde_json::from_str(line).unwrap();
        assert!(v["outcome"].is_string() && v["steps"].is_number());
    }
}

#[test]
fn bad_arguments_are_named_and_exit_2() {
    for (args, needle) in [
        (&["play", "--scene", "moon"][..], "unknown scene 'moon'"),
        (
            &["play", "--policy", "script"][..],
            "--policy script needs --script",
        ),
        (
            &["play", "--policy", "script", "--script", "1,x"][..],
            "'x' is not an action index",
        ),
        (
            &["play", "--policy", "script", "--script", "9"][..],
            "action 9 out of range 0..6",
        ),
        (
            &["play", "--scene", "quadrotor", "--gym"][..],
            "--gym applies to the lander only",
        ),
        (
            &["play", "--episodes", "many"][..],
            "invalid value 'many' for '--episodes",
        ),
        (&["fly"][..], "unrecognized subcommand 'fly'"),
    ] {
        let o = sa(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(e.contains(needle), "{args:?}: expected '{needle}' in: {e}");
        assert!(!e.contains("panicked"), "{args:?} panicked: {e}");
    }
}

#[test]
fn driver_answers_every_line_in_order_even_bad_ones() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sa"))
        .arg("drive")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let input = concat!(
        "{\"cmd\":\"make\",\"scene\":\"quadrotor\"}\n",
        "{\"cmd\":\"reset\",\"seed\":1}\n",
        "{oops\n",
        "\n",
        "{\"cmd\":\"step\",\"action\":17}\n",
        "{\"cmd\":\"step\",\"action\":18}\n",
        "{\"cmd\":\"step\",\"action\":4}\n",
    );
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let o = child.wait_with_output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let ok: Vec<bool> = lines.iter().map(|v| v["ok"] == true).collect();
    assert_eq!(ok, [true, true, false, true, false, true]);
    assert!(
        lines[2]["error"]
            .as_str()
            .unwrap()
            .contains("malformed request")
    );
    assert!(
        lines[4]["error"]
            .as_str()
            .unwrap()
            .contains("out of range 0..18")
    );
    assert_eq!(lines[5]["steps"], 2);
}

#[test]
fn saved_copilot_loads_back_and_a_corrupt_one_is_refused_by_name() {
    let dir = std::env::temp_dir().join(format!("sa-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let base = dir.join("copilot");
    let base_s = base.to_str().unwrap();
    let o = sa(&[
        "train-copilot",
        "--pilot",
        "sensor",
        "--episodes",
        "2",
        "--save",
        base_s,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let input = "--input=0,1,0,0,0,0,0,0,0,1,0,0,0,0";
    let o = sa(&["copilot-q", "--weights", base_s, input]);
    assert!(o.status.success(), "{}", stderr(&o));
    let q: Vec<f32> = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(q.len(), 6);

    let body = base.with_extension("safetensors");
    let bytes = std::fs::read(&body).unwrap();
    std::fs::write(&body, &bytes[..bytes.len() - 100]).unwrap();
    let o = sa(&["copilot-q", "--weights", base_s, input]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        stderr(&o).contains("not a readable safetensors file"),
        "{}",
        stderr(&o)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_copilot_runs_under_the_authors_preset_until_its_step_budget() {
    let o = sa(&[
        "train-copilot",
        "--preset",
        "authors",
        "--pilot",
        "laggy",
        "--alpha",
        "0.8",
        "--steps",
        "1500",
        "--json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let steps: u64 = String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| {
            serde_json::from_str::<serde_json::Value>(l).unwrap()["steps"]
                .as_u64()
                .unwrap()
        })
        .collect::<Vec<_>>()
        .iter()
        .sum();
    assert!(steps >= 1500, "{steps}");
    let bad = sa(&["train-copilot", "--preset", "theirs"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown preset"));
}

#[test]
fn train_copilot_takes_a_bayes_decoder_and_a_warm_start_and_refuses_what_cannot_be_decoded() {
    let dir = std::env::temp_dir().join(format!("sa-cli-bayes-{}", std::process::id()));
    let path = dir.join("warm");
    let o = sa(&[
        "train-copilot",
        "--decoder",
        "bayes",
        "--warm-start",
        "--pilot",
        "laggy",
        "--alpha",
        "0.3",
        "--episodes",
        "3",
        "--json",
        "--save",
        path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 3);
    let meta = std::fs::read_to_string(path.with_extension("json")).unwrap();
    assert!(meta.contains("\"decoded\""), "{meta}");
    for (args, says) in [
        (
            &[
                "train-copilot",
                "--scene",
                "quadrotor",
                "--pilot",
                "laggy",
                "--decoder",
                "bayes",
            ][..],
            "needs a fixed set",
        ),
        (
            &["train-copilot", "--warm-start", "--episodes", "1"][..],
            "warm start needs a decoded goal",
        ),
        (
            &["train-copilot", "--decoder", "gru"][..],
            "unknown decoder",
        ),
        (
            &[
                "train-copilot",
                "--decoder",
                "bayes",
                "--beta=-1",
                "--episodes",
                "1",
            ][..],
            "beta must be",
        ),
    ] {
        let bad = sa(args);
        assert!(!bad.status.success(), "{args:?}");
        assert!(stderr(&bad).contains(says), "{args:?}: {}", stderr(&bad));
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_copilot_runs_a_recurrent_copilot_and_refuses_what_it_cannot_do() {
    let o = sa(&[
        "train-copilot",
        "--pilot",
        "laggy",
        "--alpha",
        "0.4",
        "--episodes",
        "12",
        "--recurrent-window",
        "4",
        "--recurrent-stride",
        "2",
        "--recurrent-hidden",
        "8",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).lines().count(), 12);
    for (args, says) in [
        (
            &["--recurrent-window", "0"][..],
            "--recurrent-window must be in",
        ),
        (
            &["--recurrent-window", "4", "--recurrent-hidden", "0"],
            "--recurrent-hidden must be in",
        ),
        (&["--recurrent-stride", "2"], "--recurrent-window"),
    ] {
        let mut all = vec!["train-copilot", "--pilot", "laggy", "--episodes", "1"];
        all.extend_from_slice(args);
        let o = sa(&all);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
}

/// `--save` once refused a recurrent copilot and `--warm-start` refused to start one: both
/// work now, and the saved file answers `copilot-q` with its encoder.
#[test]
fn a_recurrent_copilot_saves_and_warm_starts() {
    let dir = std::env::temp_dir().join(format!("sa-cli-recurrent-{}", std::process::id()));
    let path = dir.join("rec");
    let o = sa(&[
        "train-copilot",
        "--pilot",
        "laggy",
        "--episodes",
        "2",
        "--recurrent-window",
        "4",
        "--recurrent-hidden",
        "8",
        "--save",
        path.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json = std::fs::read_to_string(path.with_extension("json")).unwrap();
    assert!(json.contains("\"recurrent\""), "{json}");
    let o = sa(&[
        "train-copilot",
        "--pilot",
        "laggy",
        "--episodes",
        "1",
        "--recurrent-window",
        "4",
        "--decoder",
        "bayes",
        "--warm-start",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn train_copilot_shares_by_intervention_and_refuses_an_alpha_with_it() {
    let o = sa(&[
        "train-copilot",
        "--pilot",
        "noisy",
        "--sharing",
        "intervention-goal-average",
        "--no-train",
        "--episodes",
        "3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.contains("judged by the shipped optimal pilot") && out.contains("intervention rate"),
        "{out}"
    );
    for (args, says) in [
        (
            &["--sharing", "intervention", "--alpha", "0.5"][..],
            "intervention takes no alpha",
        ),
        (&["--sharing", "bogus"][..], "unknown sharing rule 'bogus'"),
    ] {
        let mut all = vec!["train-copilot", "--episodes", "1"];
        all.extend_from_slice(args);
        let o = sa(&all);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
}

/// `sa train-diffusion` reproduces its model from its settings (the same bytes twice), the
/// file names its provenance, a copilot shares control with the shipped one through
/// `train-copilot --sharing diffusion --gamma`, and bad settings are refused before anything
/// is written.
#[test]
fn train_diffusion_reproduces_its_model_and_train_copilot_shares_through_it() {
    let dir = std::env::temp_dir().join(format!("sa-cli-diffusion-{}", std::process::id()));
    let small = [
        "train-diffusion",
        "--episodes",
        "3",
        "--updates",
        "40",
        "--batch",
        "16",
        "--hidden",
        "16",
        "--steps",
        "10",
    ];
    let mut bodies = Vec::new();
    for name in ["a", "b"] {
        let path = dir.join(name);
        let mut args = small.to_vec();
        args.extend(["--save", path.to_str().unwrap()]);
        let o = sa(&args);
        assert!(o.status.success(), "{}", stderr(&o));
        bodies.push(std::fs::read(path.with_extension("safetensors")).unwrap());
        let json = std::fs::read_to_string(path.with_extension("json")).unwrap();
        assert!(
            json.contains("sa train-diffusion --scene lander --preset paper --episodes 3"),
            "{json}"
        );
        assert!(json.contains("\"landed\""), "{json}");
    }
    assert!(
        bodies[0] == bodies[1],
        "the same settings gave another model"
    );
    for (args, says) in [
        (&["--hidden", "0"][..], "--hidden"),
        (&["--hidden", "a,b"][..], "--hidden"),
        (&["--steps", "0"][..], "--steps"),
        (&["--lr=-1"][..], "--lr"),
        (&["--updates", "0"][..], "--updates"),
    ] {
        let path = dir.join("refused");
        let mut all = small.to_vec();
        all.extend_from_slice(args);
        all.extend(["--save", path.to_str().unwrap()]);
        let o = sa(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?} was accepted");
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
        assert!(
            !path.with_extension("safetensors").exists(),
            "{args:?} wrote a file"
        );
    }
    let o = sa(&[
        "train-copilot",
        "--pilot",
        "laggy",
        "--episodes",
        "2",
        "--sharing",
        "diffusion",
        "--gamma",
        "0.3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.lines().count() >= 2, "{out}");
    assert!(out.contains("\"overrides\""), "{out}");
    for (args, says) in [
        (
            &["--sharing", "diffusion", "--alpha", "0.5"][..],
            "no alpha",
        ),
        (&["--sharing", "equation3", "--gamma", "0.5"][..], "gamma"),
        (
            &["--sharing", "ida", "--gamma", "2"][..],
            "gamma must be in [0, 1]",
        ),
    ] {
        let mut all = vec!["train-copilot", "--pilot", "laggy", "--episodes", "1"];
        all.extend_from_slice(args);
        let o = sa(&all);
        assert_eq!(o.status.code(), Some(2), "{args:?} was accepted");
        assert!(stderr(&o).contains(says), "{args:?}: {}", stderr(&o));
    }
    std::fs::remove_dir_all(&dir).ok();
}
