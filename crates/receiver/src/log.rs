//! The receiver's log: one line per event on standard error.
//!
//! Contract: logging never panics and never stops a worker. `eprintln!` panics when standard
//! error cannot be written (a closed `| tee`, a restarted journald); here a failed write is
//! dropped and counted ([`dropped`]), and `/health` reports the count. [`guard_std_fds`]
//! keeps descriptors 0-2 open on `/dev/null` when the receiver was started with one closed,
//! so that no session file or socket is ever handed descriptor 2 and written to as a log.

use std::io::Write;
use std::sync::atomic::{AtomicU64, Ordering};

static DROPPED: AtomicU64 = AtomicU64::new(0);

/// Writes one line; a failure is counted, never raised.
pub fn line(args: std::fmt::Arguments<'_>) {
    let mut err = std::io::stderr().lock();
    if writeln!(err, "{args}").and_then(|()| err.flush()).is_err() {
        DROPPED.fetch_add(1, Ordering::Relaxed);
    }
}

/// Log lines that could not be written.
pub fn dropped() -> u64 {
    DROPPED.load(Ordering::Relaxed)
}

/// Fills descriptors 0, 1 and 2 with `/dev/null` where they are closed (each open takes the
/// lowest free descriptor), and leaves the rest alone.
pub fn guard_std_fds() {
    use std::os::fd::IntoRawFd;
    for _ in 0..3 {
        let Ok(f) = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .open("/dev/null")
        else {
            return;
        };
        let fd = f.into_raw_fd();
        if fd > 2 {
            // SAFETY: `fd` was just opened here and is owned by nothing else.
            drop(unsafe { <std::fs::File as std::os::fd::FromRawFd>::from_raw_fd(fd) });
            return;
        }
    }
}

/// `note!("...", args)`: a log line (see [`line`]).
macro_rules! note {
    ($($t:tt)*) => {
        $crate::log::line(format_args!($($t)*))
    };
}
pub(crate) use note;
