//! The receiver's front end: one thread reads every connection's request (line, headers,
//! body) without blocking, and hands only whole requests to the workers.
//!
//! Contract: a connection costs a descriptor and its buffered bytes, never a thread, however
//! slowly it sends. The connections held are capped (the caller sets the cap below the
//! process's descriptor limit); past the cap the oldest is dropped to admit the newest, so
//! old slow connections never starve a fresh upload. Every request must arrive whole within
//! one deadline; request lines and headers are bounded; a body is bounded by `max_body` and
//! the bytes of all bodies being read or served by `buffer_budget`; a body's buffer grows
//! with what arrives, never past its Content-Length. Refusals (404, 408, 411, 413, 431, 503)
//! are written from this thread without blocking, after which the connection is drained for
//! a moment so that the client reads the answer rather than a reset.

use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::SyncSender;
use std::time::{Duration, Instant};

use mio::net::{TcpListener, TcpStream};
use mio::{Events, Interest, Poll, Token};

pub struct Limits {
    pub max_body: usize,
    pub max_line: usize,
    pub max_headers: usize,
    pub deadline: Duration,
    pub max_connections: usize,
    /// Bytes of bodies being read or served, over all connections.
    pub buffer_budget: usize,
    /// Requests handed to the workers and not yet answered (the workers' queue included).
    pub max_in_flight: usize,
}

/// What a request line asks for, decided before any body is read.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Route {
    /// Answered from the line and headers alone.
    NoBody,
    /// Needs its body (with a Content-Length).
    Body,
    Unknown,
}

/// A whole request.
pub struct Request {
    pub method: String,
    /// Path and query, as sent.
    pub target: String,
    pub body: Vec<u8>,
}

impl Request {
    pub fn path(&self) -> &str {
        self.target.split('?').next().unwrap_or("")
    }

    pub fn query(&self) -> &str {
        self.target.split_once('?').map_or("", |(_, q)| q)
    }
}

/// Counters the workers give back as they finish a request.
#[derive(Default)]
pub struct InUse {
    pub requests: AtomicUsize,
    pub bytes: AtomicUsize,
}

/// A whole request and its connection (blocking again), for a worker.
pub struct Job {
    pub stream: std::net::TcpStream,
    pub request: Request,
    /// Bytes to give back to [`InUse::bytes`] once answered.
    pub reserved: usize,
}

pub fn response(status: &str, body: &str) -> String {
    format!(
        "HTTP/1.1 {status}\r\nAccess-Control-Allow-Origin: *\r\nAccess-Control-Allow-Methods: POST, OPTIONS, GET\r\nAccess-Control-Allow-Headers: Content-Type\r\nAccess-Control-Max-Age: 600\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
        body.len()
    )
}

pub fn json_err(m: &str) -> String {
    serde_json::json!({ "ok": false, "error": m }).to_string()
}

enum State {
    Head(Vec<u8>),
    Body {
        request: Request,
        length: usize,
    },
    /// Answered; reading away what the client still sends until it closes or `until`.
    Draining {
        until: Instant,
    },
}

struct Conn {
    stream: TcpStream,
    started: Instant,
    state: State,
}

const LISTENER: Token = Token(usize::MAX);
/// How long a refused connection is read away before it is closed.
const DRAIN: Duration = Duration::from_secs(1);

/// Runs the front end until the listener fails; complete requests go to `jobs`, whose
/// capacity must be at least `limits.max_in_flight`.
pub fn serve(
    listener: std::net::TcpListener,
    limits: Limits,
    route: fn(&str, &str) -> Route,
    jobs: SyncSender<Job>,
    in_use: Arc<InUse>,
) -> io::Result<()> {
    listener.set_nonblocking(true)?;
    let mut listener = TcpListener::from_std(listener);
    let mut poll = Poll::new()?;
    poll.registry()
        .register(&mut listener, LISTENER, Interest::READABLE)?;
    let mut events = Events::with_capacity(1024);
    let mut conns: HashMap<Token, Conn> = HashMap::new();
    let mut next = 0usize;
    let mut scratch = vec![0u8; 64 << 10];
    // Connections may be waiting that an earlier accept could not take (out of descriptors).
    let mut backlog = false;
    loop {
        let timeout = if backlog { 10 } else { 200 };
        if let Err(e) = poll.poll(&mut events, Some(Duration::from_millis(timeout))) {
            if e.kind() == io::ErrorKind::Interrupted {
                continue;
            }
            return Err(e);
        }
        let mut ready = Vec::new();
        for ev in events.iter() {
            if ev.token() == LISTENER {
                backlog = true;
            } else {
                ready.push(ev.token());
            }
        }
        if backlog {
            backlog = accept_all(&listener, &poll, &mut conns, &mut next, &limits, &in_use)?;
        }
        for token in ready {
            let Some(mut conn) = conns.remove(&token) else {
                continue;
            };
            match advance(&mut conn, &mut scratch, &limits, route, &in_use) {
                Step::Keep => {
                    conns.insert(token, conn);
                }
                Step::Close => {
                    let _ = poll.registry().deregister(&mut conn.stream);
                }
                Step::Refuse(status, message) => {
                    refuse(&mut conn, status, &message);
                    conns.insert(token, conn);
                }
                Step::Dispatch(request, reserved) => {
                    let _ = poll.registry().deregister(&mut conn.stream);
                    dispatch(conn, request, reserved, &jobs, &in_use, &limits, |c| {
                        let mut c = c;
                        if poll
                            .registry()
                            .register(&mut c.stream, token, Interest::READABLE)
                            .is_ok()
                        {
                            conns.insert(token, c);
                        }
                    });
                }
            }
        }
        // The deadline, for every connection, however it trickles.
        let now = Instant::now();
        let mut expired = Vec::new();
        for (t, c) in &conns {
            match c.state {
                State::Draining { until } if now >= until => expired.push((*t, false)),
                State::Head(_) | State::Body { .. } if now >= c.started + limits.deadline => {
                    expired.push((*t, true))
                }
                _ => {}
            }
        }
        for (t, answer) in expired {
            if let Some(mut c) = conns.remove(&t) {
                if answer {
                    release(&c, &in_use);
                    refuse(
                        &mut c,
                        "408 Request Timeout",
                        &format!(
                            "the request did not arrive within {} s",
                            limits.deadline.as_secs()
                        ),
                    );
                    conns.insert(t, c);
                } else {
                    let _ = poll.registry().deregister(&mut c.stream);
                }
            }
        }
    }
}

/// Accepts what is waiting; false once the listener has nothing more (true: try again soon).
fn accept_all(
    listener: &TcpListener,
    poll: &Poll,
    conns: &mut HashMap<Token, Conn>,
    next: &mut usize,
    limits: &Limits,
    in_use: &InUse,
) -> io::Result<bool> {
    loop {
        if conns.len() >= limits.max_connections && !evict_oldest(poll, conns, in_use) {
            return Ok(true);
        }
        match listener.accept() {
            Ok((mut stream, _)) => {
                let token = Token(*next);
                *next = (*next + 1) % (usize::MAX - 1);
                poll.registry()
                    .register(&mut stream, token, Interest::READABLE)?;
                conns.insert(
                    token,
                    Conn {
                        stream,
                        started: Instant::now(),
                        state: State::Head(Vec::new()),
                    },
                );
            }
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Ok(false),
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            // Out of descriptors (EMFILE, ENFILE) or memory: make room, or wait a moment.
            Err(_) => {
                if !evict_oldest(poll, conns, in_use) {
                    return Ok(true);
                }
            }
        }
    }
}

/// Closes the connection that has been held longest (one being drained first).
fn evict_oldest(poll: &Poll, conns: &mut HashMap<Token, Conn>, in_use: &InUse) -> bool {
    let oldest = conns
        .iter()
        .min_by_key(|(_, c)| (!matches!(c.state, State::Draining { .. }), c.started))
        .map(|(t, _)| *t);
    let Some(t) = oldest else { return false };
    let mut c = conns.remove(&t).expect("the oldest is held");
    release(&c, in_use);
    let _ = c.stream.write(
        response(
            "503 Service Unavailable",
            &json_err("the receiver has too many connections open; try again in a moment"),
        )
        .as_bytes(),
    );
    let _ = poll.registry().deregister(&mut c.stream);
    true
}

/// Gives back a body's reservation when its connection goes before a worker took it.
fn release(c: &Conn, in_use: &InUse) {
    if let State::Body { length, .. } = c.state {
        in_use.bytes.fetch_sub(length, Ordering::Relaxed);
    }
}

enum Step {
    Keep,
    Close,
    Refuse(&'static str, String),
    Dispatch(Request, usize),
}

fn advance(
    conn: &mut Conn,
    scratch: &mut [u8],
    limits: &Limits,
    route: fn(&str, &str) -> Route,
    in_use: &InUse,
) -> Step {
    loop {
        let n = match conn.stream.read(scratch) {
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Step::Keep,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => {
                release(conn, in_use);
                return Step::Close;
            }
        };
        let bytes = &scratch[..n];
        match &mut conn.state {
            State::Draining { .. } => {
                if n == 0 {
                    return Step::Close;
                }
            }
            State::Head(buf) => {
                if n == 0 {
                    return Step::Close;
                }
                let from = buf.len().saturating_sub(3);
                buf.extend_from_slice(bytes);
                let Some(end) = find(&buf[from..], b"\r\n\r\n").map(|i| from + i) else {
                    let last_line =
                        buf.len() - buf.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
                    if last_line > limits.max_line
                        || buf.len() > limits.max_line * (limits.max_headers + 1)
                    {
                        return too_long();
                    }
                    continue;
                };
                let rest = buf[end + 4..].to_vec();
                let head = match parse_head(&buf[..end], limits) {
                    Ok(h) => h,
                    Err(step) => return step,
                };
                match route(&head.method, head.path()) {
                    Route::Unknown => {
                        return Step::Refuse(
                            "404 Not Found",
                            "POST a session to /upload (or a piece to /piece)".into(),
                        );
                    }
                    Route::NoBody => {
                        return Step::Dispatch(
                            Request {
                                method: head.method,
                                target: head.target,
                                body: Vec::new(),
                            },
                            0,
                        );
                    }
                    Route::Body => {}
                }
                if head.chunked {
                    return Step::Refuse(
                        "411 Length Required",
                        "send the upload with a Content-Length, not chunked".into(),
                    );
                }
                let Some(length) = head.length else {
                    return Step::Refuse(
                        "411 Length Required",
                        "Content-Length is required".into(),
                    );
                };
                if length > limits.max_body {
                    return Step::Refuse(
                        "413 Payload Too Large",
                        format!("the upload is larger than {} MiB", limits.max_body >> 20),
                    );
                }
                let held = in_use.bytes.fetch_add(length, Ordering::Relaxed);
                if held + length > limits.buffer_budget {
                    in_use.bytes.fetch_sub(length, Ordering::Relaxed);
                    return Step::Refuse(
                        "503 Service Unavailable",
                        "the receiver is busy with other uploads; try again in a moment".into(),
                    );
                }
                if head.expect_continue {
                    let _ = conn.stream.write(b"HTTP/1.1 100 Continue\r\n\r\n");
                }
                let mut body = Vec::with_capacity(length.min(1 << 20));
                body.extend_from_slice(&rest[..rest.len().min(length)]);
                let request = Request {
                    method: head.method,
                    target: head.target,
                    body,
                };
                if request.body.len() == length {
                    return Step::Dispatch(request, length);
                }
                conn.state = State::Body { request, length };
            }
            State::Body { request, length } => {
                if n == 0 {
                    in_use.bytes.fetch_sub(*length, Ordering::Relaxed);
                    return Step::Refuse(
                        "400 Bad Request",
                        format!(
                            "the body ended after {} of its {} bytes (Content-Length)",
                            request.body.len(),
                            length
                        ),
                    );
                }
                let body = &mut request.body;
                let take = bytes.len().min(*length - body.len());
                if body.capacity() - body.len() < take {
                    // Doubling, but never past the announced length.
                    let want = (body.capacity() * 2).max(body.len() + take).min(*length);
                    body.reserve_exact(want - body.len());
                }
                body.extend_from_slice(&bytes[..take]);
                if body.len() == *length {
                    let length = *length;
                    let State::Body { request, .. } =
                        std::mem::replace(&mut conn.state, State::Head(Vec::new()))
                    else {
                        unreachable!()
                    };
                    return Step::Dispatch(request, length);
                }
            }
        }
    }
}

fn too_long() -> Step {
    Step::Refuse(
        "431 Request Header Fields Too Large",
        "a request line or header is too long, or there are too many headers".into(),
    )
}

struct Head {
    method: String,
    target: String,
    length: Option<usize>,
    expect_continue: bool,
    chunked: bool,
}

impl Head {
    fn path(&self) -> &str {
        self.target.split('?').next().unwrap_or("")
    }
}

fn parse_head(head: &[u8], limits: &Limits) -> Result<Head, Step> {
    let text = String::from_utf8_lossy(head);
    let mut lines = text.split('\n').map(|l| l.trim_end_matches('\r'));
    let first = lines.next().unwrap_or("");
    if first.len() > limits.max_line {
        return Err(too_long());
    }
    let mut parts = first.split_whitespace();
    let mut h = Head {
        method: parts.next().unwrap_or("").to_string(),
        target: parts.next().unwrap_or("").to_string(),
        length: None,
        expect_continue: false,
        chunked: false,
    };
    for (i, line) in lines.enumerate() {
        if i >= limits.max_headers || line.len() > limits.max_line {
            return Err(too_long());
        }
        if let Some((k, v)) = line.split_once(':') {
            let (k, v) = (k.trim(), v.trim());
            if k.eq_ignore_ascii_case("content-length") {
                h.length = Some(v.parse().map_err(|_| {
                    Step::Refuse(
                        "400 Bad Request",
                        format!("Content-Length '{}' is not a number", cut(v)),
                    )
                })?);
            } else if k.eq_ignore_ascii_case("expect") {
                h.expect_continue = v.eq_ignore_ascii_case("100-continue");
            } else if k.eq_ignore_ascii_case("transfer-encoding") {
                h.chunked = !v.eq_ignore_ascii_case("identity");
            }
        }
    }
    Ok(h)
}

fn cut(s: &str) -> String {
    s.chars().take(40).collect()
}

fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    hay.windows(needle.len()).position(|w| w == needle)
}

/// Writes a refusal without blocking (a short answer fits the socket's buffer) and drains.
fn refuse(conn: &mut Conn, status: &str, message: &str) {
    let _ = conn
        .stream
        .write(response(status, &json_err(message)).as_bytes());
    let _ = conn.stream.shutdown(std::net::Shutdown::Write);
    conn.state = State::Draining {
        until: Instant::now() + DRAIN,
    };
}

/// Hands a whole request to the workers, or refuses it (503) when they have enough.
fn dispatch(
    mut conn: Conn,
    request: Request,
    reserved: usize,
    jobs: &SyncSender<Job>,
    in_use: &InUse,
    limits: &Limits,
    keep: impl FnOnce(Conn),
) {
    if in_use.requests.fetch_add(1, Ordering::Relaxed) >= limits.max_in_flight {
        in_use.requests.fetch_sub(1, Ordering::Relaxed);
        in_use.bytes.fetch_sub(reserved, Ordering::Relaxed);
        refuse(
            &mut conn,
            "503 Service Unavailable",
            "the receiver is busy; try again in a moment",
        );
        keep(conn);
        return;
    }
    let stream: std::net::TcpStream = conn.stream.into();
    if stream.set_nonblocking(false).is_err() {
        in_use.requests.fetch_sub(1, Ordering::Relaxed);
        in_use.bytes.fetch_sub(reserved, Ordering::Relaxed);
        return;
    }
    if let Err(e) = jobs.try_send(Job {
        stream,
        request,
        reserved,
    }) {
        // Only if the workers are gone: the receiver is shutting down.
        let job = match e {
            std::sync::mpsc::TrySendError::Full(j)
            | std::sync::mpsc::TrySendError::Disconnected(j) => j,
        };
        in_use.requests.fetch_sub(1, Ordering::Relaxed);
        in_use.bytes.fetch_sub(job.reserved, Ordering::Relaxed);
    }
}
