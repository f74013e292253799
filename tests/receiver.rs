//! The study receiver (`sa receive`) under faults: concurrent uploads, slow and hostile
//! connections under a descriptor limit, huge bodies, path tricks in every id, a kill
//! mid-upload, pieces of a session sent as the study goes, and balanced assignment.
//! Each test runs its own receiver process on a free port.
#![cfg(not(target_arch = "wasm32"))]

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use shared_autonomy::study::Session;

mod support;
use support::{participant, sa, study, temp};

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
    receiver_with(dir, &[], None)
}

/// A receiver with extra flags, optionally under a descriptor limit (`ulimit -n`).
fn receiver_with(dir: &Path, flags: &[&str], max_files: Option<u32>) -> Receiver {
    let mut args = vec!["receive", "--port", "0", "--dir", dir.to_str().unwrap()];
    args.extend_from_slice(flags);
    let mut cmd = match max_files {
        None => {
            let mut c = Command::new(env!("CARGO_BIN_EXE_sa"));
            c.args(&args);
            c
        }
        Some(n) => {
            let mut c = Command::new("sh");
            c.arg("-c")
                .arg(format!("ulimit -n {n} && exec \"$0\" \"$@\""))
                .arg(env!("CARGO_BIN_EXE_sa"))
                .args(&args);
            c
        }
    };
    let mut child = cmd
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

/// `sa analyze` over a receiver's folder: the report it wrote.
fn analyze_report(dir: &Path) -> String {
    let out = dir.join("analysis");
    let o = sa(&[
        "analyze",
        dir.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::read_to_string(out.join("report.md")).unwrap()
}

/// The status code and JSON body of an answer.
fn parse_answer(resp: &str) -> (u16, serde_json::Value) {
    let code = resp
        .split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| {
            panic!(
                "not an HTTP answer: '{}'",
                resp.chars().take(200).collect::<String>()
            )
        });
    let body = resp.split("\r\n\r\n").last().unwrap_or("");
    (
        code,
        serde_json::from_str(body).unwrap_or(serde_json::Value::Null),
    )
}

fn send(addr: &str, method: &str, target: &str, body: &[u8]) -> (u16, serde_json::Value) {
    parse_answer(&http(
        addr,
        &format!(
            "{method} {target} HTTP/1.1\r\nHost: x\r\nContent-Length: {}\r\n\r\n",
            body.len()
        ),
        body,
    ))
}

fn open_files_limit() -> usize {
    std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3).and_then(|n| n.parse().ok()))
        })
        .unwrap_or(1024)
}

/// About 510 slow connections once exhausted a receiver's descriptors under `ulimit -n 1024`
/// (each used two, and every one held a thread), after which uploads and /health timed out.
/// Now 1,000 of them, each stuck mid-body, cost descriptors only, the oldest are let go to
/// admit new ones, and a fresh upload is answered within 2 s.
#[test]
fn a_thousand_slow_connections_under_ulimit_1024_do_not_starve_a_fresh_upload() {
    assert!(
        open_files_limit() >= 1200,
        "this test opens 1,000 connections itself: raise the test's descriptor limit (ulimit -n)"
    );
    let dir = temp("receive-slow");
    let mut r = receiver_with(&dir, &[], Some(1024));
    let json = serde_json::to_string(&participant(&study(0, 1), "S1", 3)).unwrap();
    let mut slow = Vec::new();
    for _ in 0..1000 {
        let Ok(mut s) = TcpStream::connect(&r.addr) else {
            continue;
        };
        let _ = write!(
            s,
            "POST /upload HTTP/1.1\r\nContent-Length: {}\r\n\r\n{{\"schema_version\"",
            json.len()
        );
        slow.push(s);
    }
    assert!(
        slow.len() >= 900,
        "only {} slow connections opened",
        slow.len()
    );
    let t = Instant::now();
    let mut s = TcpStream::connect(&r.addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    write!(
        s,
        "POST /upload HTTP/1.1\r\nContent-Length: {}\r\n\r\n",
        json.len()
    )
    .unwrap();
    s.write_all(json.as_bytes()).unwrap();
    let mut resp = String::new();
    let read = s.read_to_string(&mut resp);
    let took = t.elapsed();
    assert!(read.is_ok(), "no answer within 2 s ({read:?})");
    assert!(resp.starts_with("HTTP/1.1 200"), "{resp}");
    eprintln!("fresh upload beside 1,000 slow connections answered in {took:?}");
    // Trickling one byte at a time does not keep a connection past the request deadline, and
    // the receiver is up at the end.
    for s in slow.iter_mut().take(50) {
        let _ = s.write_all(b":");
    }
    assert!(http(&r.addr, "GET /health HTTP/1.1\r\n\r\n", b"").starts_with("HTTP/1.1 200"));
    assert!(r.child.try_wait().unwrap().is_none(), "the receiver exited");
    assert_eq!(stored(&dir), 1);
}

/// The peak resident memory of a process, from /proc (Linux).
fn peak_rss_bytes(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let kb: u64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse().ok())
        .expect("VmHWM in /proc/PID/status");
    kb * 1024
}

/// A 100 MiB body once cost 1.75 GB (parsed whole into a `serde_json::Value`). A valid
/// session of about 100 MiB (real episodes, repeated) must cost less than three times its
/// size in the receiver's peak resident memory, and be stored byte for byte.
#[test]
fn a_100_mib_upload_costs_under_three_times_its_size() {
    let dir = temp("receive-huge");
    let r = receiver_with(&dir, &["--max-body-mib", "128"], None);
    let mut s = participant(&study(0, 1), "H1", 3);
    let one = serde_json::to_string(&s.episodes).unwrap().len();
    let copies = (100usize << 20) / one + 1;
    let base = s.episodes.clone();
    for _ in 1..copies {
        s.episodes.extend(base.iter().cloned());
    }
    let json = serde_json::to_vec(&s).unwrap();
    drop(s);
    assert!(json.len() >= 100 << 20, "{} bytes", json.len());
    let before = peak_rss_bytes(r.child.id());
    let resp = post(&r.addr, &json);
    assert!(
        resp.starts_with("HTTP/1.1 200"),
        "{}",
        &resp[..resp.len().min(300)]
    );
    let peak = peak_rss_bytes(r.child.id());
    eprintln!(
        "a {:.1} MiB upload: receiver peak RSS {:.1} MiB ({:.2}x the body; {:.1} MiB before)",
        json.len() as f64 / 1048576.0,
        peak as f64 / 1048576.0,
        peak as f64 / json.len() as f64,
        before as f64 / 1048576.0
    );
    assert!(
        peak < 3 * json.len() as u64,
        "peak RSS {peak} bytes for a {}-byte body",
        json.len()
    );
    let file = std::fs::read_dir(dir.join("lander-paper"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|x| x == "json"))
        .unwrap();
    assert!(
        std::fs::read(file).unwrap() == json,
        "the stored upload differs"
    );
}

/// A study id of `..` once made the receiver write outside its folder. Every id that could
/// name a path is refused, through every endpoint, and nothing appears beside the folder.
#[test]
fn path_traversal_through_every_id_is_refused() {
    let root = temp("receive-traversal");
    let dir = root.join("uploads");
    let r = receiver(&dir);
    let good = participant(&study(0, 1), "T1", 3);
    for bad_study in ["..", ".", "...", "../x", "a/b", "/abs", ""] {
        let mut s = good.clone();
        s.study.id = bad_study.into();
        s.session_id = Session::id_for(bad_study, &s.participant);
        let body = serde_json::to_vec(&s).unwrap();
        for path in ["/upload", "/piece"] {
            let (code, v) = send(&r.addr, "POST", path, &body);
            assert_eq!(code, 400, "study id '{bad_study}' through {path}: {v}");
        }
        let (code, _) = send(
            &r.addr,
            "GET",
            &format!(
                "/assign?study={}&participant=P",
                bad_study.replace('/', "%2F")
            ),
            b"",
        );
        assert_eq!(code, 400, "study id '{bad_study}' through /assign");
    }
    // A participant id is only ever part of a file name.
    for who in ["../../escape", "..", "a/../../b", "\\..\\x"] {
        let mut s = participant(&study(0, 1), who, 3);
        s.completed_at = None;
        let body = serde_json::to_vec(&s).unwrap();
        for path in ["/upload", "/piece"] {
            let (code, v) = send(&r.addr, "POST", path, &body);
            assert_eq!(code, 200, "participant '{who}' through {path}: {v}");
        }
    }
    let beside: Vec<_> = std::fs::read_dir(&root)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        beside,
        vec![std::ffi::OsString::from("uploads")],
        "{beside:?}"
    );
    let mut names = Vec::new();
    let mut stack = vec![dir.clone()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            assert!(p.starts_with(&dir));
            if p.is_dir() {
                stack.push(p);
            } else {
                names.push(p);
            }
        }
    }
    assert_eq!(names.len(), 8, "{names:?}");
}

/// Killed mid-upload (headers and half the body received), the receiver leaves no file, and
/// the next one started on the folder removes any unfinished write it finds.
#[test]
fn killing_the_receiver_mid_upload_leaves_no_partial_file() {
    let dir = temp("receive-kill");
    let mut r = receiver(&dir);
    let json = serde_json::to_vec(&participant(&study(0, 1), "K1", 3)).unwrap();
    let mut s = TcpStream::connect(&r.addr).unwrap();
    write!(
        s,
        "POST /upload HTTP/1.1\r\nContent-Length: {}\r\n\r\n",
        json.len()
    )
    .unwrap();
    s.write_all(&json[..json.len() / 2]).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    r.child.kill().unwrap();
    r.child.wait().unwrap();
    // A write cut short by a kill, as the storage names it.
    std::fs::create_dir_all(dir.join("lander-paper/sessions")).unwrap();
    std::fs::write(dir.join("lander-paper/sessions/.piece-1-0.tmp"), b"{\"sche").unwrap();
    assert_eq!(stored(&dir), 0);
    let r = receiver(&dir);
    assert!(http(&r.addr, "GET /health HTTP/1.1\r\n\r\n", b"").starts_with("HTTP/1.1 200"));
    let left: Vec<_> = std::fs::read_dir(dir.join("lander-paper/sessions"))
        .unwrap()
        .collect();
    assert!(left.is_empty(), "{left:?}");
}

/// The pieces a page sends as the study goes (header, each episode, each questionnaire,
/// twice and out of order) merge into one session file equal to the whole session; a piece
/// that changes a stored episode is refused (409) and changes nothing; a participant who
/// stopped half way is analysed with what they sent, named as a dropout.
#[test]
fn pieces_merge_into_one_session_and_a_dropout_keeps_what_it_sent() {
    let dir = temp("receive-pieces");
    let r = receiver(&dir);
    let whole = participant(&study(0, 2), "D1", 3);
    let mut head = whole.header();
    head.answers.clear();
    head.completed_at = None;
    let mut pieces = vec![head.clone()];
    for e in &whole.episodes {
        let mut p = head.clone();
        p.episodes.push(e.clone());
        pieces.push(p);
    }
    for a in &whole.answers {
        let mut p = head.clone();
        p.answers.push(a.clone());
        pieces.push(p);
    }
    let mut last = head.clone();
    last.completed_at = whole.completed_at.clone();
    pieces.push(last);
    pieces.swap(1, 3);
    for p in pieces.iter().chain(pieces.iter().take(4)) {
        let (code, v) = send(&r.addr, "POST", "/piece", &serde_json::to_vec(p).unwrap());
        assert_eq!(code, 200, "{v}");
    }
    let files: Vec<PathBuf> = std::fs::read_dir(dir.join("lander-paper/sessions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");
    let merged = Session::parse(&std::fs::read_to_string(&files[0]).unwrap()).unwrap();
    assert!(merged == whole, "the merged pieces differ from the session");
    let mut changed = head.clone();
    let mut e = whole.episodes[0].clone();
    e.return_general += 1.0;
    changed.episodes.push(e);
    let (code, v) = send(
        &r.addr,
        "POST",
        "/piece",
        &serde_json::to_vec(&changed).unwrap(),
    );
    assert_eq!(code, 409, "{v}");
    let again = Session::parse(&std::fs::read_to_string(&files[0]).unwrap()).unwrap();
    assert!(again == whole, "a refused piece changed the stored session");
    // A dropout: the first block's episodes only.
    let other = participant(&study(0, 2), "D2", 2);
    let mut head = other.header();
    head.answers.clear();
    head.completed_at = None;
    for e in other.episodes.iter().filter(|e| e.block == 0) {
        let mut p = head.clone();
        p.episodes.push(e.clone());
        assert_eq!(
            send(&r.addr, "POST", "/piece", &serde_json::to_vec(&p).unwrap()).0,
            200
        );
    }
    let report = analyze_report(&dir);
    assert!(
        report.contains("lander-paper/D2") && report.contains("dropped out"),
        "{report}"
    );
}

/// Hashing Prolific ids to counterbalancing numbers left some of 6 orders with at most one
/// participant of 24 in 39% of simulated studies. The receiver hands numbers out in turn,
/// the same participant gets the same one back, and a restart keeps them.
#[test]
fn assign_hands_out_numbers_in_turn_and_remembers_them() {
    let dir = temp("receive-assign");
    let r = receiver(&dir);
    let numbers: Vec<u64> = std::thread::scope(|scope| {
        let hs: Vec<_> = (0..24)
            .map(|i| {
                let addr = &r.addr;
                scope.spawn(move || {
                    let (code, v) = send(
                        addr,
                        "GET",
                        &format!("/assign?study=lander-paper&participant=P{i}"),
                        b"",
                    );
                    assert_eq!(code, 200, "{v}");
                    v["number"].as_u64().unwrap()
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let mut sorted = numbers.clone();
    sorted.sort_unstable();
    assert_eq!(sorted, (0..24).collect::<Vec<u64>>());
    let (_, v) = send(
        &r.addr,
        "GET",
        "/assign?study=lander-paper&participant=P5",
        b"",
    );
    assert_eq!(v["number"].as_u64(), Some(numbers[5]));
    assert_eq!(v["new"].as_bool(), Some(false));
    drop(r);
    let r = receiver(&dir);
    let (_, v) = send(
        &r.addr,
        "GET",
        "/assign?study=lander-paper&participant=P5",
        b"",
    );
    assert_eq!(v["number"].as_u64(), Some(numbers[5]));
    let (_, v) = send(
        &r.addr,
        "GET",
        "/assign?study=lander-paper&participant=NEW",
        b"",
    );
    assert_eq!(v["number"].as_u64(), Some(24));
    for bad in ["/assign?study=lander-paper", "/assign?participant=P"] {
        assert_eq!(send(&r.addr, "GET", bad, b"").0, 400);
    }
}

/// A study whose file withholds its completion code gets it from the receiver, with the
/// answer to the upload that completes the session, and not before.
#[test]
fn the_receiver_hands_out_a_withheld_completion_code_on_completion_only() {
    let dir = temp("receive-code");
    let r = receiver_with(&dir, &["--completion-code", "lander-paper=C0DE-42"], None);
    let mut def = study(0, 1);
    def.upload = Some(serde_json::from_str(r#"{"url": "http://127.0.0.1:1/upload"}"#).unwrap());
    def.completion_code_from_receiver = true;
    def.validate().unwrap();
    let whole = participant(&def, "W1", 3);
    let mut head = whole.header();
    head.completed_at = None;
    let (_, v) = send(
        &r.addr,
        "POST",
        "/piece",
        &serde_json::to_vec(&head).unwrap(),
    );
    assert!(v.get("completion_code").is_none(), "{v}");
    assert_eq!(v["complete"].as_bool(), Some(false));
    let (code, v) = send(
        &r.addr,
        "POST",
        "/piece",
        &serde_json::to_vec(&whole).unwrap(),
    );
    assert_eq!(code, 200, "{v}");
    assert_eq!(v["complete"].as_bool(), Some(true));
    assert_eq!(v["completion_code"].as_str(), Some("C0DE-42"));
    let (_, v) = send(
        &r.addr,
        "POST",
        "/upload",
        &serde_json::to_vec(&whole).unwrap(),
    );
    assert_eq!(v["completion_code"].as_str(), Some("C0DE-42"));
}

/// A participant can forge what their page uploads; the receiver stores any record that
/// parses, and the analysis catches the forgery: a success flag flipped on a crash, an
/// episode sent three times and a Likert answer of 255 are named in the report and not
/// counted.
#[test]
fn a_forged_upload_is_stored_and_caught_by_the_analysis() {
    let dir = temp("receive-forged");
    let r = receiver(&dir);
    let mut s = participant(&study(0, 2), "F1", 1_000);
    let test = s
        .episodes
        .iter()
        .position(|e| e.block > 0 && !e.success)
        .expect("a test episode that did not land");
    (s.episodes[test].success, s.episodes[test].crash) = (true, false);
    let dup = s.episodes[test + 1].clone();
    s.episodes.push(dup.clone());
    s.episodes.push(dup);
    let item = s.study.final_questions[0].id.clone();
    s.answers
        .last_mut()
        .expect("a final questionnaire")
        .likert
        .insert(item, 255);
    let (code, v) = send(&r.addr, "POST", "/upload", &serde_json::to_vec(&s).unwrap());
    assert_eq!(code, 200, "{v}");
    let report = analyze_report(&dir);
    for needle in ["flags", "more than once", "255"] {
        assert!(
            report.contains(needle),
            "'{needle}' not in the report:\n{report}"
        );
    }
}
