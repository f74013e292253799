//! The study's native side: sessions recorded the way the page records them (the game's
//! step log, the plan's seeds), the analysis of several participants, the reference
//! receiver, and every refused input.
#![cfg(not(target_arch = "wasm32"))]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use shared_autonomy::game::{Game, Keys, shipped_copilot};
use shared_autonomy::sim::make_env_limited;
use shared_autonomy::study::analysis;
use shared_autonomy::study::record::{Answers, EpisodeLog, Platform};
use shared_autonomy::study::{Plan, Session, Stage, StudyDef};

fn study(practice: u32, episodes: u32) -> StudyDef {
    let mut d =
        StudyDef::parse(include_str!("../assets/studies/lander-paper.json")).expect("shipped");
    d.practice_episodes = practice;
    d.episodes_per_condition = episodes;
    d.max_episode_steps = Some(80);
    d
}

/// A participant flying with a fixed key pattern; the session is built exactly as the page
/// builds it, stage by stage.
fn participant(def: &StudyDef, id: &str, thrust_every: u32) -> Session {
    let n = shared_autonomy::study::plan::participant_number(id, None);
    let mut s = Session::new(
        def.clone(),
        id.into(),
        n,
        Platform::default(),
        "2026-12-13T10:00:00Z".into(),
    );
    let plan = Plan::new(def, n);
    s.consented_at = Some("t".into());
    s.instructed_at = Some("t".into());
    let mut copilot = Some(shipped_copilot(def.scene));
    loop {
        match s.stage(&plan, true) {
            Stage::Block { block, episode } => {
                let b = plan.blocks[block].clone();
                let env = make_env_limited(def.scene, def.max_episode_steps);
                let mut g = Game::with_env(
                    env,
                    b.condition.into(),
                    def.alpha,
                    copilot.take().unwrap(),
                    plan.block_seed(&b),
                )
                .unwrap();
                g.record_steps = true;
                g.restart_at(episode);
                for frame in 0u32.. {
                    let keys = Keys {
                        up: frame % thrust_every == 0,
                        ..Keys::default()
                    };
                    let r = g.frame(0.02, keys, 1_000);
                    if let Some(r) = r.finished {
                        // Train to the end before the next episode, as the page does.
                        while g.frame(0.0, Keys::default(), 1_000).updates > 0 {}
                        s.episodes.push(EpisodeLog::new(
                            def,
                            id,
                            &b,
                            episode,
                            &r,
                            std::mem::take(&mut g.steps),
                            0.0,
                            0.0,
                        ));
                        break;
                    }
                }
                copilot = Some(g.copilot);
            }
            Stage::Questionnaire { after_block } => s.answers.push(Answers {
                after_block,
                condition: after_block.map(|b| plan.blocks[b].condition),
                at: "t".into(),
                likert: [
                    ("helpful".to_string(), 5),
                    ("prefer_assisted".to_string(), 6),
                ]
                .into_iter()
                .collect(),
                text: Default::default(),
            }),
            Stage::Complete => break,
            other => panic!("unexpected stage {other:?}"),
        }
    }
    s.completed_at = Some("t".into());
    s
}

fn temp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sa-study-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sa(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_sa"))
        .args(args)
        .output()
        .expect("run sa")
}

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
        assert_eq!(s.episodes.len(), 1 + 3 * 3);
        assert_eq!(s.answers.len(), 2);
    }
    let a = &analysis::analyze(&sessions, 3)[0];
    assert_eq!(a.replayed, 4 * 9);
    assert!(a.replay_mismatches.is_empty(), "{:?}", a.replay_mismatches);
    assert_eq!(a.anova_participants, 4);
    assert_eq!(a.conditions.len(), 3);
    // The questionnaire answers are summarised per item.
    let helpful = a
        .questionnaire
        .iter()
        .find(|q| q.item == "helpful")
        .unwrap();
    assert_eq!((helpful.answers, helpful.mean), (4, 5.0));
    assert_eq!(a.paths.len(), 3 * 3);
    let report = shared_autonomy::study::report::report(std::slice::from_ref(a));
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
    let o = sa(&[
        "analyze",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("# lander (3 participants"), "{text}");
    for f in [
        "report.md",
        "analysis.json",
        "episodes.csv",
        "lander-rates.svg",
        "lander-trajectories.svg",
        "lander-action-changes.svg",
    ] {
        assert!(out.join(f).exists(), "{f} missing");
    }
    let csv = std::fs::read_to_string(out.join("episodes.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 3 * 6);
    // Against the shipped file, these shortened sessions are named with what differs.
    let (a, b, c) = (dir.join("A.json"), dir.join("B.json"), dir.join("C.json"));
    let o = sa(&[
        "analyze",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        c.to_str().unwrap(),
        "--out",
        temp("analyze-study").to_str().unwrap(),
        "--study",
        "assets/studies/lander-paper.json",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("run with other settings"), "{text}");
    assert!(text.contains("lander-paper/A: ") && text.contains("episodes_per_condition: 30 vs 2"));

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

struct Receiver {
    child: std::process::Child,
    addr: String,
}

impl Drop for Receiver {
    fn drop(&mut self) {
        let _ = self.child.kill();
    }
}

fn receiver(dir: &Path) -> Receiver {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sa"))
        .args(["receive", "--port", "0", "--dir", dir.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    let mut out = child.stdout.take().unwrap();
    let mut byte = [0u8; 1];
    while out.read(&mut byte).unwrap() == 1 && byte[0] != b'\n' {
        line.push(byte[0] as char);
    }
    let addr = line
        .split("http://")
        .nth(1)
        .and_then(|r| r.split('/').next())
        .unwrap_or_else(|| panic!("no address in '{line}'"))
        .to_string();
    Receiver { child, addr }
}

fn http(addr: &str, request: &str, body: &[u8]) -> String {
    let mut s = TcpStream::connect(addr).unwrap();
    s.write_all(request.as_bytes()).unwrap();
    s.write_all(body).unwrap();
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    resp
}

/// One upload; a connection the receiver closed unanswered is an error.
fn try_post(addr: &str, body: &[u8]) -> std::io::Result<String> {
    let mut s = TcpStream::connect(addr)?;
    write!(
        s,
        "POST /upload HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
        body.len()
    )?;
    s.write_all(body)?;
    let mut resp = String::new();
    s.read_to_string(&mut resp)?;
    Ok(resp)
}

fn post(addr: &str, body: &[u8]) -> String {
    http(
        addr,
        &format!(
            "POST /upload HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            body.len()
        ),
        body,
    )
}

fn stored(dir: &Path) -> usize {
    walk(dir)
}

fn walk(p: &Path) -> usize {
    std::fs::read_dir(p)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .map(|e| {
                    let p = e.path();
                    if p.is_dir() {
                        walk(&p)
                    } else {
                        usize::from(p.extension().is_some_and(|x| x == "json"))
                    }
                })
                .sum()
        })
        .unwrap_or(0)
}

#[test]
fn the_receiver_stores_valid_sessions_and_refuses_the_rest() {
    let dir = temp("receive");
    let r = receiver(&dir);
    let pre = http(
        &r.addr,
        "OPTIONS /upload HTTP/1.1\r\nHost: x\r\nOrigin: http://page\r\nAccess-Control-Request-Method: POST\r\n\r\n",
        b"",
    );
    assert!(pre.starts_with("HTTP/1.1 204"), "{pre}");
    assert!(pre.contains("Access-Control-Allow-Origin: *"));
    let session = participant(&study(0, 1), "R1", 3);
    let json = serde_json::to_string(&session).unwrap();
    let ok = post(&r.addr, json.as_bytes());
    assert!(ok.starts_with("HTTP/1.1 200"), "{ok}");
    // The same upload twice is kept twice, never overwritten.
    assert!(post(&r.addr, json.as_bytes()).starts_with("HTTP/1.1 200"));
    assert_eq!(stored(&dir), 2);
    for bad in [
        &json.as_bytes()[..json.len() / 2],
        b"{\"schema_version\": 9}",
        b"hello",
    ] {
        let resp = post(&r.addr, bad);
        assert!(resp.starts_with("HTTP/1.1 400"), "{resp}");
        assert!(resp.contains("\"ok\":false"));
    }
    assert_eq!(stored(&dir), 2, "a refused upload was stored");
    let files: Vec<PathBuf> = std::fs::read_dir(dir.join("lander-paper"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let back = Session::parse(&std::fs::read_to_string(&files[0]).unwrap()).unwrap();
    assert!(
        back == session,
        "the stored upload differs from the one sent"
    );
}

/// 200 concurrent uploads for one participant once left 160 files: stored names were handed
/// out twice. Each must get its own file.
#[test]
fn concurrent_uploads_of_one_participant_each_keep_their_file() {
    let dir = temp("receive-concurrent");
    let r = receiver(&dir);
    let json = serde_json::to_string(&participant(&study(0, 1), "C1", 3)).unwrap();
    let ok: usize = std::thread::scope(|scope| {
        let handles: Vec<_> = (0..200)
            .map(|_| {
                let (addr, json) = (&r.addr, &json);
                scope.spawn(move || {
                    // A busy receiver answers 503, or past its queues closes the connection;
                    // the page retries either way, and so does this.
                    for _ in 0..50 {
                        match try_post(addr, json.as_bytes()) {
                            Ok(resp) if resp.starts_with("HTTP/1.1 200") => return 1,
                            Ok(resp) => assert!(resp.starts_with("HTTP/1.1 503"), "{resp}"),
                            Err(_) => {}
                        }
                        std::thread::sleep(std::time::Duration::from_millis(50));
                    }
                    0
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).sum()
    });
    assert_eq!(ok, 200);
    assert_eq!(stored(&dir), 200);
    let leftovers = std::fs::read_dir(dir.join("lander-paper"))
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .path()
                .extension()
                .is_none_or(|x| x != "json")
        })
        .count();
    assert_eq!(leftovers, 0, "temporary files were left behind");
}

/// Requests the receiver must answer with a status rather than stall, crash or obey: long
/// headers, oversized bodies, short bodies, other paths, and `Expect: 100-continue`.
#[test]
fn the_receiver_answers_hostile_requests_with_a_status() {
    let dir = temp("receive-hostile");
    let r = receiver(&dir);
    let long = format!(
        "GET /health HTTP/1.1\r\nX-Long: {}\r\n\r\n",
        "a".repeat(20_000)
    );
    assert!(http(&r.addr, &long, b"").starts_with("HTTP/1.1 431"));
    let huge = "POST /upload HTTP/1.1\r\nContent-Length: 999999999999\r\n\r\n";
    assert!(http(&r.addr, huge, b"").starts_with("HTTP/1.1 413"));
    let short = "POST /upload HTTP/1.1\r\nContent-Length: 100\r\n\r\n";
    let mut s = TcpStream::connect(&r.addr).unwrap();
    s.write_all(short.as_bytes()).unwrap();
    s.write_all(b"{\"a\":").unwrap();
    s.shutdown(std::net::Shutdown::Write).unwrap();
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    assert!(resp.starts_with("HTTP/1.1 400"), "{resp}");
    let json = serde_json::to_string(&participant(&study(0, 1), "E1", 3)).unwrap();
    let elsewhere = format!(
        "POST /elsewhere HTTP/1.1\r\nContent-Length: {}\r\n\r\n",
        json.len()
    );
    assert!(http(&r.addr, &elsewhere, json.as_bytes()).starts_with("HTTP/1.1 404"));
    let expect = format!(
        "POST /upload HTTP/1.1\r\nExpect: 100-continue\r\nContent-Length: {}\r\n\r\n",
        json.len()
    );
    let resp = http(&r.addr, &expect, json.as_bytes());
    assert!(
        resp.starts_with("HTTP/1.1 100 Continue\r\n\r\nHTTP/1.1 200"),
        "{resp}"
    );
    assert_eq!(stored(&dir), 1);
    assert!(http(&r.addr, "GET /health HTTP/1.1\r\n\r\n", b"").starts_with("HTTP/1.1 200"));
}
