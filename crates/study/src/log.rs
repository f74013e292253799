//! A session as the receiver keeps it: an append-only log of JSON lines, one per accepted
//! piece, so that storing a piece writes what the piece added and nothing else.
//!
//! Contract: the first line holds the session's header (a [`Session`] without episodes,
//! answers or snapshots); every later line holds the items one piece added, and a header
//! when the piece changed it (a time set, the browser described, another visit). Lines end
//! in '\n'; a last line without one is a write a crash cut short, and is left out when the
//! log is read (and cut off by [`read_log`]'s caller before it appends). Reading a log
//! merges its lines with [`super::merge`]'s rules in one pass, so the result is the session
//! the pieces make, checked as a parsed record is.

use serde::{Deserialize, Serialize};

use super::StudyError;
use super::merge::merge;
use super::record::{Answers, CopilotSnapshot, EpisodeLog, Session};

/// One line of a session log.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LogLine {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub header: Option<Session>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub episodes: Vec<EpisodeLog>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub answers: Vec<Answers>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub copilots: Vec<CopilotSnapshot>,
    /// The receiver's clock when it stored the line (Unix ms): set by the receiver, never
    /// read from a piece, so a client cannot choose it. Absent in logs of older receivers.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub received_ms: Option<u64>,
}

impl LogLine {
    /// The line as written: compact JSON and its '\n'.
    pub fn to_line(&self) -> Vec<u8> {
        let mut v = serde_json::to_vec(self).expect("a log line serializes");
        v.push(b'\n');
        v
    }
}

/// The empty session a piece's header starts a log with: its items and its later times
/// cleared, as they arrive in pieces of their own.
pub fn empty_header(piece: &Session) -> Session {
    let mut h = piece.header();
    h.answers.clear();
    h.consented_at = None;
    h.instructed_at = None;
    h.completed_at = None;
    h.environment = None;
    h
}

/// A log read back: the merged session and how many bytes at its end are a torn line.
pub struct ReadLog {
    pub session: Session,
    /// Bytes after the last '\n' (a write cut short); 0 for a whole log.
    pub torn: usize,
    /// Each line's arrival, in order.
    pub arrivals: Vec<Arrival>,
}

/// When the receiver stored a line, and the ticks of play its episodes hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Arrival {
    pub received_ms: Option<u64>,
    pub ticks: u64,
}

/// Pieces that came faster than their episodes could be played.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "its pieces came faster than they could be played: {played_s:.1} s of play arrived in {took_s:.1} s"
)]
pub struct TooFast {
    pub played_s: f64,
    pub took_s: f64,
}

/// Whether a log's pieces came no faster than they could have been played: by each stamped
/// line, the play its episodes and every earlier line's hold (at `fps` ticks a second) must
/// fit, at `fraction` of real time, into the time since the first stamped line. A person's
/// pieces pass (the page sends each episode as it ends, and plays in real time with pauses
/// between); a program that flies the simulator and sends a whole study's pieces in seconds
/// does not. Lines without a stamp (an older receiver's) are counted but not timed. The
/// error says where the pieces ran ahead of play.
pub fn paced(arrivals: &[Arrival], fps: u32, fraction: f64) -> Result<(), TooFast> {
    let ms_per_tick = 1e3 / f64::from(fps.max(1));
    // (when, ticks so far): the first line's own episodes were played before it came.
    let mut first: Option<(u64, u64)> = None;
    let mut ticks = 0u64;
    for a in arrivals {
        ticks += a.ticks;
        let Some(at) = a.received_ms else { continue };
        let (start, base) = *first.get_or_insert((at, ticks));
        let played_ms = (ticks - base) as f64 * ms_per_tick;
        let took_ms = at.saturating_sub(start) as f64;
        if took_ms < played_ms * fraction {
            return Err(TooFast {
                played_s: played_ms / 1e3,
                took_s: took_ms / 1e3,
            });
        }
    }
    Ok(())
}

/// Reads a session log (see the module contract).
pub fn read_log(text: &str) -> Result<ReadLog, StudyError> {
    let whole = text.rfind('\n').map_or(0, |i| i + 1);
    let torn = text.len() - whole;
    let mut lines = text[..whole].lines().enumerate();
    let bad = |i: usize, m: String| StudyError::Record(format!("session log line {}: {m}", i + 1));
    let (_, first) = lines
        .next()
        .ok_or_else(|| StudyError::Record("the session log is empty".into()))?;
    let first: LogLine = serde_json::from_str(first).map_err(|e| bad(0, e.to_string()))?;
    let arrival = |l: &LogLine| Arrival {
        received_ms: l.received_ms,
        ticks: l.episodes.iter().map(|e| u64::from(e.length)).sum(),
    };
    let mut arrivals = vec![arrival(&first)];
    let mut base = first
        .header
        .ok_or_else(|| bad(0, "the first line has no header".into()))?;
    // Every item into one piece, merged once: a log of n lines costs n, not n squared.
    let mut all = base.clone();
    all.episodes.extend(first.episodes);
    all.answers.extend(first.answers);
    all.copilots.extend(first.copilots);
    for (i, line) in lines {
        let l: LogLine = serde_json::from_str(line).map_err(|e| bad(i, e.to_string()))?;
        arrivals.push(arrival(&l));
        if let Some(h) = l.header {
            super::merge::same_session(&base, &h).map_err(|e| bad(i, e.to_string()))?;
            super::merge::fill_header(&mut all, &h);
        }
        all.episodes.extend(l.episodes);
        all.answers.extend(l.answers);
        all.copilots.extend(l.copilots);
    }
    base.answers.clear();
    merge(&mut base, all)?;
    Ok(ReadLog {
        session: base,
        torn,
        arrivals,
    })
}

/// The sessions in a stored file, each with the arrivals of its log's lines: a receiver's
/// session log (`.jsonl`), a jsPsych data export of the plugin's timeline
/// ([`super::jspsych`]), else an export (one session or a list; no arrivals).
pub fn parse_stored(name: &str, text: &str) -> Result<Vec<(Session, Vec<Arrival>)>, StudyError> {
    if name.ends_with(".jsonl") {
        let log = read_log(text)?;
        Ok(vec![(log.session, log.arrivals)])
    } else if super::jspsych::is_export(text) {
        Ok(super::jspsych::sessions(text)?
            .into_iter()
            .map(|s| (s, Vec::new()))
            .collect())
    } else {
        Ok(super::record::parse_export(text)?
            .into_iter()
            .map(|s| (s, Vec::new()))
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::session;

    /// A bot built on our own simulator got the withheld completion code in about 4.5 s:
    /// a whole study's pieces, sent as fast as they were made, passed every check.
    #[test]
    fn pieces_faster_than_play_are_not_paced_and_a_persons_are() {
        let at = |ms: u64, ticks: u64| Arrival {
            received_ms: Some(ms),
            ticks,
        };
        // 50 Hz: 500 ticks are 10 s of play.
        let person = [at(0, 0), at(10_500, 500), at(22_000, 500), at(23_000, 0)];
        assert_eq!(paced(&person, 50, 0.8), Ok(()));
        let bot = [at(0, 0), at(200, 500), at(400, 500), at(500, 0)];
        let e = paced(&bot, 50, 0.8).unwrap_err().to_string();
        assert!(e.contains("10.0 s of play arrived in 0.2 s"), "{e}");
        // Pieces a page kept while offline may come late in a burst; what counts is that
        // the play fits into the time since the first piece, so a bot takes a person's time.
        let offline = [at(0, 0), at(10_000, 500), at(30_000, 500), at(30_100, 500)];
        assert_eq!(paced(&offline, 50, 0.8), Ok(()));
        let early = [at(0, 0), at(10_000, 500), at(12_000, 500)];
        assert!(paced(&early, 50, 0.8).is_err());
        // The first line's own episodes were played before it came; unstamped lines (an
        // older receiver's) are counted, not timed.
        let older = [
            Arrival {
                received_ms: None,
                ticks: 500,
            },
            at(50_000, 500),
            at(60_000, 500),
        ];
        assert_eq!(paced(&older, 50, 0.8), Ok(()));
    }

    fn log_of(s: &Session) -> Vec<u8> {
        let mut out = LogLine {
            header: Some(empty_header(s)),
            ..LogLine::default()
        }
        .to_line();
        for e in &s.episodes {
            out.extend(
                LogLine {
                    episodes: vec![e.clone()],
                    ..LogLine::default()
                }
                .to_line(),
            );
        }
        let mut last = s.header();
        last.answers.clear();
        out.extend(
            LogLine {
                header: Some(last),
                answers: s.answers.clone(),
                ..LogLine::default()
            }
            .to_line(),
        );
        out
    }

    #[test]
    fn a_log_reads_back_as_its_session_and_a_torn_line_is_left_out() {
        let mut s = session("L1", 1, 2);
        s.consented_at = Some("t".into());
        let log = log_of(&s);
        let back = read_log(std::str::from_utf8(&log).unwrap()).unwrap();
        assert_eq!(back.torn, 0);
        assert!(back.session == s, "the log's session differs");
        let mut cut = log.clone();
        cut.extend_from_slice(b"{\"episodes\":[{\"stu");
        let back = read_log(std::str::from_utf8(&cut).unwrap()).unwrap();
        assert_eq!(back.torn, 18);
        assert!(back.session == s);
    }

    #[test]
    fn a_log_line_of_another_session_is_refused() {
        let s = session("L1", 1, 1);
        let mut log = log_of(&s);
        let mut other = empty_header(&s);
        other.token = Some("0".repeat(32));
        log.extend(
            LogLine {
                header: Some(other),
                ..LogLine::default()
            }
            .to_line(),
        );
        assert!(read_log(std::str::from_utf8(&log).unwrap()).is_err());
    }
}
