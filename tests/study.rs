//! The study's native side: sessions recorded the way the page records them (the game's
//! step log, the plan's seeds), the analysis of several participants, and every refused
//! input. The receiver has its own tests (tests/receiver.rs).
#![cfg(not(target_arch = "wasm32"))]

use sa_study::Session;
use sa_study::analysis;

mod support;
use support::{participant, sa, study, temp};

#[test]
fn recorded_sessions_replay_and_the_analysis_pairs_participants() {
    let def = study(1, 3);
    let sessions: Vec<Session> = [("P0", 2), ("P1", 3), ("P2", 5), ("P3", 7)]
        .iter()
        .map(|(id, k)| participant(&def, id, *k))
        .collect();
    for s in &sessions {
        // What the page exports parses back identically.
        let json = serde_json::to_string(s).unwrap();
        assert!(
            &Session::parse(&json).unwrap() == s,
            "a session changed through JSON"
        );
        // The authors' protocol: practice, then the solo and the assisted block.
        assert_eq!(s.episodes.len(), 1 + 2 * 3);
        assert_eq!(s.answers.len(), 2);
    }
    let a = &analysis::analyze(&sessions, 3)[0];
    assert_eq!(a.replayed, 4 * 6);
    assert!(a.replay_mismatches.is_empty(), "{:?}", a.replay_mismatches);
    assert_eq!(a.anova_participants, 4);
    assert_eq!(a.conditions.len(), 2);
    // The questionnaire answers are summarised per item.
    let helpful = a
        .questionnaire
        .iter()
        .find(|q| q.item == "helpful")
        .unwrap();
    assert_eq!((helpful.answers, helpful.mean), (4, 5.0));
    assert_eq!(a.paths.len(), 2 * 3);
    let report = sa_study::report::report(std::slice::from_ref(a));
    assert!(report.contains("Repeated-measures ANOVA"));
    assert!(report.contains("0 did not reproduce"));
}

/// serde_json's default float parser is not correctly rounded: a recorded return of
/// -193.91688752174377 came back as ...75 before the `float_roundtrip` feature was enabled.
#[test]
fn recorded_returns_survive_json_bit_for_bit() {
    for x in [
        -193.916_887_521_743_77_f64,
        0.1 + 0.2,
        1.0 / 3.0,
        -1e-300,
        123_456.789_012_345_67,
    ] {
        let back: f64 = serde_json::from_str(&serde_json::to_string(&x).unwrap()).unwrap();
        assert_eq!(back.to_bits(), x.to_bits(), "{x}");
    }
}

#[test]
fn analyze_writes_the_report_and_figures_and_refuses_a_truncated_file() {
    let def = study(0, 2);
    let dir = temp("analyze");
    for (id, k) in [("A", 2), ("B", 4), ("C", 6)] {
        let s = participant(&def, id, k);
        std::fs::write(
            dir.join(format!("{id}.json")),
            serde_json::to_string(&s).unwrap(),
        )
        .unwrap();
    }
    let out = dir.join("out");
    let text = support::analyze(&[&dir], &out, &[]);
    assert!(text.contains("# lander (3 participants"), "{text}");
    for f in [
        "report.md",
        "analysis.json",
        "episodes.csv",
        "lander-rates.svg",
        "lander-trajectories.svg",
        "lander-action-changes.svg",
        "lander-participants.svg",
        "lander-action-change-histogram.svg",
        "lander-input-frequency.svg",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("## Power") && report.contains("for 80% power"),
        "{report}"
    );
    let csv = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 4);
    // Against the shipped file, these shortened sessions are named with what differs.
    let (a, b, c) = (dir.join("A.json"), dir.join("B.json"), dir.join("C.json"));
    let text = support::analyze(
        &[&a, &b, &c],
        &temp("analyze-study"),
        &["--study", "assets/studies/lander-paper.json"],
    );
    assert!(text.contains("run with other settings"), "{text}");
    // Markdown-escaped, as every id and value from an upload is in the report.
    assert!(
        text.contains("lander-paper/A: ") && text.contains("episodes\\_per\\_condition: 30 vs 2"),
        "{text}"
    );

    // A cut-short file: a clear message naming it, and nothing written.
    let full = std::fs::read_to_string(dir.join("A.json")).unwrap();
    std::fs::write(dir.join("D.json"), &full[..full.len() / 3]).unwrap();
    let out2 = dir.join("out2");
    let o = sa(&[
        "analyze",
        dir.to_str().unwrap(),
        "--out",
        out2.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("D.json") && err.contains("cut short"), "{err}");
    assert!(!out2.exists(), "a refused analysis wrote output");
}

#[test]
fn check_study_prints_orders_and_refuses_bad_parameters() {
    // The shipped study is locked: a link names its participant, nothing else.
    let shipped = "assets/studies/lander-paper.json";
    let o = sa(&["check-study", shipped, "--params", "participant=P4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("participant 'P4' is number 4"), "{text}");
    let o = sa(&[
        "check-study",
        shipped,
        "--params",
        "episodes=2&participant=P4",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("url_overrides"));
    // A study that opens fields to links takes them, and still checks their values.
    let mut open: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(shipped).unwrap()).unwrap();
    open["url_overrides"] = serde_json::json!(["episodes", "alpha"]);
    let file = temp("check-study").join("open.json");
    std::fs::write(&file, open.to_string()).unwrap();
    let file = file.to_str().unwrap();
    let o = sa(&["check-study", file, "--params", "episodes=2&participant=P4"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stdout).contains("2 per condition"));
    let o = sa(&["check-study", file, "--params", "alpha=7"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("alpha"));
}

/// With the order copilot -> assisted -> alone, the assisted block once started from a
/// copilot the watch block had changed by 30,000 updates. By default the copilot learns only
/// with the participant in the loop: recorded as learned in the assisted block, and its
/// update count stands still through the watch block whatever the order.
#[test]
fn a_watch_block_never_changes_the_copilot() {
    use sa_study::Condition;
    // Enough episodes (of 80 steps) for the learner to start (1,000 transitions), in a
    // study with a watch block.
    let mut def = study(0, 15);
    def.conditions = Condition::ALL.to_vec();
    let mut watched_first = 0;
    for id in ["W0", "W1", "W3", "W4"] {
        let s = participant(&def, id, 2);
        let updates = |c: Condition| -> Vec<u64> {
            s.episodes
                .iter()
                .filter(|e| e.condition == c)
                .map(|e| {
                    e.copilot_updates
                        .expect("an assisted episode records the count")
                })
                .collect()
        };
        for e in &s.episodes {
            assert_eq!(e.learned, e.condition == Condition::PilotCopilot, "{id}");
        }
        let watch = updates(Condition::Copilot);
        assert!(watch.windows(2).all(|w| w[0] == w[1]), "{id}: {watch:?}");
        let assisted = updates(Condition::PilotCopilot);
        assert!(
            assisted.windows(2).all(|w| w[0] <= w[1]),
            "{id}: {assisted:?}"
        );
        assert!(
            assisted.last() > assisted.first(),
            "{id}: the assisted block never trained"
        );
        let first = s
            .episodes
            .iter()
            .position(|e| e.condition == Condition::PilotCopilot);
        let watch_first = s
            .episodes
            .iter()
            .position(|e| e.condition == Condition::Copilot);
        if watch_first < first {
            // Watched first: the assisted block starts from the copilot as shipped.
            assert_eq!(assisted[0], watch[0], "{id}");
            watched_first += 1;
        }
    }
    assert!(
        watched_first > 0,
        "no participant watched before flying assisted"
    );
}

/// `sa rehearse`: simulated participants through the page's protocol, written as sessions
/// the analysis reads; bad input (an unknown model parameter, no participants, an unreadable
/// study file, an output that already holds a rehearsal) is refused by name, writing nothing.
#[test]
fn rehearse_writes_sessions_the_analysis_reads_and_refuses_bad_input() {
    let dir = temp("rehearse");
    let mut def: serde_json::Value =
        serde_json::from_str(include_str!("../assets/studies/lander-paper.json")).unwrap();
    def["practice_episodes"] = 1.into();
    def["episodes_per_condition"] = 2.into();
    def["max_episode_steps"] = 150.into();
    let file = dir.join("short.json");
    std::fs::write(&file, def.to_string()).unwrap();
    let out = dir.join("out");
    let (f, o) = (file.to_str().unwrap(), out.to_str().unwrap());
    for (args, says) in [
        (
            vec!["--pilot", "keyboard:reaction=200"],
            "unknown keyboard parameter 'reaction'",
        ),
        (vec!["--pilot", "laggy:x=1"], "takes no parameters"),
        (vec!["--pilot", "clumsy"], "unknown pilot 'clumsy'"),
        (
            vec!["--participants", "0"],
            "--participants must be at least 1",
        ),
    ] {
        let mut a = vec!["rehearse", f, "--out", o];
        a.extend(args);
        let r = sa(&a);
        assert_eq!(r.status.code(), Some(2), "{a:?}");
        assert!(
            String::from_utf8_lossy(&r.stderr).contains(says),
            "{a:?}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        assert!(!out.exists(), "{a:?} wrote something");
    }
    let missing = dir.join("nope.json");
    let r = sa(&["rehearse", missing.to_str().unwrap(), "--out", o]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("nope.json"));
    std::fs::write(dir.join("bad.json"), "{\"id\": 1}").unwrap();
    let r = sa(&[
        "rehearse",
        dir.join("bad.json").to_str().unwrap(),
        "--out",
        o,
    ]);
    assert_eq!(r.status.code(), Some(2));
    assert!(!out.exists());

    let r = sa(&["rehearse", f, "--participants", "2", "--out", o]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let text = String::from_utf8_lossy(&r.stdout);
    assert!(
        text.contains("2 simulated participants") && text.contains("RM-ANOVA"),
        "{text}"
    );
    let written: Vec<_> = std::fs::read_dir(out.join("lander-paper"))
        .unwrap()
        .collect();
    assert_eq!(written.len(), 2);
    let s = Session::parse(&std::fs::read_to_string(out.join("lander-paper/R000.json")).unwrap())
        .unwrap();
    assert!(s.rehearsal.as_deref().unwrap().starts_with("keyboard"));
    assert_eq!(s.episodes.len(), 5);
    // Its recorded keys replay to the same records, and the analysis reads it.
    let r = sa(&[
        "rehearse",
        "--replay",
        out.join("lander-paper/R000.json").to_str().unwrap(),
    ]);
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("replay bit for bit"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
    let r = sa(&["analyze", o, "--out", dir.join("report").to_str().unwrap()]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(String::from_utf8_lossy(&r.stderr).contains("rehearsed sessions"));
    // A second rehearsal into the same folder would overwrite the first: refused.
    let r = sa(&["rehearse", f, "--participants", "2", "--out", o]);
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("already holds a rehearsal"));
}

/// The bot of the open-internet issue: one session flown by the simulator, its copies
/// under other ids, no browser described and the simulator's steady clock. `sa analyze`
/// counted all five as participants (RM-ANOVA F(1, 5) = 45, p = 0.001).
#[test]
fn a_bot_and_its_copies_are_left_out_named_and_marked_for_review() {
    let def = study(0, 2);
    let dir = temp("screen");
    // A person's session: their browser described, their page clock moving in frames.
    let mut person = participant(&def, "H1", 3);
    person.platform.prolific_pid = Some("60aa".into());
    person.environment = Some(sa_study::record::Environment {
        user_agent: "Mozilla/5.0 (Macintosh) AppleWebKit/605.1.15 Safari/605.1.15".into(),
        window_width: 1440,
        window_height: 900,
        device_pixel_ratio: 2.0,
        refresh_hz: 60.0,
        backend: "WebGL2".into(),
        fullscreen: false,
    });
    for (k, e) in person.episodes.iter_mut().enumerate() {
        let n = e.trajectory.len();
        e.trajectory.t_ms = (0..n)
            .map(|i| ((i as f64 + 1.0) * 1.2).ceil() * 16.667 + ((i * 7 + k) % 5) as f64 * 0.1)
            .collect();
    }
    let bot = participant(&def, "X1", 5);
    let mut all = vec![person, bot.clone()];
    for id in ["X2", "X3", "X4"] {
        let mut copy = bot.clone();
        copy.participant = id.into();
        copy.session_id = Session::id_for(&copy.study.id, id);
        copy.token = Some(support::token_for(id));
        copy.platform.prolific_pid = Some(format!("60{id}"));
        all.push(copy);
    }
    for s in &all {
        let path = dir.join(format!("{}.json", s.participant));
        std::fs::write(path, serde_json::to_string(s).unwrap()).unwrap();
    }
    let out = temp("screen-out");
    let o = sa(&[
        "analyze",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("# lander (1 participant;"), "{report}");
    assert!(
        report.contains("4 sessions show signs of a program; they are left out"),
        "{report}"
    );
    for needle in [
        "identical, tick for tick, to session lander-paper/X1",
        "describes no browser",
    ] {
        assert!(report.contains(needle), "'{needle}' not in:\n{report}");
    }
    assert!(!report.contains("lander-paper/H1: "), "{report}");
    let table = std::fs::read_to_string(out.join("approvals.csv")).unwrap();
    let row = |pid: &str| {
        table
            .lines()
            .find(|l| l.starts_with(pid))
            .unwrap_or_else(|| panic!("no row for {pid} in\n{table}"))
            .to_string()
    };
    assert!(row("60aa,H1,").contains(",yes,yes,no,approve,"), "{table}");
    assert!(row(",X1,").contains(",review,"), "{table}");
    assert!(row("60X3,X3,").contains(",yes,yes,yes,review,"), "{table}");
    // Counted when asked, and still named.
    let text = support::analyze(&[&dir], &temp("screen-out2"), &[]);
    assert!(text.contains("# lander (5 participants"), "{text}");
    assert!(text.contains("they are analysed with the rest"), "{text}");
}

/// The shipped diffusion study rehearses through the page's protocol: its assisted episodes
/// record the diffusion rule and the copilot's overrides, and they replay bit for bit.
#[test]
fn the_diffusion_study_rehearses_and_replays() {
    let dir = temp("rehearse-diffusion");
    let mut def: serde_json::Value =
        serde_json::from_str(include_str!("../assets/studies/lander-diffusion.json")).unwrap();
    def["practice_episodes"] = 1.into();
    def["episodes_per_condition"] = 2.into();
    def["max_episode_steps"] = 200.into();
    let file = dir.join("short.json");
    std::fs::write(&file, def.to_string()).unwrap();
    let out = dir.join("out");
    let r = sa(&[
        "rehearse",
        file.to_str().unwrap(),
        "--participants",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let path = out.join("lander-diffusion/R000.json");
    let s = Session::parse(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let assisted: Vec<_> = s
        .episodes
        .iter()
        .filter(|e| e.condition == sa_study::Condition::PilotCopilot)
        .collect();
    assert_eq!(assisted.len(), 2);
    assert!(
        assisted
            .iter()
            .all(|e| e.sharing.map(|r| r.name()).as_deref() == Some("diffusion"))
    );
    assert!(
        assisted.iter().any(|e| e.overrides > 0),
        "the copilot never acted"
    );
    let r = sa(&["rehearse", "--replay", path.to_str().unwrap()]);
    assert!(
        String::from_utf8_lossy(&r.stdout).contains("replay bit for bit"),
        "{}",
        String::from_utf8_lossy(&r.stderr)
    );
}
