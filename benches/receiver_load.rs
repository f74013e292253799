//! The receiver (`sa receive`, release build) under a study's load, on loopback:
//!
//! 1. *Reference*: one participant's 83 pieces (the shipped `lander-paper`: a header, 20
//!    practice and 60 test episodes, two questionnaires, the end), one every 20 ms, alone.
//! 2. *Load*: `LOAD_PARTICIPANTS` (200) participants at once, each sending its 83 pieces
//!    spread over 60-120 s (`LOAD_SECONDS=60..120`): confirmed pieces a second, latency
//!    p50 / p99 / max, the receiver's peak resident memory, and every item read back from
//!    the logs (the count confirmed against the count stored).
//! 3. *Uploads from one address*: 100 complete sessions uploaded back to back by one
//!    address while an honest participant sends its pieces; the honest latency's p99 as a
//!    ratio to the reference's, and how the uploads were answered.
//! 4. *kill -9*: the load again on a fresh folder, the receiver killed mid-way and started
//!    again on it; every piece answered 200 must be in the logs it left.
//!
//! Every participant here shares the loopback address, so the per-address limits on
//! `/piece` are raised for phases 1, 2 and 4 (as one address behind a lab proxy would need);
//! phase 3 keeps the default `/upload` limits, which are what it measures. The participants
//! are one session flown once through the game (as the page builds it) and sent under 200
//! ids and tokens. `cargo bench --bench receiver_load` (about 5 minutes); it exits 1 when
//! a confirmed item is missing or a phase's p99 is above `LOAD_P99_MS` (300).

use std::io::{Read, Write};
use std::net::TcpStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use sa_study::Session;
use sa_study::log::parse_stored;

#[path = "../tests/support/mod.rs"]
mod support;

const STUDY_FILE: &str = "assets/studies/lander-paper.json";

struct Receiver {
    child: Child,
    addr: String,
}

impl Receiver {
    fn start(dir: &Path, extra: &[&str]) -> Receiver {
        let mut child = Command::new(env!("CARGO_BIN_EXE_sa"))
            .args(["receive", "--port", "0", "--study", STUDY_FILE, "--dir"])
            .arg(dir)
            .args(extra)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("start sa receive");
        let mut out = child.stdout.take().expect("stdout");
        let mut line = Vec::new();
        let mut b = [0u8; 1];
        while out.read(&mut b).unwrap_or(0) == 1 && b[0] != b'\n' {
            line.push(b[0]);
        }
        let line = String::from_utf8_lossy(&line);
        let addr = line
            .split("http://")
            .nth(1)
            .and_then(|r| r.split('/').next())
            .unwrap_or_else(|| panic!("no address in '{line}'"))
            .to_string();
        Receiver { child, addr }
    }

    fn rss_kib(&self) -> u64 {
        std::fs::read_to_string(format!("/proc/{}/status", self.child.id()))
            .ok()
            .and_then(|s| {
                s.lines()
                    .find(|l| l.starts_with("VmRSS:"))
                    .and_then(|l| l.split_whitespace().nth(1)?.parse().ok())
            })
            .unwrap_or(0)
    }
}

impl Drop for Receiver {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

const UNLIMITED_PIECES: [&str; 4] = ["--piece-burst", "1e9", "--pieces-per-second", "1e9"];

/// One POST; the status, or 0 when the connection failed.
fn post(addr: &str, path: &str, body: &[u8]) -> u16 {
    let Ok(mut s) = TcpStream::connect(addr) else {
        return 0;
    };
    let _ = s.set_read_timeout(Some(Duration::from_secs(60)));
    let head = format!(
        "POST {path} HTTP/1.1\r\nHost: x\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n",
        body.len()
    );
    if s.write_all(head.as_bytes())
        .and_then(|()| s.write_all(body))
        .is_err()
    {
        return 0;
    }
    let mut resp = Vec::new();
    let _ = s.read_to_end(&mut resp);
    std::str::from_utf8(&resp)
        .ok()
        .and_then(|r| r.split(' ').nth(1)?.parse().ok())
        .unwrap_or(0)
}

/// The pieces a page sends for a session, as JSON: its header, each episode, each
/// questionnaire, the end.
fn pieces(whole: &Session) -> Vec<Vec<u8>> {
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
    out.iter()
        .map(|p| serde_json::to_vec(p).expect("a piece serializes"))
        .collect()
}

/// The flown session under participant `id`, with a token of its own (and the flown
/// session's participant number, so its episodes stay those of its plan).
fn as_participant(base: &Session, id: &str) -> Session {
    let mut s = base.clone();
    s.participant = id.into();
    s.session_id = Session::id_for(&s.study.id, id);
    s.token = Some(support::token_for(id));
    for e in &mut s.episodes {
        e.participant = id.into();
    }
    s
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

struct Latencies {
    ms: Vec<f64>,
    confirmed: usize,
    refused: usize,
}

impl Latencies {
    fn line(&mut self, what: &str) -> f64 {
        self.ms.sort_by(f64::total_cmp);
        let p99 = percentile(&self.ms, 0.99);
        println!(
            "{what}: {} pieces confirmed, {} not; latency p50 {:.1} ms, p99 {p99:.1} ms, max {:.1} ms",
            self.confirmed,
            self.refused,
            percentile(&self.ms, 0.5),
            self.ms.last().copied().unwrap_or(f64::NAN),
        );
        p99
    }
}

/// Each participant in `who` sends its pieces, spread evenly over its own time in
/// `seconds` (or one every `gap` when given); stops early when `stop` is set. Returns the
/// latencies and, per participant, how many of its pieces (in order) were answered 200.
fn send_all(
    addr: &str,
    base: &Session,
    who: &[String],
    seconds: (f64, f64),
    gap: Option<Duration>,
    stop: &AtomicBool,
) -> (Latencies, Vec<(String, usize)>) {
    let lat = Mutex::new(Latencies {
        ms: Vec::new(),
        confirmed: 0,
        refused: 0,
    });
    let confirmed = Mutex::new(Vec::new());
    std::thread::scope(|sc| {
        for (i, id) in who.iter().enumerate() {
            let (lat, confirmed) = (&lat, &confirmed);
            sc.spawn(move || {
                let body = pieces(&as_participant(base, id));
                let span = seconds.0
                    + (seconds.1 - seconds.0) * ((i * 7919) % who.len().max(1)) as f64
                        / who.len().max(1) as f64;
                let every = gap.unwrap_or(Duration::from_secs_f64(span / body.len() as f64));
                let start = Instant::now();
                let mut ok = 0;
                for (k, b) in body.iter().enumerate() {
                    if stop.load(Ordering::Relaxed) {
                        break;
                    }
                    let due = start + every * k as u32;
                    if let Some(wait) = due.checked_duration_since(Instant::now()) {
                        std::thread::sleep(wait);
                    }
                    let t = Instant::now();
                    let code = post(addr, "/piece", b);
                    let ms = t.elapsed().as_secs_f64() * 1e3;
                    let mut l = lat.lock().unwrap();
                    l.ms.push(ms);
                    if code == 200 {
                        l.confirmed += 1;
                        // Pieces go in order, as the page's queue sends them; the first
                        // not confirmed stops the count of what must be stored.
                        if ok == k {
                            ok += 1;
                        }
                    } else {
                        l.refused += 1;
                    }
                }
                confirmed.lock().unwrap().push((id.clone(), ok));
            });
        }
    });
    (lat.into_inner().unwrap(), confirmed.into_inner().unwrap())
}

/// Items (episodes, answers) stored per participant, read back from the session logs.
fn stored_items(dir: &Path) -> std::collections::HashMap<String, usize> {
    let mut out = std::collections::HashMap::new();
    let logs = dir.join("lander-paper").join("sessions");
    for e in std::fs::read_dir(&logs).into_iter().flatten().flatten() {
        let path = e.path();
        let Ok(text) = std::fs::read_to_string(&path) else {
            continue;
        };
        if let Ok(v) = parse_stored(&path.to_string_lossy(), &text) {
            for (s, _) in v {
                *out.entry(s.participant.clone()).or_default() +=
                    s.episodes.len() + s.answers.len();
            }
        }
    }
    out
}

/// Items a participant's first `n` pieces hold (the header and the end hold none).
fn items_in(n: usize, base: &Session) -> usize {
    let episodes = base.episodes.len();
    let answers = base.answers.len();
    n.saturating_sub(1).min(episodes + answers)
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("sa-load-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch folder");
    d
}

fn main() {
    let n: usize = std::env::var("LOAD_PARTICIPANTS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200);
    let seconds = std::env::var("LOAD_SECONDS")
        .ok()
        .and_then(|v| {
            let (a, b) = v.split_once("..")?;
            Some((a.parse().ok()?, b.parse().ok()?))
        })
        .unwrap_or((60.0, 120.0));
    let target: f64 = std::env::var("LOAD_P99_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(300.0);
    let t = Instant::now();
    let mut def = support::study(20, 30);
    def.max_episode_steps = None;
    let base = support::participant(&def, "L0", 4);
    let sizes: Vec<usize> = pieces(&base).iter().map(Vec::len).collect();
    println!(
        "one session flown in {:.1} s: {} pieces, {:.1} MiB, largest {} KiB",
        t.elapsed().as_secs_f64(),
        sizes.len(),
        sizes.iter().sum::<usize>() as f64 / (1 << 20) as f64,
        sizes.iter().max().unwrap_or(&0) / 1024
    );
    let mut failed = Vec::new();
    let stop = AtomicBool::new(false);

    // 1. Reference.
    let dir = scratch("reference");
    let r = Receiver::start(&dir, &UNLIMITED_PIECES);
    let (mut lat, _) = send_all(
        &r.addr,
        &base,
        &["R1".into()],
        seconds,
        Some(Duration::from_millis(20)),
        &stop,
    );
    let reference_p99 = lat.line("1. reference, one participant alone");
    drop(r);

    // 2. Load.
    let dir = scratch("load");
    let r = Arc::new(Receiver::start(&dir, &UNLIMITED_PIECES));
    let who: Vec<String> = (0..n).map(|i| format!("L{i:03}")).collect();
    let peak = Arc::new(std::sync::atomic::AtomicU64::new(0));
    let done = Arc::new(AtomicBool::new(false));
    let sampler = {
        let (r, peak, done) = (r.clone(), peak.clone(), done.clone());
        std::thread::spawn(move || {
            while !done.load(Ordering::Relaxed) {
                peak.fetch_max(r.rss_kib(), Ordering::Relaxed);
                std::thread::sleep(Duration::from_millis(100));
            }
        })
    };
    let t = Instant::now();
    let (mut lat, confirmed) = send_all(&r.addr, &base, &who, seconds, None, &stop);
    let took = t.elapsed().as_secs_f64();
    done.store(true, Ordering::Relaxed);
    let _ = sampler.join();
    let p99 = lat.line(&format!(
        "2. load, {n} participants over {:.0}-{:.0} s",
        seconds.0, seconds.1
    ));
    let stored = stored_items(&dir);
    let expected: usize = confirmed.iter().map(|(_, k)| items_in(*k, &base)).sum();
    let got: usize = who
        .iter()
        .map(|id| stored.get(id).copied().unwrap_or(0))
        .sum();
    println!(
        "   {:.0} confirmed pieces/s over {took:.0} s; receiver peak RSS {:.0} MiB; items stored {got} of {expected} confirmed",
        lat.confirmed as f64 / took,
        peak.load(Ordering::Relaxed) as f64 / 1024.0
    );
    if p99 > target {
        failed.push(format!("load p99 {p99:.0} ms above {target} ms"));
    }
    if got < expected {
        failed.push(format!("load: {} confirmed items missing", expected - got));
    }
    drop(r);

    // 3. 100 uploads from one address beside an honest participant.
    let dir = scratch("uploads");
    let r = Receiver::start(&dir, &[]);
    let flood: Vec<Vec<u8>> = (0..100)
        .map(|i| serde_json::to_vec(&as_participant(&base, &format!("U{i:03}"))).expect("json"))
        .collect();
    let answers = Mutex::new(std::collections::BTreeMap::<u16, usize>::new());
    let mut honest = None;
    std::thread::scope(|sc| {
        sc.spawn(|| {
            for body in &flood {
                let code = post(&r.addr, "/upload", body);
                *answers.lock().unwrap().entry(code).or_default() += 1;
            }
        });
        honest = Some(send_all(
            &r.addr,
            &base,
            &["H1".into()],
            seconds,
            Some(Duration::from_millis(50)),
            &stop,
        ));
    });
    let (mut lat, _) = honest.expect("the honest participant ran");
    let honest_p99 = lat.line("3. an honest participant beside 100 uploads from one address");
    println!(
        "   the uploads were answered {:?} (status: count); honest p99 / reference p99 = {:.2}",
        answers.into_inner().unwrap(),
        honest_p99 / reference_p99
    );
    if honest_p99 > target {
        failed.push(format!(
            "honest p99 {honest_p99:.0} ms above {target} ms beside uploads"
        ));
    }
    drop(r);

    // 4. kill -9 mid-load.
    let dir = scratch("kill");
    let mut r = Receiver::start(&dir, &UNLIMITED_PIECES);
    let short = (seconds.0 / 4.0, seconds.1 / 4.0);
    let kill_at = Duration::from_secs_f64(short.0 / 2.0);
    let addr = r.addr.clone();
    let confirmed = std::thread::scope(|sc| {
        let h = sc.spawn(|| send_all(&addr, &base, &who, short, None, &stop).1);
        std::thread::sleep(kill_at);
        let _ = r.child.kill(); // SIGKILL
        let _ = r.child.wait();
        stop.store(true, Ordering::Relaxed);
        h.join().expect("senders")
    });
    stop.store(false, Ordering::Relaxed);
    let again = Receiver::start(&dir, &UNLIMITED_PIECES);
    // Reopening a log cuts a torn line; one piece per participant makes every log open.
    let stored = stored_items(&dir);
    let expected: usize = confirmed.iter().map(|(_, k)| items_in(*k, &base)).sum();
    let missing: usize = confirmed
        .iter()
        .map(|(id, k)| items_in(*k, &base).saturating_sub(stored.get(id).copied().unwrap_or(0)))
        .sum();
    println!(
        "4. kill -9 after {:.1} s: {expected} items confirmed before it, {missing} missing after the restart",
        kill_at.as_secs_f64()
    );
    if missing > 0 {
        failed.push(format!("kill -9: {missing} confirmed items missing"));
    }
    drop(again);
    for d in ["reference", "load", "uploads", "kill"] {
        let _ = std::fs::remove_dir_all(
            std::env::temp_dir().join(format!("sa-load-{}-{d}", std::process::id())),
        );
    }
    if failed.is_empty() {
        println!("receiver load: every figure within its target");
    } else {
        println!("receiver load FAILED: {}", failed.join("; "));
        std::process::exit(1);
    }
}
