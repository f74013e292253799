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

use sa_study::Session;

mod support;
use support::{participant, study, temp};

struct Receiver {
    child: std::process::Child,
    addr: String,
}

impl Drop for Receiver {
    fn drop(&mut self) {
        let _ = self.child.kill();
    }
}

/// A receiver that collects any study (`--open`), as the fault tests' small studies are
/// not shipped files, takes as many uploads from this one address as the tests send (the
/// limit has its own test), and serves the pages of a test site, `http://page`.
fn receiver(dir: &Path) -> Receiver {
    receiver_with(
        dir,
        &[
            "--open",
            "--upload-burst",
            "100000",
            "--allow-origin",
            "http://page",
        ],
        None,
    )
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

/// A session log the receiver merged pieces into, read back.
fn read_session(path: &Path) -> Session {
    sa_study::log::read_log(&std::fs::read_to_string(path).unwrap())
        .unwrap()
        .session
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
    assert!(
        pre.contains("Access-Control-Allow-Origin: http://page\r\n"),
        "{pre}"
    );
    let session = participant(&study(0, 1), "R1", 3);
    let json = serde_json::to_string(&session).unwrap();
    let ok = post(&r.addr, json.as_bytes());
    assert!(ok.starts_with("HTTP/1.1 200"), "{ok}");
    // The same upload again is the file already stored; another is kept beside it, never
    // over it.
    assert!(post(&r.addr, json.as_bytes()).starts_with("HTTP/1.1 200"));
    assert_eq!(stored(&dir), 1);
    let mut again = session.clone();
    again.visits += 1;
    let again = serde_json::to_string(&again).unwrap();
    assert!(post(&r.addr, again.as_bytes()).starts_with("HTTP/1.1 200"));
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
    let back = |f: &PathBuf| Session::parse(&std::fs::read_to_string(f).unwrap()).unwrap();
    assert!(
        files.iter().any(|f| back(f) == session),
        "the stored upload differs from the one sent"
    );
}

/// 200 concurrent uploads for one participant once left 160 files: stored names were handed
/// out twice. Each must get its own file.
#[test]
fn concurrent_uploads_of_one_participant_each_keep_their_file() {
    let dir = temp("receive-concurrent");
    let r = receiver(&dir);
    // 200 different uploads of one participant (a copy of the same one is stored once).
    let base = participant(&study(0, 1), "C1", 3);
    let jsons: Vec<String> = (0..200)
        .map(|i| {
            let mut s = base.clone();
            s.visits = i + 1;
            serde_json::to_string(&s).unwrap()
        })
        .collect();
    let ok: usize = std::thread::scope(|scope| {
        let handles: Vec<_> = jsons
            .iter()
            .map(|json| {
                let addr = &r.addr;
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
    support::analyze(&[dir], &out, &[]);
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
    sa_receiver::serve::open_file_limit()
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
    let mut r = receiver_with(&dir, &["--open"], Some(1024));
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
    let r = receiver_with(&dir, &["--open", "--max-body-mib", "128"], None);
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
    let head = pieces(&whole)[0].clone();
    let mut pieces = pieces(&whole);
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
    let merged = read_session(&files[0]);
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
    let again = read_session(&files[0]);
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
/// participant of 24 in 39% of simulated studies. The receiver hands numbers out a block at
/// a time (every order once per block, shuffled), the same participant gets the same one
/// back, and a restart keeps them.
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
    assert!(
        v.get("new").is_none(),
        "the answer reveals more than the number: {v}"
    );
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
    // The next block of numbers, drawn in an order no client sees.
    let n = v["number"].as_u64().unwrap();
    assert!((24..36).contains(&n), "{n}");
    for bad in ["/assign?study=lander-paper", "/assign?participant=P"] {
        assert_eq!(send(&r.addr, "GET", bad, b"").0, 400);
    }
}

/// A study whose file withholds its completion code gets it from the receiver, with the
/// answer to the upload that completes the session, and not before.
#[test]
fn the_receiver_hands_out_a_withheld_completion_code_on_completion_only() {
    let dir = temp("receive-code");
    let (def, r) = receiver_with_code(&dir, "C0DE-42");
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

// ---- A stranger on the open internet (issue: a receiver strangers cannot cheat) ----

/// The pieces a page sends for a session: its header, then each episode and questionnaire.
fn pieces(whole: &Session) -> Vec<Session> {
    let mut head = whole.header();
    head.answers.clear();
    head.completed_at = None;
    let mut out = vec![head.clone()];
    for e in &whole.episodes {
        let mut p = head.clone();
        p.episodes.push(e.clone());
        out.push(p);
    }
    for a in &whole.answers {
        let mut p = head.clone();
        p.answers.push(a.clone());
        out.push(p);
    }
    let mut last = head;
    last.completed_at = whole.completed_at.clone();
    out.push(last);
    out
}

/// A study file on disk for `--study`, with a withheld code.
fn served_study(dir: &Path) -> (sa_study::StudyDef, PathBuf) {
    let mut def = study(0, 1);
    def.upload = Some(serde_json::from_str(r#"{"url": "http://127.0.0.1:1/upload"}"#).unwrap());
    def.completion_code_from_receiver = true;
    def.validate().unwrap();
    let file = dir.join("served.json");
    std::fs::write(&file, serde_json::to_vec(&def).unwrap()).unwrap();
    (def, file)
}

/// A receiver holding the served study with a withheld code, storing under `dir/up`, that
/// does not time the pieces (`--pace 0`: these tests send a session's pieces at once).
fn receiver_with_code(dir: &Path, code: &str) -> (sa_study::StudyDef, Receiver) {
    receiver_with_code_paced(dir, code, "0")
}

fn receiver_with_code_paced(dir: &Path, code: &str, pace: &str) -> (sa_study::StudyDef, Receiver) {
    let (def, file) = served_study(dir);
    let code = format!("lander-paper={code}");
    let r = receiver_with(
        &dir.join("up"),
        &[
            "--study",
            file.to_str().unwrap(),
            "--completion-code",
            &code,
            "--pace",
            pace,
        ],
        None,
    );
    (def, r)
}

/// A made-up 1,032-byte session naming `lander-paper`, with a one-block, one-episode study
/// of its own and one empty episode, once got the withheld completion code (on Prolific, a
/// payment). The receiver now checks a session against the study file it holds and replays
/// every episode before it answers the code; an honest session still gets it.
#[test]
fn a_made_up_session_gets_no_completion_code() {
    let dir = temp("receive-forged-code");
    let (def, r) = receiver_with_code(&dir, "PAY-ME");
    let mut short = def.clone();
    short.conditions = vec![sa_study::Condition::Pilot];
    short.counterbalance = sa_study::Counterbalance::Fixed;
    let honest = participant(&def, "H1", 3);
    let mut forged = participant(&short, "F1", 3);
    forged.episodes.truncate(1);
    forged.episodes[0].trajectory.clear();
    forged.episodes[0].length = 0;
    for (path, s) in [("/upload", &forged), ("/piece", &forged)] {
        let (code, v) = send(&r.addr, "POST", path, &serde_json::to_vec(s).unwrap());
        assert!(v.get("completion_code").is_none(), "{path}: {code} {v}");
    }
    // The real plan, with one episode whose replay fails: still no code.
    let mut tampered = participant(&def, "F2", 3);
    tampered.episodes[1].trajectory.obs[3][0] += 0.25;
    let (_, v) = send(
        &r.addr,
        "POST",
        "/upload",
        &serde_json::to_vec(&tampered).unwrap(),
    );
    assert!(v.get("completion_code").is_none(), "{v}");
    // A whole session uploaded without its pieces earns nothing: nothing of it was timed.
    let (code, v) = send(
        &r.addr,
        "POST",
        "/upload",
        &serde_json::to_vec(&honest).unwrap(),
    );
    assert_eq!(code, 200, "{v}");
    assert!(v.get("completion_code").is_none(), "{v}");
    // Its pieces earn it, and then the upload is answered the code too.
    for p in pieces(&honest) {
        assert_eq!(
            send(&r.addr, "POST", "/piece", &serde_json::to_vec(&p).unwrap()).0,
            200
        );
    }
    let (code, v) = send(
        &r.addr,
        "POST",
        "/upload",
        &serde_json::to_vec(&honest).unwrap(),
    );
    assert_eq!(
        (code, v["completion_code"].as_str()),
        (200, Some("PAY-ME")),
        "{v}"
    );
}

/// A bot made with our own simulator (`sa rehearse`'s sessions, a fresh token each) got
/// the withheld code in about 4.5 s, against about 30 minutes for a person. The receiver
/// times the pieces as they come: a session whose pieces arrive faster than they could be
/// played earns nothing, through `/piece` or `/upload`; the same session sent at the pace
/// of its play earns the code.
#[test]
fn a_bot_sending_a_flown_session_at_once_earns_no_code_and_a_paced_one_does() {
    let dir = temp("receive-bot");
    let (def, r) = receiver_with_code_paced(&dir, "PAID", "0.8");
    let post = |p: &Session| send(&r.addr, "POST", "/piece", &serde_json::to_vec(p).unwrap());
    let bot = participant(&def, "B1", 3);
    let play_s: f64 = bot
        .episodes
        .iter()
        .map(|e| f64::from(e.length) / 50.0)
        .sum();
    assert!(
        play_s > 1.0,
        "the study is long enough to time ({play_s} s)"
    );
    let started = Instant::now();
    for p in pieces(&bot) {
        let (code, v) = post(&p);
        assert_eq!(code, 200, "{v}");
        assert!(
            v.get("completion_code").is_none(),
            "the bot got the code: {v}"
        );
    }
    assert!(started.elapsed().as_secs_f64() < play_s * 0.8);
    let (_, v) = send(
        &r.addr,
        "POST",
        "/upload",
        &serde_json::to_vec(&bot).unwrap(),
    );
    assert!(
        v.get("completion_code").is_none(),
        "the bot's upload got the code: {v}"
    );
    // A person's page sends each episode as it ends.
    let person = participant(&def, "P1", 3);
    let mut last = None;
    for p in pieces(&person) {
        for e in &p.episodes {
            std::thread::sleep(Duration::from_millis(u64::from(e.length) * 20));
        }
        let (code, v) = post(&p);
        assert_eq!(code, 200, "{v}");
        last = Some(v);
    }
    let v = last.unwrap();
    assert_eq!(v["completion_code"].as_str(), Some("PAID"), "{v}");
}

/// Eight connections announcing 32 MiB bodies and sending nothing once reserved the whole
/// body budget: 10 of 10 real pieces got 503. Bytes are now counted as they arrive.
#[test]
fn idle_connections_that_promise_large_bodies_hold_no_budget() {
    let dir = temp("receive-promise");
    let r = receiver(&dir);
    let mut idle = Vec::new();
    for _ in 0..16 {
        let mut s = TcpStream::connect(&r.addr).unwrap();
        write!(
            s,
            "POST /piece HTTP/1.1\r\nContent-Length: 33554432\r\n\r\n"
        )
        .unwrap();
        idle.push(s);
    }
    std::thread::sleep(Duration::from_millis(200));
    let whole = participant(&study(0, 1), "B1", 3);
    for p in pieces(&whole).iter().take(10) {
        let (code, v) = send(&r.addr, "POST", "/piece", &serde_json::to_vec(p).unwrap());
        assert_eq!(code, 200, "{v}");
    }
}

/// The receiver under a standard error that cannot be written: closed (`2>&-`), or a pipe
/// whose reading end is gone (a `| tee` that exited).
fn receiver_with_broken_stderr(dir: &Path, closed: bool) -> Receiver {
    let args = [
        "receive",
        "--open",
        "--assign-burst",
        "100",
        "--port",
        "0",
        "--dir",
        dir.to_str().unwrap(),
    ];
    let mut cmd = if closed {
        let mut c = Command::new("sh");
        c.arg("-c")
            .arg("exec \"$0\" \"$@\" 2>&-")
            .arg(env!("CARGO_BIN_EXE_sa"))
            .args(args);
        c
    } else {
        let mut c = Command::new(env!("CARGO_BIN_EXE_sa"));
        c.args(args).stderr(Stdio::piped());
        c
    };
    let mut child = cmd.stdout(Stdio::piped()).spawn().unwrap();
    drop(child.stderr.take());
    let mut out = child.stdout.take().unwrap();
    let mut line = String::new();
    let mut byte = [0u8; 1];
    while out.read(&mut byte).unwrap() == 1 && byte[0] != b'\n' {
        line.push(byte[0] as char);
    }
    let addr = line
        .split("http://")
        .nth(1)
        .unwrap()
        .split('/')
        .next()
        .unwrap()
        .to_string();
    Receiver { child, addr }
}

/// With standard error broken, `eprintln!` panicked in every worker: 16 `/assign`
/// requests killed all 16 and nothing was answered after. Logging now never panics: with
/// standard error closed, or a pipe whose reader is gone, every request is answered.
#[test]
fn a_broken_log_stream_kills_no_worker() {
    for closed in [true, false] {
        let dir = temp(&format!("receive-stderr-{closed}"));
        let mut r = receiver_with_broken_stderr(&dir, closed);
        for i in 0..40 {
            let (code, v) = send(
                &r.addr,
                "GET",
                &format!("/assign?study=s&participant=P{i}"),
                b"",
            );
            assert_eq!(code, 200, "closed {closed}: request {i}: {v}");
        }
        let json = serde_json::to_vec(&participant(&study(0, 1), "L1", 3)).unwrap();
        assert!(
            post(&r.addr, &json).starts_with("HTTP/1.1 200"),
            "closed {closed}"
        );
        let (_, health) = send(&r.addr, "GET", "/health", b"");
        assert_eq!(
            health["ok"].as_bool(),
            Some(true),
            "closed {closed}: {health}"
        );
        if !closed {
            assert!(health["log_lines_dropped"].as_u64() > Some(0), "{health}");
        }
        assert!(r.child.try_wait().unwrap().is_none(), "the receiver exited");
    }
}

/// One 30 MiB piece of 75,000 empty episodes once held the one merge lock for 20.8 s
/// (a quadratic duplicate check), and twelve 18 MiB pieces built a 188 MiB session that
/// every merge rewrote. Episodes past the plan are refused, and a session is a log that
/// each piece appends to: its size is what the pieces added, not a rewrite per piece.
#[test]
fn a_session_grows_only_by_its_plan_and_pieces_append() {
    let dir = temp("receive-grow");
    let r = receiver_with(&dir, &["--open", "--max-body-mib", "64"], None);
    let whole = participant(&study(0, 2), "G1", 3);
    let mut flood = whole.header();
    flood.completed_at = None;
    flood.answers.clear();
    let mut e = whole.episodes[0].clone();
    e.trajectory.clear();
    e.length = 0;
    for i in 0..75_000u32 {
        let mut x = e.clone();
        x.episode = i;
        flood.episodes.push(x);
    }
    let body = serde_json::to_vec(&flood).unwrap();
    let t = Instant::now();
    let (code, v) = send(&r.addr, "POST", "/piece", &body);
    assert_eq!(code, 400, "{v}");
    assert!(
        v["error"].as_str().unwrap().contains("past the block"),
        "{v}"
    );
    eprintln!(
        "a {} MiB flood refused in {:?}",
        body.len() >> 20,
        t.elapsed()
    );
    let mut sent = 0;
    for p in pieces(&whole) {
        let b = serde_json::to_vec(&p).unwrap();
        sent += b.len();
        assert_eq!(send(&r.addr, "POST", "/piece", &b).0, 200);
    }
    let logs: Vec<PathBuf> = std::fs::read_dir(dir.join("lander-paper/sessions"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(logs.len(), 1);
    let size = std::fs::metadata(&logs[0]).unwrap().len() as usize;
    assert!(
        size < sent,
        "the log ({size} bytes) is larger than the pieces ({sent})"
    );
    assert!(read_session(&logs[0]) == whole);
}

/// Resident memory of a process now, from /proc.
fn rss_bytes(pid: u32) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    status
        .lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|n| n.parse::<u64>().ok())
        .unwrap()
        * 1024
}

/// Header buffers were outside the memory budget: up to 505 KiB per connection, 743 MiB
/// for 1,500. A head is now at most 16 KiB, counted, and refused past that: 1,000
/// connections each sending 100 KiB of headers cost tens of MiB at most.
#[test]
fn unfinished_heads_cost_their_bytes_and_no_more() {
    assert!(
        open_files_limit() >= 1200,
        "raise the test's descriptor limit (ulimit -n)"
    );
    let dir = temp("receive-heads");
    let r = receiver_with(&dir, &["--open"], Some(1100));
    let before = rss_bytes(r.child.id());
    let filler = format!("X-Pad: {}\r\n", "p".repeat(1000));
    let mut held = Vec::new();
    for _ in 0..1000 {
        let Ok(mut s) = TcpStream::connect(&r.addr) else {
            continue;
        };
        s.set_write_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let _ = s.write_all(b"GET /health HTTP/1.1\r\n");
        for _ in 0..100 {
            if s.write_all(filler.as_bytes()).is_err() {
                break;
            }
        }
        held.push(s);
    }
    std::thread::sleep(Duration::from_millis(500));
    let grown = rss_bytes(r.child.id()).saturating_sub(before);
    eprintln!(
        "1,000 connections with 100 KiB heads: the receiver grew {} MiB",
        grown >> 20
    );
    assert!(grown < 64 << 20, "grew {grown} bytes");
    assert!(http(&r.addr, "GET /health HTTP/1.1\r\n\r\n", b"").starts_with("HTTP/1.1 200"));
}

/// 1,000 random study ids once made 1,000 folders, unknown fields were stored byte for
/// byte (junk-padded uploads filled the disk at 164 MB/s) and a list of 20,000 tiny
/// sessions held a worker for 148 s. Now: only served studies (or a capped number in open
/// mode), quotas per study, unknown fields refused, and lists capped.
#[test]
fn studies_quotas_and_fields_are_capped() {
    let dir = temp("receive-caps");
    let (def, file) = served_study(&dir);
    let up = dir.join("closed");
    let r = receiver_with(&up, &["--study", file.to_str().unwrap()], None);
    let good = participant(&def, "Q1", 3);
    let mut other = good.clone();
    other.study.id = "random-123".into();
    other.session_id = Session::id_for("random-123", &other.participant);
    for path in ["/upload", "/piece"] {
        let (code, v) = send(&r.addr, "POST", path, &serde_json::to_vec(&other).unwrap());
        assert_eq!(code, 403, "{path}: {v}");
    }
    assert_eq!(
        send(
            &r.addr,
            "GET",
            "/assign?study=random-123&participant=P",
            b""
        )
        .0,
        403
    );
    assert!(!up.join("random-123").exists());
    let mut padded = serde_json::to_value(&good).unwrap();
    padded["junk"] = "x".repeat(10_000).into();
    let (code, v) = send(&r.addr, "POST", "/upload", padded.to_string().as_bytes());
    assert_eq!(code, 400, "{v}");
    assert!(v["error"].as_str().unwrap().contains("junk"), "{v}");
    let list: Vec<Session> = (0..20)
        .map(|i| participant(&def, &format!("M{i}"), 3))
        .collect();
    let (code, v) = send(
        &r.addr,
        "POST",
        "/upload",
        &serde_json::to_vec(&list).unwrap(),
    );
    assert_eq!(code, 400, "{v}");
    drop(r);
    // Open mode: at most --max-studies ids, and a quota per study.
    let r = receiver_with(
        &dir.join("open"),
        &[
            "--open",
            "--max-studies",
            "2",
            "--max-study-mib",
            "1",
            "--upload-burst",
            "100000",
        ],
        None,
    );
    for id in ["lander-paper", "a2", "a3"] {
        let (code, _) = send(
            &r.addr,
            "GET",
            &format!("/assign?study={id}&participant=P"),
            b"",
        );
        assert_eq!(code, if id == "a3" { 403 } else { 200 }, "{id}");
    }
    // Different uploads (a copy of one is stored once, and costs nothing more).
    let body = |i: u32| {
        let mut s = good.clone();
        s.visits = i + 1;
        serde_json::to_vec(&s).unwrap()
    };
    let fits = (1usize << 20) / body(0).len();
    let codes: Vec<u16> = (0..fits as u32 + 3)
        .map(|i| send(&r.addr, "POST", "/upload", &body(i)).0)
        .collect();
    assert!(
        codes[..fits.saturating_sub(1)].iter().all(|&c| c == 200),
        "{codes:?}"
    );
    assert_eq!(*codes.last().unwrap(), 507, "{codes:?}");
}

/// After answering, a worker once read on for up to 3.2 s: 100-200 clients trickling a byte
/// every 150 ms after their request pushed real requests to 3.9 s or 503. Nothing is read
/// after an answer now.
#[test]
fn clients_that_keep_sending_after_their_answer_hold_no_worker() {
    let dir = temp("receive-trickle");
    let r = receiver(&dir);
    let stop = std::sync::atomic::AtomicBool::new(false);
    std::thread::scope(|scope| {
        for _ in 0..8 {
            let (addr, stop) = (&r.addr, &stop);
            scope.spawn(move || {
                let mut socks: Vec<TcpStream> = (0..20)
                    .filter_map(|_| TcpStream::connect(addr).ok())
                    .collect();
                for s in &mut socks {
                    let _ = s.write_all(b"GET /health HTTP/1.1\r\n\r\n");
                }
                let t = Instant::now();
                while !stop.load(std::sync::atomic::Ordering::Relaxed)
                    && t.elapsed() < Duration::from_secs(6)
                {
                    for s in &mut socks {
                        let _ = s.write_all(b"x");
                    }
                    std::thread::sleep(Duration::from_millis(150));
                }
            });
        }
        std::thread::sleep(Duration::from_millis(300));
        let mut worst = Duration::ZERO;
        for _ in 0..20 {
            let t = Instant::now();
            let resp = http(&r.addr, "GET /health HTTP/1.1\r\n\r\n", b"");
            worst = worst.max(t.elapsed());
            assert!(resp.starts_with("HTTP/1.1 200"), "{resp}");
        }
        stop.store(true, std::sync::atomic::Ordering::Relaxed);
        eprintln!("/health beside 160 clients sending after their answers: worst {worst:?}");
        assert!(worst < Duration::from_secs(1), "{worst:?}");
    });
}

/// `/assign` had no limit (787 requests steered 13 of 24 participants onto one order); one
/// address now gets a burst and then a few a minute.
#[test]
fn one_address_cannot_ask_for_numbers_without_limit() {
    let dir = temp("receive-rate");
    let r = receiver_with(
        &dir,
        &[
            "--open",
            "--assign-burst",
            "5",
            "--piece-burst",
            "5",
            "--pieces-per-second",
            "0.1",
        ],
        None,
    );
    let codes: Vec<u16> = (0..8)
        .map(|i| {
            send(
                &r.addr,
                "GET",
                &format!("/assign?study=s&participant=P{i}"),
                b"",
            )
            .0
        })
        .collect();
    assert_eq!(codes, [200, 200, 200, 200, 200, 429, 429, 429]);
    let whole = participant(&study(0, 2), "R1", 3);
    let codes: Vec<u16> = pieces(&whole)
        .iter()
        .take(7)
        .map(|p| send(&r.addr, "POST", "/piece", &serde_json::to_vec(p).unwrap()).0)
        .collect();
    assert_eq!(codes, [200, 200, 200, 200, 200, 429, 429]);
}

/// The session file depended only on the participant id and the first header won: a
/// pre-claimed P07 turned the real P07's 8 pieces into 409s, which the page drops for
/// good. Sessions are bound to their page's token now: the stranger's claim is a session of
/// its own, and the analysis names the participant's two sessions.
#[test]
fn a_stranger_cannot_pre_claim_a_participants_session() {
    let dir = temp("receive-claim");
    let r = receiver(&dir);
    let real = participant(&study(0, 2), "P07", 3);
    let mut claim = real.header();
    claim.answers.clear();
    claim.completed_at = None;
    claim.token = Some("f".repeat(32));
    claim.started_at = "2026-01-01T00:00:00Z".into();
    assert_eq!(
        send(
            &r.addr,
            "POST",
            "/piece",
            &serde_json::to_vec(&claim).unwrap()
        )
        .0,
        200
    );
    for p in pieces(&real) {
        let (code, v) = send(&r.addr, "POST", "/piece", &serde_json::to_vec(&p).unwrap());
        assert_eq!(code, 200, "{v}");
    }
    // Without the token nothing can be added to the real session.
    let mut tokenless = pieces(&real)[1].clone();
    tokenless.token = None;
    assert_eq!(
        send(
            &r.addr,
            "POST",
            "/piece",
            &serde_json::to_vec(&tokenless).unwrap()
        )
        .0,
        400
    );
    let logs = std::fs::read_dir(dir.join("lander-paper/sessions"))
        .unwrap()
        .count();
    assert_eq!(logs, 2);
    let report = analyze_report(&dir);
    assert!(report.contains("has 2 sessions"), "{report}");
}

/// The deadline was absolute (30 s): a 2 MB upload at 64 KB/s always failed with 408. It
/// follows progress now: a slow, steady upload finishes, a trickle is answered 408.
#[test]
fn a_slow_steady_upload_finishes_and_a_trickle_does_not() {
    let dir = temp("receive-pace");
    let r = receiver_with(
        &dir,
        &["--open", "--grace-s", "1", "--min-rate-kib", "8"],
        None,
    );
    let json = serde_json::to_vec(&participant(&study(0, 2), "S1", 3)).unwrap();
    let mut s = TcpStream::connect(&r.addr).unwrap();
    write!(
        s,
        "POST /upload HTTP/1.1\r\nContent-Length: {}\r\n\r\n",
        json.len()
    )
    .unwrap();
    let t = Instant::now();
    // About 20 KiB a second (well above the 8 KiB/s asked), for longer than the grace.
    for chunk in json.chunks(2048) {
        s.write_all(chunk).unwrap();
        std::thread::sleep(Duration::from_millis(100));
    }
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    eprintln!("{} bytes in {:?}", json.len(), t.elapsed());
    assert!(
        t.elapsed() > Duration::from_secs(1),
        "the upload was not slower than the grace"
    );
    assert!(resp.starts_with("HTTP/1.1 200"), "{resp}");
    let mut s = TcpStream::connect(&r.addr).unwrap();
    s.write_all(b"POST /upload HTTP/1.1\r\nContent-Length: 1000\r\n\r\n")
        .unwrap();
    let t = Instant::now();
    let mut resp = Vec::new();
    s.set_read_timeout(Some(Duration::from_millis(100)))
        .unwrap();
    while t.elapsed() < Duration::from_secs(5) {
        let _ = s.write_all(b"x");
        let mut buf = [0u8; 512];
        match s.read(&mut buf) {
            Ok(0) => break,
            Ok(n) => resp.extend_from_slice(&buf[..n]),
            Err(_) => {}
        }
    }
    let resp = String::from_utf8_lossy(&resp);
    assert!(resp.starts_with("HTTP/1.1 408"), "{resp}");
}

/// A torn line in `assignments.tsv` once swallowed the next participant's line (they
/// joined, and the number was lost on restart). Lines carry a checksum and a torn end is cut
/// off before anything is appended.
#[test]
fn a_torn_assignment_line_loses_no_later_participant() {
    let dir = temp("receive-torn");
    std::fs::create_dir_all(dir.join("s")).unwrap();
    std::fs::write(dir.join("s/assignments.tsv"), b"0\tP0").unwrap();
    let r = receiver(&dir);
    let (_, v) = send(&r.addr, "GET", "/assign?study=s&participant=P1", b"");
    let n = v["number"].as_u64().unwrap();
    drop(r);
    let r = receiver(&dir);
    let (_, v) = send(&r.addr, "GET", "/assign?study=s&participant=P1", b"");
    assert_eq!(v["number"].as_u64(), Some(n));
}

/// The minor ones: of two `Content-Length` headers the last won, `Content-Length : N` and
/// `+N` were accepted, a 300-character study id got 500, and `%FF%FE` and raw bytes named
/// one participant.
#[test]
fn strict_http_and_ids() {
    let dir = temp("receive-strict");
    let r = receiver(&dir);
    let body = b"{}";
    for head in [
        "POST /piece HTTP/1.1\r\nContent-Length: 2\r\nContent-Length: 2\r\n\r\n",
        "POST /piece HTTP/1.1\r\nContent-Length : 2\r\n\r\n",
        "POST /piece HTTP/1.1\r\nContent-Length: +2\r\n\r\n",
        "POST /piece HTTP/1.1\r\nContent-Length: 0x2\r\n\r\n",
        // A second Transfer-Encoding once overrode the first (answered 200).
        "POST /piece HTTP/1.1\r\nTransfer-Encoding: chunked\r\nTransfer-Encoding: identity\r\nContent-Length: 2\r\n\r\n",
        "POST /piece HTTP/1.1\r\nTransfer-Encoding: identity\r\nContent-Length: 2\r\n\r\n",
        // A pipelined second request was dropped without an answer.
        "GET /health HTTP/1.1\r\n\r\nGET /health HTTP/1.1\r\n\r\n",
    ] {
        let resp = http(&r.addr, head, body);
        assert!(resp.starts_with("HTTP/1.1 400"), "{head:?}: {resp}");
    }
    // The absolute form names the same route (it got 404).
    let resp = http(&r.addr, "GET http://127.0.0.1/health HTTP/1.1\r\n\r\n", b"");
    assert!(resp.starts_with("HTTP/1.1 200"), "{resp}");
    let long = "s".repeat(300);
    let (code, v) = send(
        &r.addr,
        "GET",
        &format!("/assign?study={long}&participant=P"),
        b"",
    );
    assert_eq!(code, 400, "{v}");
    let mut s = participant(&study(0, 1), "P1", 3);
    s.study.id = long.clone();
    s.session_id = Session::id_for(&long, "P1");
    assert_eq!(
        send(&r.addr, "POST", "/piece", &serde_json::to_vec(&s).unwrap()).0,
        400
    );
    let (code, v) = send(&r.addr, "GET", "/assign?study=s&participant=%FF%FE", b"");
    assert_eq!(code, 400, "{v}");
    // A preview (preview=1) is never collected.
    let mut preview = participant(&study(0, 1), "V1", 3);
    preview.preview = true;
    for path in ["/upload", "/piece"] {
        let (code, v) = send(
            &r.addr,
            "POST",
            path,
            &serde_json::to_vec(&preview).unwrap(),
        );
        assert_eq!(code, 400, "{path}: {v}");
    }
    // A key named twice inside `likert` was accepted (the record kept the last value and
    // the stored body showed both).
    let s = participant(&study(0, 1), "D1", 3);
    let item = s.study.final_questions[0].id.clone();
    let mut piece = s.header();
    piece.answers = s.answers.iter().rev().take(1).cloned().collect();
    piece.answers[0].likert.clear();
    piece.answers[0].likert.insert(item.clone(), 1);
    let text = serde_json::to_string(&piece).unwrap();
    let once = format!("\"{item}\":1");
    assert!(text.contains(&once), "{text}");
    let twice = text.replacen(&once, &format!("{once},\"{item}\":7"), 1);
    for path in ["/upload", "/piece"] {
        let (code, v) = send(&r.addr, "POST", path, twice.as_bytes());
        assert_eq!(code, 400, "{path}: {v}");
        assert!(v.to_string().contains("appears twice"), "{v}");
    }
    let mut raw = b"GET /assign?study=s&participant=".to_vec();
    raw.extend_from_slice(b"\xff\xfe HTTP/1.1\r\n\r\n");
    let mut s = TcpStream::connect(&r.addr).unwrap();
    s.write_all(&raw).unwrap();
    let mut resp = String::new();
    s.read_to_string(&mut resp).unwrap();
    assert!(resp.starts_with("HTTP/1.1 400"), "{resp}");
}

/// A tmpfs of `size` mounted on `dir` for the test's life (root only, as CI runs).
struct SmallDisk(PathBuf);

impl SmallDisk {
    fn mount(dir: &Path, size: &str) -> Option<SmallDisk> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then(|| SmallDisk(dir.to_path_buf()))
    }
}

impl Drop for SmallDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg("-l").arg(&self.0).status();
    }
}

/// Writes zeros into `path` until the disk refuses more; returns the bytes written.
fn fill(path: &Path) -> u64 {
    let mut f = std::fs::File::create(path).unwrap();
    let block = vec![0u8; 4096];
    let mut n = 0;
    while f.write_all(&block).is_ok() {
        n += block.len() as u64;
    }
    let _ = f.sync_all();
    n
}

/// A full disk once corrupted a session for good: the failed append left a 42-50 KB
/// partial line, the retried piece was appended after it and answered 200, the final piece
/// then got 500, after a restart every piece of the session did, and `sa analyze` refused
/// the folder. Answers named the server's absolute path. On a real 4 MB tmpfs: a piece that
/// does not fit is answered 507, leaves the log as it was and names no path; once space is
/// freed the same piece is stored, the session completes, a restarted receiver reads it
/// and takes a resent piece, and the analysis counts it.
#[test]
fn a_full_disk_loses_nothing_and_the_session_completes_once_space_frees() {
    let dir = temp("receive-full-disk");
    let disk_dir = dir.join("disk");
    let Some(disk) = SmallDisk::mount(&disk_dir, "4m") else {
        eprintln!("not run: mounting a tmpfs needs root (CI runs as root)");
        return;
    };
    let disk = &disk.0;
    let whole = participant(&study(0, 2), "F1", 3);
    let all = pieces(&whole);
    let half = all.len() / 2;
    let r = receiver(disk);
    let post = |r: &Receiver, p: &Session| {
        send(&r.addr, "POST", "/piece", &serde_json::to_vec(p).unwrap())
    };
    for p in &all[..half] {
        let (code, v) = post(&r, p);
        assert_eq!(code, 200, "{v}");
    }
    let sessions = disk.join("lander-paper/sessions");
    let log = std::fs::read_dir(&sessions)
        .unwrap()
        .map(|e| e.unwrap().path())
        .next()
        .expect("the session's log");
    let filler = disk.join("filler");
    assert!(fill(&filler) > 0);
    let before = std::fs::read(&log).unwrap();
    let (code, v) = post(&r, &all[half]);
    assert_eq!(code, 507, "{v}");
    assert!(
        !v.to_string().contains(disk.to_str().unwrap()),
        "the answer names the server's path: {v}"
    );
    assert_eq!(
        std::fs::read(&log).unwrap(),
        before,
        "the failed append left part of its line"
    );
    std::fs::remove_file(&filler).unwrap();
    for p in &all[half..] {
        let (code, v) = post(&r, p);
        assert_eq!(code, 200, "{v}");
    }
    assert!(read_session(&log) == whole, "the stored session differs");
    drop(r);
    let r = receiver(disk);
    let (code, v) = post(&r, &all[1]);
    assert_eq!(
        code, 200,
        "a restarted receiver refused a resent piece: {v}"
    );
    let out = dir.join("analysis");
    let printed = support::analyze(&[disk], &out, &[]);
    assert!(printed.contains("# lander (1 participant;"), "{printed}");
}

/// `""`-like, blank, control-character and 10,000-character participant ids were stored by
/// `/piece` and `/upload` (and earned the code) while `/assign` refused some of them: every
/// route now holds ids to the page's one rule.
#[test]
fn a_participant_id_the_page_would_refuse_is_refused_on_every_route() {
    let dir = temp("receive-ids");
    let r = receiver(&dir);
    let long = "x".repeat(10_000);
    for id in [
        "   ",
        "\t",
        "a\nb",
        "P\u{200B}1",
        "P\u{202E}1",
        long.as_str(),
    ] {
        let s = participant(&study(0, 1), id, 3);
        let body = serde_json::to_vec(&s).unwrap();
        for route in ["/piece", "/upload"] {
            let (code, v) = send(&r.addr, "POST", route, &body);
            assert_eq!(code, 400, "{route} took {:?}: {v}", &id[..id.len().min(8)]);
        }
    }
    assert_eq!(stored(&dir), 0);
}

/// One address once sent 200 complete uploads in 67 s and the receiver stored 480 MB of
/// copies. The same upload again is the file already stored, and an address past its burst
/// is answered 429 with a Retry-After.
#[test]
fn uploads_are_limited_per_address_and_a_copy_is_stored_once() {
    let dir = temp("receive-upload-limit");
    let r = receiver_with(&dir, &["--open", "--upload-burst", "5"], None);
    let s = participant(&study(0, 1), "U1", 3);
    let body = serde_json::to_vec(&s).unwrap();
    let mut names = Vec::new();
    for _ in 0..3 {
        let (code, v) = send(&r.addr, "POST", "/upload", &body);
        assert_eq!(code, 200, "{v}");
        names.push(v["stored"][0].as_str().unwrap().to_string());
    }
    assert!(
        names.iter().all(|n| n == &names[0] && !n.contains('/')),
        "{names:?}"
    );
    assert_eq!(stored(&dir), 1, "three copies of one upload are one file");
    let mut limited = None;
    for i in 0..10 {
        let mut other = s.clone();
        other.visits = i + 2;
        let resp = http(
            &r.addr,
            &format!(
                "POST /upload HTTP/1.1\r\nContent-Length: {}\r\n\r\n",
                serde_json::to_vec(&other).unwrap().len()
            ),
            &serde_json::to_vec(&other).unwrap(),
        );
        if resp.starts_with("HTTP/1.1 429") {
            limited = Some((i, resp));
            break;
        }
    }
    let (i, resp) = limited.expect("the address was never limited");
    assert_eq!(i, 2, "the burst of 5 is used up by 3 + 2 uploads");
    assert!(resp.contains("Retry-After"), "{resp}");
}

/// Any web page could use the receiver (`Access-Control-Allow-Origin: *` on every route, a
/// preflight answered on any path, `Origin` never checked), so another site could send its
/// visitors' browsers, each a new address past the per-address limits. With
/// `--allow-origin`, only the study's site may; tools that send no `Origin` still can.
#[test]
fn only_the_studys_own_site_may_use_a_receiver_that_names_it() {
    let dir = temp("receive-origin");
    let r = receiver_with(
        &dir,
        &["--open", "--allow-origin", "https://lab.example.org"],
        None,
    );
    let s = serde_json::to_vec(&participant(&study(0, 1), "O1", 3)).unwrap();
    let post = |origin: &str| {
        http(
            &r.addr,
            &format!(
                "POST /upload HTTP/1.1\r\n{origin}Content-Type: text/plain\r\nContent-Length: {}\r\n\r\n",
                s.len()
            ),
            &s,
        )
    };
    let evil = post("Origin: https://evil.example\r\n");
    assert!(evil.starts_with("HTTP/1.1 403"), "{evil}");
    assert!(
        !evil.contains("Allow-Origin: https://evil.example"),
        "{evil}"
    );
    let ours = post("Origin: https://lab.example.org\r\n");
    assert!(ours.starts_with("HTTP/1.1 200"), "{ours}");
    assert!(
        ours.contains("Access-Control-Allow-Origin: https://lab.example.org\r\n"),
        "{ours}"
    );
    assert!(
        post("").starts_with("HTTP/1.1 200"),
        "a tool without Origin"
    );
    assert_eq!(stored(&dir), 1, "two uploads of one session are one file");
    let pre = |path: &str| http(&r.addr, &format!("OPTIONS {path} HTTP/1.1\r\n\r\n"), b"");
    assert!(pre("/piece").starts_with("HTTP/1.1 204"));
    assert!(
        pre("/nowhere").starts_with("HTTP/1.1 404"),
        "a preflight on any path"
    );
    // Without --allow-origin, no site's page may; a tool still can.
    let closed = receiver(&dir.join("closed"));
    let resp = http(
        &closed.addr,
        &format!(
            "POST /upload HTTP/1.1\r\nOrigin: http://127.0.0.1:9\r\nContent-Length: {}\r\n\r\n",
            s.len()
        ),
        &s,
    );
    assert!(resp.starts_with("HTTP/1.1 403"), "{resp}");
    assert!(!resp.contains("Access-Control-Allow-Origin"), "{resp}");
    // A bad site is refused at start, by name.
    let o = support::sa(&[
        "receive",
        "--allow-origin",
        "lab.example.org/x",
        "--port",
        "0",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--allow-origin"));
}

/// `--completion-code` for a study whose file shows its own code was accepted silently, and
/// could never be used.
#[test]
fn a_completion_code_for_a_study_that_does_not_withhold_one_is_refused_at_start() {
    let dir = temp("receive-code-unused");
    let file = dir.join("shown.json");
    std::fs::write(&file, serde_json::to_vec(&study(0, 1)).unwrap()).unwrap();
    let o = support::sa(&[
        "receive",
        "--study",
        file.to_str().unwrap(),
        "--completion-code",
        "lander-paper=X",
        "--port",
        "0",
        "--dir",
        dir.join("up").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("does not withhold"), "{err}");
}
