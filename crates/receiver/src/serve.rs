//! Running a receiver: the listener, the front end ([`super::http`]) and a fixed pool of
//! workers under a supervisor.
//!
//! Contract: a worker that panics while answering answers 500 instead and goes on; the
//! request's budget (its bytes and its place in flight) is given back by a guard whatever
//! happens; a worker thread that ends all the same is replaced by the supervisor within a
//! second. No thread is spawned per request.

use ::http::StatusCode;
use std::panic::AssertUnwindSafe;
use std::sync::atomic::Ordering;
use std::sync::mpsc::Receiver as Queue;
use std::sync::{Arc, Mutex};
use std::time::Duration;

use super::http::{self, Endpoint, InUse, Job, Limits, answer, json_err};
use super::log::note;
use super::{Receiver, ReceiverError};

/// Requests served at once.
pub const WORKERS: usize = 16;
/// Whole requests waiting for a worker; past this the receiver answers 503 at once.
pub const QUEUE: usize = 64;

/// Where to listen and how much each request may take.
pub struct Listen {
    pub host: String,
    pub port: u16,
    pub max_body: usize,
    pub grace: Duration,
    pub min_rate: usize,
}

/// The process's soft limit on open descriptors (Linux reports it in /proc; elsewhere the
/// common default).
pub fn open_file_limit() -> usize {
    std::fs::read_to_string("/proc/self/limits")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("Max open files"))
                .and_then(|l| l.split_whitespace().nth(3).and_then(|n| n.parse().ok()))
        })
        .unwrap_or(1024)
}

/// Gives a request's budget back when dropped, on every path out of a worker.
struct Budget<'a> {
    in_use: &'a InUse,
    bytes: usize,
}

impl Drop for Budget<'_> {
    fn drop(&mut self) {
        self.in_use.bytes.fetch_sub(self.bytes, Ordering::Relaxed);
        self.in_use.requests.fetch_sub(1, Ordering::Relaxed);
    }
}

fn work(queue: &Mutex<Queue<Job>>, receiver: &Receiver, in_use: &InUse) {
    loop {
        let next = queue.lock().map(|q| q.recv());
        let Ok(Ok(job)) = next else { return };
        let _budget = Budget {
            in_use,
            bytes: job.reserved,
        };
        let (status, body) =
            std::panic::catch_unwind(AssertUnwindSafe(|| receiver.handle(&job.request)))
                .unwrap_or_else(|_| {
                    note!(
                        "a worker panicked on {} {}",
                        job.request.method,
                        job.request.target
                    );
                    (
                        StatusCode::INTERNAL_SERVER_ERROR,
                        json_err("the receiver failed on this request; try again"),
                    )
                });
        let allow = receiver.allow_origin(&job.request);
        drop(job.request);
        answer(&job.stream, status, &body, allow.as_deref());
    }
}

fn spawn_worker(
    i: usize,
    queue: Arc<Mutex<Queue<Job>>>,
    receiver: Arc<Receiver>,
    in_use: Arc<InUse>,
) -> std::io::Result<std::thread::JoinHandle<()>> {
    std::thread::Builder::new()
        .name(format!("upload-{i}"))
        .spawn(move || work(&queue, &receiver, &in_use))
}

/// Serves until the listener fails. `ready` is told the bound address once listening.
pub fn run(
    receiver: Receiver,
    listen: Listen,
    ready: impl FnOnce(std::net::SocketAddr),
) -> Result<(), ReceiverError> {
    super::log::guard_std_fds();
    let swept = super::files::sweep_temporary(&receiver.dir);
    if swept > 0 {
        note!("removed {swept} unfinished writes left by an earlier receiver");
    }
    let listener = std::net::TcpListener::bind((listen.host.as_str(), listen.port))?;
    ready(listener.local_addr()?);
    let max_in_flight = WORKERS + QUEUE;
    let limits = Limits {
        max_body: listen.max_body,
        max_head: 16 << 10,
        max_headers: 64,
        grace: listen.grace,
        min_rate: listen.min_rate,
        // Descriptors kept free for the workers' files and the process itself.
        max_connections: open_file_limit()
            .saturating_sub(64 + 4 * WORKERS)
            .clamp(16, 8192),
        // Room for a few of the largest bodies at once, and many small ones.
        buffer_budget: (4 * listen.max_body).max(256 << 20),
        max_in_flight,
    };
    let receiver = Arc::new(receiver);
    let in_use = Arc::new(InUse::default());
    let (tx, rx) = std::sync::mpsc::sync_channel::<Job>(max_in_flight);
    let queue = Arc::new(Mutex::new(rx));
    let mut workers = Vec::new();
    for i in 0..WORKERS {
        workers.push(spawn_worker(
            i,
            queue.clone(),
            receiver.clone(),
            in_use.clone(),
        )?);
    }
    let front = in_use.clone();
    std::thread::Builder::new()
        .name("supervisor".into())
        .spawn(move || {
            loop {
                std::thread::sleep(Duration::from_secs(1));
                for (i, w) in workers.iter_mut().enumerate() {
                    if w.is_finished()
                        && let Ok(fresh) =
                            spawn_worker(i, queue.clone(), receiver.clone(), in_use.clone())
                    {
                        note!("worker {i} ended; replaced");
                        *w = fresh;
                    }
                }
            }
        })?;
    http::serve(listener, limits, Endpoint::route, tx, front)?;
    Ok(())
}
