//! Pieces of one session, sent as the study goes (the page's incremental upload), merged
//! back into one record: by the receiver as they arrive, and by anyone holding several
//! copies of a session.
//!
//! Contract: a piece is a session record holding any subset of the session's episodes,
//! answers and copilot snapshots, with the session's header. Merging is idempotent (a piece
//! sent twice, or an item already present with the same content, changes nothing) and never
//! loses or replaces what is stored: a piece whose header names another session or other
//! settings, or which holds an item whose key is already stored with other content, is
//! refused whole and nothing of it is applied. Items are keyed by (block, episode) for
//! episodes, the block a questionnaire followed for answers, and the block for snapshots;
//! the merged record keeps them in plan order and passes [`Session::check`].

use std::collections::{BTreeMap, BTreeSet};

use super::StudyError;
use super::record::Session;

/// What a merge added.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Merged {
    pub episodes_added: usize,
    pub answers_added: usize,
    pub copilots_added: usize,
    /// Items of the piece that were already stored, with the same content.
    pub already_stored: usize,
    /// A time, the browser's description or the visit count was new.
    pub header_updated: bool,
}

impl Merged {
    /// Whether the merged record differs from the one merged into.
    pub fn changed(&self) -> bool {
        self.header_updated || self.episodes_added + self.answers_added + self.copilots_added > 0
    }
}

fn conflict(m: String) -> StudyError {
    StudyError::Record(format!("the piece does not fit the stored session: {m}"))
}

/// The items of a piece that `stored` lacks, keyed by `key`; an item stored (or repeated in
/// the piece) under its key with other content refuses the piece, one stored alike counts in
/// `already_stored`. Indexed by key, so a merge costs the piece's items times a logarithm,
/// never the session's size times the piece's.
fn new_items<T: PartialEq, K: Ord + Copy>(
    stored: &[T],
    piece: Vec<T>,
    key: impl Fn(&T) -> K,
    name: impl Fn(K) -> String,
    merged: &mut Merged,
) -> Result<Vec<T>, StudyError> {
    let index: BTreeMap<K, usize> = stored
        .iter()
        .enumerate()
        .map(|(i, s)| (key(s), i))
        .collect();
    let mut fresh: Vec<T> = Vec::new();
    let mut fresh_keys = BTreeSet::new();
    for item in piece {
        let k = key(&item);
        match index.get(&k) {
            Some(&i) if stored[i] == item => merged.already_stored += 1,
            Some(_) => {
                return Err(conflict(format!(
                    "{} is stored with other content",
                    name(k)
                )));
            }
            None if !fresh_keys.insert(k) => {
                return Err(conflict(format!("{} appears twice in it", name(k))));
            }
            None => fresh.push(item),
        }
    }
    Ok(fresh)
}

/// Whether `piece` has the header of the session `base` records: the same session (id and
/// token), study settings, participant, number, order and start. Only such a piece may add
/// to it.
pub fn same_session(base: &Session, piece: &Session) -> Result<(), StudyError> {
    let same = |what: &str, equal: bool| {
        if equal {
            Ok(())
        } else {
            Err(conflict(format!("its {what} differs")))
        }
    };
    same("session id", base.session_id == piece.session_id)?;
    same("session token", base.token == piece.token)?;
    same("study settings", base.study == piece.study)?;
    same("participant", base.participant == piece.participant)?;
    same(
        "participant number",
        base.participant_number == piece.participant_number,
    )?;
    same("condition order", base.order == piece.order)?;
    same("start time", base.started_at == piece.started_at)
}

/// What a later copy of a session's header adds to `into`: times are set once (a later
/// piece fills what an earlier one did not have yet), the browser is described once, and
/// visits only count up. Returns whether anything changed.
pub fn fill_header(into: &mut Session, from: &Session) -> bool {
    let mut changed = false;
    for (mine, theirs) in [
        (&mut into.consented_at, &from.consented_at),
        (&mut into.instructed_at, &from.instructed_at),
        (&mut into.completed_at, &from.completed_at),
    ] {
        if mine.is_none() && theirs.is_some() {
            mine.clone_from(theirs);
            changed = true;
        }
    }
    if into.environment.is_none() && from.environment.is_some() {
        into.environment.clone_from(&from.environment);
        changed = true;
    }
    if from.visits > into.visits {
        into.visits = from.visits;
        changed = true;
    }
    changed
}

/// Merges `piece` into `base` (see the module contract).
pub fn merge(base: &mut Session, mut piece: Session) -> Result<Merged, StudyError> {
    same_session(base, &piece)?;
    let mut merged = Merged::default();
    // Check every item first, so that a refused piece applies nothing.
    let new_episodes = new_items(
        &base.episodes,
        std::mem::take(&mut piece.episodes),
        |e| (e.block, e.episode),
        |(b, e)| format!("block {b} episode {e}"),
        &mut merged,
    )?;
    let new_answers = new_items(
        &base.answers,
        std::mem::take(&mut piece.answers),
        |a| a.after_block,
        |b| match b {
            Some(b) => format!("the answers after block {b}"),
            None => "the answers after the last block".into(),
        },
        &mut merged,
    )?;
    let new_copilots = new_items(
        &base.copilots,
        std::mem::take(&mut piece.copilots),
        |c| c.block,
        |b| format!("the copilot after block {b}"),
        &mut merged,
    )?;
    let mut out = base.clone();
    merged.episodes_added = new_episodes.len();
    merged.answers_added = new_answers.len();
    merged.copilots_added = new_copilots.len();
    out.episodes.extend(new_episodes);
    out.answers.extend(new_answers);
    out.copilots.extend(new_copilots);
    out.episodes.sort_by_key(|e| (e.block, e.episode));
    // The final questionnaire (no block) last.
    out.answers
        .sort_by_key(|a| a.after_block.map_or((1, 0), |b| (0, b)));
    out.copilots.sort_by_key(|c| c.block);
    merged.header_updated = fill_header(&mut out, &piece);
    out.check()?;
    *base = out;
    Ok(merged)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::session;
    use crate::record::Answers;

    /// A finished session: real episodes, a questionnaire after a block and at the end.
    fn session_with(n: u32) -> Session {
        let mut s = session("M1", 1, n);
        for after_block in [Some(1), None] {
            s.answers.push(Answers {
                after_block,
                condition: None,
                at: "2026-12-13T10:05:00Z".into(),
                likert: [("helpful".to_string(), 5)].into_iter().collect(),
                text: Default::default(),
            });
        }
        s.completed_at = Some("2026-12-13T10:30:00Z".into());
        s
    }

    fn pieces_of(s: &Session) -> Vec<Session> {
        let mut head = s.header();
        head.answers.clear();
        head.completed_at = None;
        let mut out = vec![head.clone()];
        for e in &s.episodes {
            let mut p = head.clone();
            p.episodes.push(e.clone());
            out.push(p);
        }
        for a in &s.answers {
            let mut p = head.clone();
            p.answers.push(a.clone());
            out.push(p);
        }
        for c in &s.copilots {
            let mut p = head.clone();
            p.copilots.push(c.clone());
            out.push(p);
        }
        let mut last = head;
        last.completed_at = s.completed_at.clone();
        out.push(last);
        out
    }

    #[test]
    fn pieces_in_any_order_and_twice_merge_back_into_the_session() {
        let whole = session_with(2);
        let mut pieces = pieces_of(&whole);
        pieces.reverse();
        let mut base = pieces[0].clone();
        base.episodes.clear();
        for p in pieces.iter().chain(pieces.iter()) {
            merge(&mut base, p.clone()).unwrap();
        }
        assert_eq!(base.episodes, whole.episodes);
        assert_eq!(base.answers, whole.answers);
        assert_eq!(base.completed_at, whole.completed_at);
        let again = merge(&mut base, whole.clone()).unwrap();
        assert_eq!(
            again.already_stored,
            whole.episodes.len() + whole.answers.len() + whole.copilots.len()
        );
        assert_eq!(again.episodes_added, 0);
    }

    #[test]
    fn a_piece_with_a_changed_episode_is_refused_whole() {
        let whole = session_with(2);
        let mut base = whole.header();
        base.episodes.push(whole.episodes[0].clone());
        let before = base.clone();
        let mut piece = whole.header();
        piece.episodes.push(whole.episodes[1].clone());
        let mut changed = whole.episodes[0].clone();
        changed.success = !changed.success;
        piece.episodes.push(changed);
        let e = merge(&mut base, piece).unwrap_err().to_string();
        assert!(e.contains("other content"), "{e}");
        assert!(base == before, "a refused piece changed the stored session");
    }

    #[test]
    fn a_piece_of_another_session_or_other_settings_is_refused() {
        let whole = session_with(1);
        let mut base = whole.header();
        let mut other = whole.header();
        other.study.alpha = 0.9;
        assert!(merge(&mut base, other).is_err());
        let mut other = whole.header();
        other.participant_number += 1;
        assert!(merge(&mut base, other).is_err());
        assert!(base == whole.header());
    }
}
