//! Sessions merged from their pieces: one append-only log per session
//! (`DIR/STUDY/sessions/PARTICIPANT-HASH-TOKEN.jsonl`, see [`sa_study::log`]), and an
//! index in memory of what each log holds.
//!
//! Contract: a session is its (study, participant, token): a piece with another token is
//! another session, so a stranger who knows a participant id cannot add to, replace or
//! pre-claim that participant's session. A piece is checked against the index (its header
//! against the session's, each item against the item stored under its key, by a hash of its
//! content) and refused whole on any conflict; what it adds is appended as one line and
//! synced before the caller answers. Storing a piece costs what the piece holds, never what
//! the session holds. Each session has its own lock; pieces of different sessions never
//! wait for each other. A torn last line (a crash mid-append) is cut off when the log is
//! first opened.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::hash::{Hash, Hasher};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};

use super::ReceiverError;
use super::files::{append_synced, study_dir, truncate};
use super::limits::Usage;
use super::log::note;
use sa_study::Session;
use sa_study::log::{Arrival, LogLine, empty_header, read_log};
use sa_study::merge::{fill_header, same_session};
use sa_study::plan::Plan;
use sa_study::record::file_safe;

#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Key {
    Episode(usize, u32),
    Answers(Option<usize>),
    Copilot(usize),
}

/// What the index knows of one session's log.
struct Open {
    path: PathBuf,
    /// Whether the log has been read into this index (done under the session's own lock).
    loaded: bool,
    /// The merged header (no items); `None` before the first line is written.
    header: Option<Session>,
    items: HashMap<Key, u64>,
    episodes_per_block: BTreeMap<usize, u32>,
    answered: BTreeSet<Option<usize>>,
    copilots: usize,
    /// Each line's arrival, as [`read_log`] gives them.
    arrivals: Vec<Arrival>,
    /// Whether the session's episodes check out ([`sa_study::verify::episodes_check_out`]),
    /// once asked: cleared when an item is added or the session is marked complete, and
    /// kept when a piece changes only the rest of the header (another visit), so a stream
    /// of such pieces costs a line each and no replay.
    checked_out: Option<bool>,
}

/// What storing a piece did.
pub struct Stored {
    pub added: usize,
    pub already_stored: usize,
    pub episodes: usize,
    pub answers: usize,
    pub copilots: usize,
    /// Every planned episode and questionnaire is stored and the page said it finished.
    pub complete: bool,
}

/// The index of every session log opened since the receiver started.
#[derive(Default)]
pub struct Sessions {
    open: Mutex<HashMap<PathBuf, Arc<Mutex<Open>>>>,
    /// Whole-log replays run so far (the costly half of a verdict).
    replays: AtomicUsize,
}

/// Sessions kept in the index before idle ones are dropped (they reopen from disk).
const MAX_OPEN: usize = 4096;

fn content_hash<T: serde::Serialize>(item: &T) -> u64 {
    let mut h = std::collections::hash_map::DefaultHasher::new();
    serde_json::to_vec(item)
        .expect("a record serializes")
        .hash(&mut h);
    h.finish()
}

/// The receiver's clock in Unix ms, stamped on each line it stores (the pieces' pace).
fn now_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// Where a session's log lives.
pub fn log_path(dir: &Path, s: &Session) -> Result<PathBuf, ReceiverError> {
    let token = s
        .token
        .as_deref()
        .ok_or_else(|| ReceiverError::Refused("the piece has no session token".into()))?;
    let sub = study_dir(dir, &s.study.id)?.join("sessions");
    std::fs::create_dir_all(&sub)?;
    Ok(sub.join(format!(
        "{}-{:016x}-{token}.jsonl",
        file_safe(&s.participant)
            .chars()
            .take(64)
            .collect::<String>(),
        super::files::fnv1a(&s.participant)
    )))
}

impl Open {
    fn new(path: PathBuf) -> Open {
        Open {
            path,
            loaded: false,
            header: None,
            items: HashMap::new(),
            episodes_per_block: BTreeMap::new(),
            answered: BTreeSet::new(),
            copilots: 0,
            arrivals: Vec::new(),
            checked_out: None,
        }
    }

    /// Reads the log into the index, once.
    fn load(&mut self) -> Result<(), ReceiverError> {
        if self.loaded {
            return Ok(());
        }
        let fresh = Open::read(self.path.clone())?;
        *self = fresh;
        self.loaded = true;
        Ok(())
    }

    fn read(path: PathBuf) -> Result<Open, ReceiverError> {
        let mut o = Open::new(path);
        o.loaded = true;
        let text = match std::fs::read_to_string(&o.path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(o),
            Err(e) => return Err(e.into()),
        };
        if text.is_empty() {
            return Ok(o);
        }
        let log = read_log(&text).map_err(|e| {
            ReceiverError::Io(std::io::Error::other(format!(
                "the stored {} does not read: {e}",
                o.path.display()
            )))
        })?;
        if log.torn > 0 {
            note!(
                "{}: cut off a torn last line of {} bytes",
                o.path.display(),
                log.torn
            );
            truncate(&o.path, (text.len() - log.torn) as u64)?;
        }
        let s = log.session;
        for e in &s.episodes {
            o.items
                .insert(Key::Episode(e.block, e.episode), content_hash(e));
            *o.episodes_per_block.entry(e.block).or_default() += 1;
        }
        for a in &s.answers {
            o.items.insert(Key::Answers(a.after_block), content_hash(a));
            o.answered.insert(a.after_block);
        }
        for c in &s.copilots {
            o.items.insert(Key::Copilot(c.block), content_hash(c));
            o.copilots += 1;
        }
        let mut h = s.header();
        h.answers.clear();
        o.header = Some(h);
        o.arrivals = log.arrivals;
        Ok(o)
    }

    fn complete(&self) -> bool {
        let Some(h) = &self.header else { return false };
        let plan = Plan::new(&h.study, h.participant_number);
        h.completed_at.is_some()
            && plan.blocks.iter().all(|b| {
                self.episodes_per_block.get(&b.index).copied().unwrap_or(0) == b.episodes
                    && (!b.questionnaire || self.answered.contains(&Some(b.index)))
            })
            && (h.study.final_questions.is_empty() || self.answered.contains(&None))
    }

    fn stored(&self, added: usize, already_stored: usize) -> Stored {
        Stored {
            added,
            already_stored,
            episodes: self.episodes_per_block.values().map(|&n| n as usize).sum(),
            answers: self.answered.len(),
            copilots: self.copilots,
            complete: self.complete(),
        }
    }
}

/// The header `base` becomes with what `piece` adds to it; `None` when nothing changes.
fn updated_header(base: &Session, piece: &Session) -> Option<Session> {
    let mut h = base.clone();
    fill_header(&mut h, piece).then_some(h)
}

impl Sessions {
    fn entry(&self, path: PathBuf) -> Result<Arc<Mutex<Open>>, ReceiverError> {
        let mut open = self.open.lock().unwrap_or_else(|p| p.into_inner());
        if let Some(o) = open.get(&path) {
            return Ok(o.clone());
        }
        if open.len() >= MAX_OPEN {
            open.retain(|_, o| Arc::strong_count(o) > 1);
        }
        // The log is read under the session's own lock, so other sessions wait only for
        // the table.
        let o = Arc::new(Mutex::new(Open::new(path.clone())));
        open.insert(path, o.clone());
        Ok(o)
    }

    /// Stores a piece (see the module contract), reserving its bytes in `usage` first.
    pub fn store(
        &self,
        dir: &Path,
        piece: Session,
        usage: &Usage,
    ) -> Result<Stored, ReceiverError> {
        let entry = self.entry(log_path(dir, &piece)?)?;
        let mut o = entry.lock().unwrap_or_else(|p| p.into_inner());
        o.load()?;
        let conflict = |m: String| ReceiverError::Conflict(m);
        if let Some(h) = &o.header {
            same_session(h, &piece).map_err(|e| conflict(e.to_string()))?;
        }
        let mut line = LogLine::default();
        let mut already = 0;
        let mut fresh = BTreeSet::new();
        let mut check = |key: Key, hash: u64, name: String| -> Result<bool, ReceiverError> {
            match o.items.get(&key) {
                Some(&h) if h == hash => {
                    already += 1;
                    Ok(false)
                }
                Some(_) => Err(conflict(format!(
                    "the piece does not fit the stored session: {name} is stored with other content"
                ))),
                None if !fresh.insert(key) => Err(conflict(format!(
                    "the piece does not fit the stored session: {name} appears twice in it"
                ))),
                None => Ok(true),
            }
        };
        let mut hashes = Vec::new();
        for e in &piece.episodes {
            let (k, h) = (Key::Episode(e.block, e.episode), content_hash(e));
            if check(k, h, format!("block {} episode {}", e.block, e.episode))? {
                line.episodes.push(e.clone());
                hashes.push((k, h));
            }
        }
        for a in &piece.answers {
            let (k, h) = (Key::Answers(a.after_block), content_hash(a));
            if check(k, h, format!("the answers after block {:?}", a.after_block))? {
                line.answers.push(a.clone());
                hashes.push((k, h));
            }
        }
        for c in &piece.copilots {
            let (k, h) = (Key::Copilot(c.block), content_hash(c));
            if check(k, h, format!("the copilot after block {}", c.block))? {
                line.copilots.push(c.clone());
                hashes.push((k, h));
            }
        }
        let first = o.header.is_none();
        line.header = match &o.header {
            None => Some(empty_header(&piece)),
            Some(h) => updated_header(h, &piece),
        };
        if first {
            // The first line's header starts empty; the piece's own times follow at once.
            if let Some(h) = line.header.as_ref().and_then(|h| updated_header(h, &piece)) {
                line.header = Some(h);
            }
        }
        let added = hashes.len();
        if added == 0 && line.header.is_none() {
            return Ok(o.stored(0, already));
        }
        line.received_ms = Some(now_ms());
        let arrival = Arrival {
            received_ms: line.received_ms,
            ticks: line.episodes.iter().map(|e| u64::from(e.length)).sum(),
        };
        let bytes = line.to_line();
        usage.reserve(&piece.study.id, bytes.len() as u64)?;
        if let Err(e) = append_synced(&o.path, &bytes) {
            usage.release(&piece.study.id, bytes.len() as u64);
            return Err(e.into());
        }
        for (k, h) in hashes {
            o.items.insert(k, h);
            match k {
                Key::Episode(b, _) => *o.episodes_per_block.entry(b).or_default() += 1,
                Key::Answers(b) => {
                    o.answered.insert(b);
                }
                Key::Copilot(_) => o.copilots += 1,
            }
        }
        let was_complete = o.header.as_ref().is_some_and(|h| h.completed_at.is_some());
        if let Some(h) = line.header {
            if added > 0 || (h.completed_at.is_some() && !was_complete) {
                o.checked_out = None;
            }
            o.header = Some(h);
        } else {
            o.checked_out = None;
        }
        o.arrivals.push(arrival);
        Ok(o.stored(added, already))
    }

    /// Whether the session a piece belongs to earned its code: every planned item stored
    /// and the session marked complete (from the index), then `cheap` on its header and its
    /// lines' arrivals, then `costly` on the whole session read from its log, whose answer
    /// is kept (see [`Open::checked_out`]). `false` for a session with nothing stored.
    pub fn verdict(
        &self,
        dir: &Path,
        piece: &Session,
        cheap: impl FnOnce(&Session, &[Arrival]) -> bool,
        costly: impl FnOnce(&Session) -> bool,
    ) -> Result<bool, ReceiverError> {
        let entry = self.entry(log_path(dir, piece)?)?;
        let mut o = entry.lock().unwrap_or_else(|p| p.into_inner());
        o.load()?;
        let Some(header) = o.header.as_ref().filter(|_| o.complete()) else {
            return Ok(false);
        };
        if !cheap(header, &o.arrivals) {
            return Ok(false);
        }
        if let Some(v) = o.checked_out {
            return Ok(v);
        }
        let text = std::fs::read_to_string(&o.path)?;
        let log =
            read_log(&text).map_err(|e| ReceiverError::Io(std::io::Error::other(e.to_string())))?;
        self.replays.fetch_add(1, Ordering::Relaxed);
        let v = costly(&log.session);
        o.checked_out = Some(v);
        Ok(v)
    }

    /// Whole-log replays run so far.
    pub fn replays(&self) -> usize {
        self.replays.load(Ordering::Relaxed)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::Cell;

    /// A header-only piece with `visits` + 1 once cleared the verdict, so each such piece
    /// (5 KB) forced a read and replay of the whole log (about 60 ms of CPU).
    #[test]
    fn a_header_only_piece_forces_no_replay_and_a_new_item_does() {
        let dir = tempfile::tempdir().unwrap();
        let usage = Usage::measure(dir.path(), u64::MAX / 4, u64::MAX / 4);
        let sessions = Sessions::default();
        let mut whole = sa_study::fixtures::finished("H1");
        whole.token = Some("0123456789abcdef0123456789abcdef".into());
        let last = whole.episodes.pop().unwrap();
        sessions.store(dir.path(), whole.clone(), &usage).unwrap();
        let costly = Cell::new(0);
        let ask = |piece: &Session| {
            sessions
                .verdict(
                    dir.path(),
                    piece,
                    |_, _| true,
                    |s| {
                        costly.set(costly.get() + 1);
                        sa_study::verify::episodes_check_out(s).is_ok()
                    },
                )
                .unwrap()
        };
        // Incomplete: answered from the index, no replay.
        assert!(!ask(&whole));
        assert_eq!(costly.get(), 0);
        let mut piece = whole.header();
        piece.answers.clear();
        piece.episodes.push(last);
        sessions.store(dir.path(), piece.clone(), &usage).unwrap();
        assert!(ask(&piece));
        assert!(ask(&piece));
        assert_eq!(costly.get(), 1, "asked twice, replayed once");
        for visits in 2..12 {
            let mut again = whole.header();
            again.answers.clear();
            again.visits = visits;
            let stored = sessions.store(dir.path(), again.clone(), &usage).unwrap();
            assert!(stored.complete);
            assert!(ask(&again));
        }
        assert_eq!(costly.get(), 1, "ten more visits, no replay");
        assert_eq!(sessions.replays(), 1);
        // After a restart the index is read again, and the first verdict replays once.
        let fresh = Sessions::default();
        let v = fresh
            .verdict(dir.path(), &piece, |_, a| a.len() == 12, |_| true)
            .unwrap();
        assert!(v, "the arrivals of every line are read back");
        assert_eq!(fresh.replays(), 1);
    }
}
