//! The receiver's front end: one thread reads every connection's request (line, headers,
//! body) without blocking, and hands only whole requests to the workers.
//!
//! Contract: a connection costs a descriptor and the bytes it has sent, never a thread,
//! however slowly it sends. Memory is reserved as bytes arrive, head and body alike, never
//! as a `Content-Length` promises: the bytes held over all connections stay within
//! `buffer_budget`, and a connection that would pass it is answered 503 and dropped. A head
//! is at most `max_head` bytes, parsed by `httparse`; exactly one `Content-Length`, of
//! digits only, is required for a body, which is at most `max_body`. The deadline follows
//! progress: a request may take `grace` plus one second per `min_rate` bytes it has sent,
//! so a slow honest upload finishes and a trickle does not hold on. The connections held
//! are capped (below the process's descriptor limit); past the cap the oldest is dropped to
//! admit the newest. Refusals (404, 408, 411, 413, 431, 503) are written from this thread
//! without blocking, then the connection is read away for a moment so that the client
//! reads the answer rather than a reset; a worker's answer is written and the connection
//! closed, with nothing read after it.

use ::http::StatusCode;
use std::collections::HashMap;
use std::io::{self, Read, Write};
use std::net::IpAddr;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::SyncSender;
use std::time::{Duration, Instant};

use mio::net::{TcpListener, TcpStream};
use mio::{Events, Interest, Poll, Token};

use super::Request;

pub struct Limits {
    pub max_body: usize,
    /// Request line and headers, in all.
    pub max_head: usize,
    pub max_headers: usize,
    /// The time any request may take, before the time its bytes earn at `min_rate`.
    pub grace: Duration,
    /// Bytes per second a request must keep up, on average, past `grace`.
    pub min_rate: usize,
    pub max_connections: usize,
    /// Bytes held (heads and bodies being read or served), over all connections.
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

/// The receiver's routes, matched in this one place: the front end asks which need a body
/// ([`Endpoint::route`]), the receiver what each request is ([`Endpoint::of`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Endpoint {
    /// `OPTIONS` on any path: a browser's preflight.
    Preflight,
    Health,
    Assign,
    Upload,
    Piece,
}

impl Endpoint {
    pub fn of(method: &str, path: &str) -> Option<Endpoint> {
        match (method, path) {
            // A preflight only where a request may follow it.
            ("OPTIONS", "/health" | "/assign" | "/upload" | "/piece") => Some(Endpoint::Preflight),
            ("GET", "/health") => Some(Endpoint::Health),
            ("GET", "/assign") => Some(Endpoint::Assign),
            ("POST", "/upload") => Some(Endpoint::Upload),
            ("POST", "/piece") => Some(Endpoint::Piece),
            _ => None,
        }
    }

    /// What the front end reads of a request before a worker answers it.
    pub fn route(method: &str, path: &str) -> Route {
        match Endpoint::of(method, path) {
            None => Route::Unknown,
            Some(Endpoint::Upload | Endpoint::Piece) => Route::Body,
            Some(_) => Route::NoBody,
        }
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

pub fn response(status: StatusCode, body: &str) -> String {
    response_to(status, body, Some("*"))
}

/// [`response`] with `allow_origin` as the one site whose pages may read it (none: no
/// page). The front end's own refusals (before a worker sees the request) are readable by
/// any page, so that a study page learns why; they carry nothing stored.
pub fn response_to(status: StatusCode, body: &str, allow_origin: Option<&str>) -> String {
    let cors = allow_origin.map_or(String::new(), |o| {
        format!(
            "Access-Control-Allow-Origin: {o}\r\nVary: Origin\r\nAccess-Control-Allow-Methods: POST, OPTIONS, GET\r\nAccess-Control-Allow-Headers: Content-Type\r\nAccess-Control-Max-Age: 600\r\n"
        )
    });
    let retry = if matches!(
        status,
        StatusCode::TOO_MANY_REQUESTS | StatusCode::SERVICE_UNAVAILABLE
    ) {
        "Retry-After: 5\r\n"
    } else {
        ""
    };
    format!(
        "HTTP/1.1 {} {}\r\n{cors}Content-Type: application/json\r\nContent-Length: {}\r\n{retry}Connection: close\r\n\r\n{body}",
        status.as_u16(),
        status.canonical_reason().unwrap_or(""),
        body.len()
    )
}

pub fn json_err(m: &str) -> String {
    serde_json::json!({ "ok": false, "error": m }).to_string()
}

/// Writes a worker's answer and closes: nothing is read after it (a client that keeps
/// sending would otherwise hold the worker).
pub fn answer(
    stream: &std::net::TcpStream,
    status: StatusCode,
    body: &str,
    allow_origin: Option<&str>,
) {
    let mut s = stream;
    let _ = stream.set_write_timeout(Some(Duration::from_secs(10)));
    let _ = s.write_all(response_to(status, body, allow_origin).as_bytes());
    let _ = s.flush();
    let _ = stream.shutdown(std::net::Shutdown::Write);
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
    peer: IpAddr,
    started: Instant,
    /// Bytes this connection holds in [`InUse::bytes`].
    held: usize,
    /// Bytes it has sent.
    received: usize,
    state: State,
}

impl Conn {
    fn deadline(&self, limits: &Limits) -> Instant {
        self.started
            + limits.grace
            + Duration::from_secs_f64(self.received as f64 / limits.min_rate.max(1) as f64)
    }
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
                    release(&mut conn, &in_use);
                    let _ = poll.registry().deregister(&mut conn.stream);
                }
                Step::Refuse(status, message) => {
                    release(&mut conn, &in_use);
                    refuse(&mut conn, status, &message);
                    conns.insert(token, conn);
                }
                Step::Dispatch(request) => {
                    let _ = poll.registry().deregister(&mut conn.stream);
                    dispatch(conn, request, &jobs, &in_use, &limits, |c| {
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
        // The deadline, for every connection, by its progress.
        let now = Instant::now();
        let mut expired = Vec::new();
        for (t, c) in &conns {
            match c.state {
                State::Draining { until } if now >= until => expired.push((*t, false)),
                State::Head(_) | State::Body { .. } if now >= c.deadline(&limits) => {
                    expired.push((*t, true))
                }
                _ => {}
            }
        }
        for (t, answer) in expired {
            if let Some(mut c) = conns.remove(&t) {
                release(&mut c, &in_use);
                if answer {
                    refuse(
                        &mut c,
                        StatusCode::REQUEST_TIMEOUT,
                        &format!(
                            "the request arrived slower than {} bytes a second",
                            limits.min_rate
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
            Ok((mut stream, addr)) => {
                let token = Token(*next);
                *next = (*next + 1) % (usize::MAX - 1);
                poll.registry()
                    .register(&mut stream, token, Interest::READABLE)?;
                conns.insert(
                    token,
                    Conn {
                        stream,
                        peer: addr.ip(),
                        started: Instant::now(),
                        held: 0,
                        received: 0,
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
    release(&mut c, in_use);
    let _ = c.stream.write(
        response(
            StatusCode::SERVICE_UNAVAILABLE,
            &json_err("the receiver has too many connections open; try again in a moment"),
        )
        .as_bytes(),
    );
    let _ = poll.registry().deregister(&mut c.stream);
    true
}

/// Gives back what a connection holds when it goes before a worker took it.
fn release(c: &mut Conn, in_use: &InUse) {
    in_use.bytes.fetch_sub(c.held, Ordering::Relaxed);
    c.held = 0;
}

enum Step {
    Keep,
    Close,
    Refuse(StatusCode, String),
    Dispatch(Request),
}

/// Counts `n` more bytes held by `conn`; false (nothing counted) past the budget.
fn hold(conn: &mut Conn, n: usize, limits: &Limits, in_use: &InUse) -> bool {
    let before = in_use.bytes.fetch_add(n, Ordering::Relaxed);
    if before + n > limits.buffer_budget {
        in_use.bytes.fetch_sub(n, Ordering::Relaxed);
        return false;
    }
    conn.held += n;
    true
}

fn busy() -> Step {
    Step::Refuse(
        StatusCode::SERVICE_UNAVAILABLE,
        "the receiver is busy with other uploads; try again in a moment".into(),
    )
}

fn advance(
    conn: &mut Conn,
    scratch: &mut [u8],
    limits: &Limits,
    route: fn(&str, &str) -> Route,
    in_use: &InUse,
) -> Step {
    loop {
        // A head never reads past its limit (what follows stays in the socket for the body).
        let want = match &conn.state {
            State::Head(buf) => (limits.max_head + 1).saturating_sub(buf.len()).max(1),
            State::Body { request, length } => length - request.body.len(),
            State::Draining { .. } => scratch.len(),
        }
        .min(scratch.len());
        let n = match conn.stream.read(&mut scratch[..want]) {
            Ok(n) => n,
            Err(e) if e.kind() == io::ErrorKind::WouldBlock => return Step::Keep,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(_) => return Step::Close,
        };
        if matches!(conn.state, State::Draining { .. }) {
            if n == 0 {
                return Step::Close;
            }
            continue;
        }
        conn.received += n;
        let bytes = &scratch[..n];
        if n > 0 && !hold(conn, n, limits, in_use) {
            return busy();
        }
        match &mut conn.state {
            State::Draining { .. } => unreachable!("handled above"),
            State::Head(buf) => {
                if n == 0 {
                    return Step::Close;
                }
                buf.extend_from_slice(bytes);
                let head = match parse_head(buf, limits) {
                    Ok(Some(h)) => h,
                    Ok(None) if buf.len() > limits.max_head => return too_long(),
                    Ok(None) => continue,
                    Err(step) => return step,
                };
                let rest = buf[head.len..].to_vec();
                match route(&head.method, path_of(&head.target)) {
                    Route::Unknown => {
                        return Step::Refuse(
                            StatusCode::NOT_FOUND,
                            "POST a session to /upload (or a piece to /piece)".into(),
                        );
                    }
                    Route::NoBody if !rest.is_empty() => return pipelined(),
                    Route::NoBody => {
                        return Step::Dispatch(Request {
                            method: head.method,
                            target: head.target,
                            body: Vec::new(),
                            client: conn.peer,
                            origin: head.origin,
                        });
                    }
                    Route::Body => {}
                }
                if head.chunked {
                    return Step::Refuse(
                        StatusCode::LENGTH_REQUIRED,
                        "send the upload with a Content-Length, not chunked".into(),
                    );
                }
                let Some(length) = head.length else {
                    return Step::Refuse(
                        StatusCode::LENGTH_REQUIRED,
                        "Content-Length is required".into(),
                    );
                };
                if length > limits.max_body {
                    return Step::Refuse(
                        StatusCode::PAYLOAD_TOO_LARGE,
                        format!("the upload is larger than {} MiB", limits.max_body >> 20),
                    );
                }
                if head.expect_continue {
                    let _ = conn.stream.write(b"HTTP/1.1 100 Continue\r\n\r\n");
                }
                if rest.len() > length {
                    return pipelined();
                }
                let mut body = Vec::with_capacity(length.min(64 << 10));
                body.extend_from_slice(&rest[..rest.len().min(length)]);
                let request = Request {
                    method: head.method,
                    target: head.target,
                    body,
                    client: conn.peer,
                    origin: head.origin,
                };
                if request.body.len() == length {
                    return Step::Dispatch(request);
                }
                conn.state = State::Body { request, length };
            }
            State::Body { request, length } => {
                if n == 0 {
                    return Step::Refuse(
                        StatusCode::BAD_REQUEST,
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
                    let State::Body { request, .. } =
                        std::mem::replace(&mut conn.state, State::Head(Vec::new()))
                    else {
                        unreachable!()
                    };
                    return Step::Dispatch(request);
                }
            }
        }
    }
}

fn too_long() -> Step {
    Step::Refuse(
        StatusCode::REQUEST_HEADER_FIELDS_TOO_LARGE,
        "the request line and headers are too long, or there are too many headers".into(),
    )
}

fn path_of(target: &str) -> &str {
    target.split('?').next().unwrap_or("")
}

struct Head {
    method: String,
    target: String,
    /// Bytes of the head, its blank line included.
    len: usize,
    length: Option<usize>,
    expect_continue: bool,
    chunked: bool,
    /// The `Origin` header: the site whose page sent the request, as the browser says.
    origin: Option<String>,
}

fn bad(m: String) -> Step {
    Step::Refuse(StatusCode::BAD_REQUEST, m)
}

/// A second request sent behind the first on one connection was dropped unanswered: it is
/// refused, and the connection closed, instead.
fn pipelined() -> Step {
    bad("one request per connection: the bytes after this request are refused".into())
}

/// The head, once it is whole (`None` before); strict about what a body's length is.
fn parse_head(buf: &[u8], limits: &Limits) -> Result<Option<Head>, Step> {
    let mut headers = vec![httparse::EMPTY_HEADER; limits.max_headers];
    let mut req = httparse::Request::new(&mut headers);
    let len = match req.parse(buf) {
        Ok(httparse::Status::Complete(n)) => n,
        Ok(httparse::Status::Partial) => return Ok(None),
        Err(httparse::Error::TooManyHeaders) => return Err(too_long()),
        Err(e) => return Err(bad(format!("the request's head does not parse: {e}"))),
    };
    let target = req.path.unwrap_or("");
    // The absolute form (`http://host/health`), as a proxy sends it, names the same route.
    let target = match target
        .strip_prefix("http://")
        .or_else(|| target.strip_prefix("https://"))
    {
        Some(rest) => rest.find('/').map_or("/", |i| &rest[i..]),
        None => target,
    };
    let mut transfer_encodings = 0;
    let mut h = Head {
        method: req.method.unwrap_or("").to_string(),
        target: target.to_string(),
        len,
        length: None,
        expect_continue: false,
        chunked: false,
        origin: None,
    };
    for header in req.headers.iter() {
        let v = std::str::from_utf8(header.value)
            .unwrap_or("\u{fffd}")
            .trim();
        if header.name.eq_ignore_ascii_case("content-length") {
            if h.length.is_some() {
                return Err(bad("more than one Content-Length".into()));
            }
            if v.is_empty() || v.len() > 19 || !v.bytes().all(|b| b.is_ascii_digit()) {
                return Err(bad(format!(
                    "Content-Length '{}' is not digits alone",
                    v.chars().take(40).collect::<String>()
                )));
            }
            h.length = Some(
                v.parse()
                    .map_err(|_| bad("Content-Length is too large".into()))?,
            );
        } else if header.name.eq_ignore_ascii_case("expect") {
            h.expect_continue = v.eq_ignore_ascii_case("100-continue");
        } else if header.name.eq_ignore_ascii_case("transfer-encoding") {
            transfer_encodings += 1;
            h.chunked = !v.eq_ignore_ascii_case("identity");
        } else if header.name.eq_ignore_ascii_case("origin") {
            h.origin = Some(v.chars().take(200).collect());
        }
    }
    // A second Transfer-Encoding once overrode the first (`chunked`, then `identity` with a
    // Content-Length was answered 200): behind a proxy that reads the first, a desync.
    if transfer_encodings > 1 || (transfer_encodings > 0 && h.length.is_some()) {
        return Err(bad(
            "Transfer-Encoding more than once, or beside a Content-Length".into(),
        ));
    }
    Ok(Some(h))
}

/// Writes a refusal without blocking (a short answer fits the socket's buffer) and drains.
fn refuse(conn: &mut Conn, status: StatusCode, message: &str) {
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
    jobs: &SyncSender<Job>,
    in_use: &InUse,
    limits: &Limits,
    keep: impl FnOnce(Conn),
) {
    if in_use.requests.fetch_add(1, Ordering::Relaxed) >= limits.max_in_flight {
        in_use.requests.fetch_sub(1, Ordering::Relaxed);
        release(&mut conn, in_use);
        refuse(
            &mut conn,
            StatusCode::SERVICE_UNAVAILABLE,
            "the receiver is busy; try again in a moment",
        );
        keep(conn);
        return;
    }
    let reserved = conn.held;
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
