//! Counterbalancing numbers: the same participant always gets the same number back, and new
//! participants draw theirs from shuffled blocks, so that every order fills evenly and no
//! client can steer which order the next participant gets.
//!
//! Contract: numbers are handed out a block at a time, a block being one number per
//! distinct condition order (the study's period). Within the lowest block that still has
//! numbers left, a new participant draws one of them uniformly at random, from a generator
//! seeded by the operating system. Nothing answered reveals a counter, so a client that
//! asks many times learns only its own draws. Every number is appended to
//! `DIR/STUDY/assignments.tsv` and synced before it is answered, one line each:
//! `number<TAB>participant<TAB>checksum`, the checksum being FNV-1a of the first two fields.
//! A line whose checksum fails (a torn write) is skipped with a log line, and a torn last
//! line is cut off before anything is appended, so it can never swallow the next one.

use std::collections::{BTreeSet, HashMap};
use std::path::Path;
use std::sync::Mutex;

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use super::ReceiverError;
use super::files::{append_synced, fnv1a, study_dir, sync_dir, truncate};
use super::log::note;

struct Numbers {
    by_participant: HashMap<String, u64>,
    used: BTreeSet<u64>,
}

/// The numbers handed out, per study.
pub struct Assignments {
    studies: Mutex<HashMap<String, Numbers>>,
    rng: Mutex<Pcg64>,
}

impl Assignments {
    /// Draws seeded by the operating system's generator (what a receiver uses).
    pub fn new() -> Result<Assignments, ReceiverError> {
        let mut seed = [0u8; 32];
        getrandom::fill(&mut seed)
            .map_err(|e| ReceiverError::Io(std::io::Error::other(e.to_string())))?;
        Ok(Assignments::with_rng(Pcg64::from_seed(seed)))
    }

    /// Draws from a given generator (tests, and simulations of an attacker).
    pub fn with_rng(rng: Pcg64) -> Assignments {
        Assignments {
            studies: Mutex::new(HashMap::new()),
            rng: Mutex::new(rng),
        }
    }

    /// Reads every study's assignments under `dir` now, cutting torn last lines off, so
    /// that a receiver starts repaired (rather than at its first `/assign` of a study).
    pub fn repair_all(&self, dir: &Path) -> Result<(), ReceiverError> {
        let mut all = self.studies.lock().unwrap_or_else(|p| p.into_inner());
        for e in std::fs::read_dir(dir)?.filter_map(Result::ok) {
            let path = e.path().join("assignments.tsv");
            let study = e.file_name().to_string_lossy().into_owned();
            if path.is_file() && !all.contains_key(&study) {
                all.insert(study, load(&path)?);
            }
        }
        Ok(())
    }

    /// The participant's number: the one handed out before, else a new draw. `period` is
    /// the study's count of distinct orders (see the module contract).
    pub fn number(
        &self,
        dir: &Path,
        study: &str,
        participant: &str,
        period: u64,
    ) -> Result<u64, ReceiverError> {
        let mut all = self.studies.lock().unwrap_or_else(|p| p.into_inner());
        let sub = study_dir(dir, study)?;
        let path = sub.join("assignments.tsv");
        if !all.contains_key(study) {
            all.insert(study.to_string(), load(&path)?);
        }
        let m = all.get_mut(study).expect("loaded above");
        if let Some(n) = m.by_participant.get(participant) {
            return Ok(*n);
        }
        let period = period.max(1);
        let mut block = 0;
        while (block * period..(block + 1) * period).all(|n| m.used.contains(&n)) {
            block += 1;
        }
        let free: Vec<u64> = (block * period..(block + 1) * period)
            .filter(|n| !m.used.contains(n))
            .collect();
        let n = {
            let mut rng = self.rng.lock().unwrap_or_else(|p| p.into_inner());
            free[rng.random_range(0..free.len())]
        };
        append_synced(&path, line(n, participant).as_bytes())?;
        sync_dir(&sub)?;
        m.by_participant.insert(participant.to_string(), n);
        m.used.insert(n);
        Ok(n)
    }
}

fn line(n: u64, participant: &str) -> String {
    let body = format!("{n}\t{}", escape(participant));
    format!("{body}\t{:016x}\n", fnv1a(&body))
}

/// Reads a study's assignments, cutting off a torn last line.
fn load(path: &Path) -> Result<Numbers, ReceiverError> {
    let mut m = Numbers {
        by_participant: HashMap::new(),
        used: BTreeSet::new(),
    };
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(m),
        Err(e) => return Err(e.into()),
    };
    let whole = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
    if whole < bytes.len() {
        note!(
            "{}: cut off a torn last line of {} bytes",
            path.display(),
            bytes.len() - whole
        );
        truncate(path, whole as u64)?;
    }
    for (i, l) in String::from_utf8_lossy(&bytes[..whole]).lines().enumerate() {
        let parsed = l.rsplit_once('\t').and_then(|(body, sum)| {
            (u64::from_str_radix(sum, 16).ok() == Some(fnv1a(body)))
                .then_some(body)?
                .split_once('\t')
                .and_then(|(n, p)| Some((n.parse::<u64>().ok()?, unescape(p))))
        });
        match parsed {
            Some((n, p)) => {
                m.by_participant.insert(p, n);
                m.used.insert(n);
            }
            None => note!(
                "{}: line {} fails its checksum (a torn write); skipped",
                path.display(),
                i + 1
            ),
        }
    }
    Ok(m)
}

fn escape(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('\t', "\\t")
        .replace('\n', "\\n")
        .replace('\r', "\\r")
}

fn unescape(s: &str) -> String {
    let mut out = String::new();
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\\' {
            match chars.next() {
                Some('t') => out.push('\t'),
                Some('n') => out.push('\n'),
                Some('r') => out.push('\r'),
                Some(o) => out.push(o),
                None => {}
            }
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("sa-assign-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn every_block_of_numbers_fills_before_the_next_and_numbers_are_remembered() {
        let dir = temp("blocks");
        let a = Assignments::with_rng(Pcg64::seed_from_u64(1));
        let numbers: Vec<u64> = (0..24)
            .map(|i| a.number(&dir, "s", &format!("P{i}"), 6).unwrap())
            .collect();
        for (b, chunk) in numbers.chunks(6).enumerate() {
            let mut c = chunk.to_vec();
            c.sort_unstable();
            assert_eq!(c, (6 * b as u64..6 * b as u64 + 6).collect::<Vec<_>>());
        }
        assert_ne!(
            numbers[..6],
            [0, 1, 2, 3, 4, 5],
            "drawn in turn, not shuffled"
        );
        assert_eq!(a.number(&dir, "s", "P3", 6).unwrap(), numbers[3]);
        let again = Assignments::with_rng(Pcg64::seed_from_u64(2));
        assert_eq!(again.number(&dir, "s", "P3", 6).unwrap(), numbers[3]);
        assert!(again.number(&dir, "s", "NEW", 6).unwrap() >= 24);
    }

    /// A crash mid-append once left a line without its newline, and the next participant's
    /// line joined it: both numbers were lost on restart.
    #[test]
    fn a_torn_line_never_swallows_the_next_participant() {
        let dir = temp("torn");
        let a = Assignments::with_rng(Pcg64::seed_from_u64(3));
        let first = a.number(&dir, "s", "P0", 6).unwrap();
        let path = dir.join("s/assignments.tsv");
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap();
        std::io::Write::write_all(&mut f, b"4\tP9\t00ab").unwrap();
        drop(f);
        let b = Assignments::with_rng(Pcg64::seed_from_u64(4));
        b.repair_all(&dir).unwrap();
        assert!(
            std::fs::read(&path).unwrap().ends_with(b"\n"),
            "the torn line is cut off at start"
        );
        let next = b.number(&dir, "s", "P1", 6).unwrap();
        let c = Assignments::with_rng(Pcg64::seed_from_u64(5));
        assert_eq!(c.number(&dir, "s", "P0", 6).unwrap(), first);
        assert_eq!(
            c.number(&dir, "s", "P1", 6).unwrap(),
            next,
            "P1's number was lost"
        );
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(text.lines().count(), 2, "{text}");
        assert!(!text.contains("P9"));
    }

    /// An attacker once kept the next number at 0 mod 6 by asking /assign in turn, and put
    /// 13 of 24 real participants on order 0 with 787 requests. Now it sees only its own
    /// draws, and the receiver's rate limit lets one address ask only a few times between
    /// two participants (2 here). The best it can do is hold the rest of a block so that
    /// what is left is the 0: real participants' orders stay near balance.
    #[test]
    fn a_client_asking_between_real_participants_cannot_steer_their_orders() {
        let dir = temp("steer");
        let a = Assignments::with_rng(Pcg64::seed_from_u64(6));
        let mut real_zero = 0;
        let mut fake = 0;
        let mut held: BTreeSet<u64> = BTreeSet::new();
        for i in 0..24 {
            for _ in 0..2 {
                // Stop once it holds the block's five others: the 0 is all that is left.
                let block = held.last().map_or(0, |n| n / 6);
                if (1..6).all(|k| held.contains(&(block * 6 + k))) {
                    break;
                }
                held.insert(a.number(&dir, "s", &format!("X{fake}"), 6).unwrap());
                fake += 1;
            }
            if a.number(&dir, "s", &format!("P{i}"), 6)
                .unwrap()
                .is_multiple_of(6)
            {
                real_zero += 1;
            }
        }
        assert!(fake > 0);
        assert!(
            real_zero <= 8,
            "{real_zero} of 24 real participants on order 0"
        );
    }
}
