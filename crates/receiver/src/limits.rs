//! What one study, the whole disk and one client may take: disk quotas that are checked
//! before a byte is written, and token buckets per client address.
//!
//! Contract: [`Usage::reserve`] either accounts for the bytes about to be written, within
//! the study's quota and the total, or refuses them and accounts nothing. A client's bucket
//! holds at most `burst` requests and refills at `per_second`; an empty bucket refuses until
//! it refills. The buckets of clients that have gone quiet are dropped, so the table stays
//! small under many addresses.

use std::collections::HashMap;
use std::net::IpAddr;
use std::sync::Mutex;
use std::time::Instant;

use super::ReceiverError;

/// Bytes stored, per study and in all, against their quotas.
pub struct Usage {
    max_study: u64,
    max_total: u64,
    state: Mutex<(HashMap<String, u64>, u64)>,
}

impl Usage {
    /// Starts from what `dir` already holds.
    pub fn measure(dir: &std::path::Path, max_study: u64, max_total: u64) -> Usage {
        Usage {
            max_study,
            max_total,
            state: Mutex::new(super::files::usage(dir)),
        }
    }

    /// Accounts for `bytes` about to be written for `study`, or refuses them (507).
    pub fn reserve(&self, study: &str, bytes: u64) -> Result<(), ReceiverError> {
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let (per, total) = &mut *s;
        let used = per.get(study).copied().unwrap_or(0);
        if used + bytes > self.max_study {
            return Err(ReceiverError::Full(format!(
                "the study '{study}' has used its {} MiB on this receiver",
                self.max_study >> 20
            )));
        }
        if *total + bytes > self.max_total {
            return Err(ReceiverError::Full(format!(
                "the receiver has used its {} MiB",
                self.max_total >> 20
            )));
        }
        *per.entry(study.to_string()).or_insert(0) += bytes;
        *total += bytes;
        Ok(())
    }

    /// Gives back bytes that were reserved and then not written.
    pub fn release(&self, study: &str, bytes: u64) {
        let mut s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        let (per, total) = &mut *s;
        if let Some(u) = per.get_mut(study) {
            *u = u.saturating_sub(bytes);
        }
        *total = total.saturating_sub(bytes);
    }

    /// The studies that have stored anything.
    pub fn studies(&self) -> usize {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        s.0.len()
    }

    pub fn has(&self, study: &str) -> bool {
        let s = self.state.lock().unwrap_or_else(|p| p.into_inner());
        s.0.contains_key(study)
    }
}

/// Token buckets per client address.
pub struct RateLimit {
    burst: f64,
    per_second: f64,
    buckets: Mutex<HashMap<IpAddr, (f64, Instant)>>,
}

/// Buckets kept before the full ones are dropped.
const MAX_BUCKETS: usize = 4096;

impl RateLimit {
    pub fn new(burst: f64, per_second: f64) -> RateLimit {
        RateLimit {
            burst,
            per_second,
            buckets: Mutex::new(HashMap::new()),
        }
    }

    /// Takes one request from `who`'s bucket; false when it is empty.
    pub fn allow(&self, who: IpAddr, now: Instant) -> bool {
        let mut b = self.buckets.lock().unwrap_or_else(|p| p.into_inner());
        if b.len() >= MAX_BUCKETS {
            let (burst, rate) = (self.burst, self.per_second);
            b.retain(|_, (tokens, at)| {
                *tokens + now.saturating_duration_since(*at).as_secs_f64() * rate < burst
            });
        }
        let (tokens, at) = b.entry(who).or_insert((self.burst, now));
        *tokens = (*tokens + now.saturating_duration_since(*at).as_secs_f64() * self.per_second)
            .min(self.burst);
        *at = now;
        if *tokens >= 1.0 {
            *tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn a_bucket_refuses_past_its_burst_and_refills() {
        let r = RateLimit::new(3.0, 1.0);
        let (a, b): (IpAddr, IpAddr) = ("127.0.0.2".parse().unwrap(), "127.0.0.3".parse().unwrap());
        let t = Instant::now();
        assert!((0..3).all(|_| r.allow(a, t)));
        assert!(!r.allow(a, t), "a fourth request in the same instant");
        assert!(r.allow(b, t), "another client has its own bucket");
        assert!(r.allow(a, t + Duration::from_millis(1_100)));
        assert!(!r.allow(a, t + Duration::from_millis(1_200)));
    }

    #[test]
    fn quotas_refuse_without_accounting() {
        let dir = std::env::temp_dir().join(format!("sa-usage-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let u = Usage::measure(&dir, 100, 150);
        u.reserve("a", 60).unwrap();
        assert!(u.reserve("a", 60).is_err(), "past the study's quota");
        u.reserve("b", 80).unwrap();
        assert!(u.reserve("c", 20).is_err(), "past the total");
        u.release("b", 80);
        u.reserve("c", 20).unwrap();
        assert_eq!(u.studies(), 3);
    }
}
