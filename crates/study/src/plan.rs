//! From a study and a participant to the sequence of blocks, and from what a session has
//! recorded to the stage the participant is at.
//!
//! Contract: the plan is a pure function of the study definition and the participant
//! number, so a reloaded page rebuilds the same plan; [`Plan::stage`] is a pure function of
//! the session record, so resuming is just reading the record back.

use serde::{Deserialize, Serialize};

use super::definition::{Condition, Counterbalance, StudyDef};

/// The number counterbalancing uses: an explicit number, else the participant id read as a
/// number (`7`, `P07`), else a stable hash of the id (FNV-1a, the same on every platform).
pub fn participant_number(id: &str, explicit: Option<u64>) -> u64 {
    if let Some(n) = explicit {
        return n;
    }
    let digits: String = id.chars().filter(char::is_ascii_digit).collect();
    let only_prefix = id.trim_start_matches(|c: char| c.is_ascii_alphabetic());
    if !digits.is_empty()
        && digits.len() <= 18
        && only_prefix.chars().all(|c| c.is_ascii_digit())
        && !only_prefix.is_empty()
    {
        return digits.parse().expect("at most 18 digits");
    }
    let mut h = sa_sim::hash::Fnv1a::default();
    h.bytes(id.as_bytes());
    h.finish()
}

/// Rows of a balanced Latin square over `n` items (Williams): every item appears once in
/// every position, and each ordered pair of neighbours appears equally often.
pub fn williams_rows(n: usize) -> Vec<Vec<usize>> {
    if n == 0 {
        return vec![];
    }
    // First row 0, 1, n-1, 2, n-2, ...
    let mut first = vec![0usize];
    let (mut lo, mut hi) = (1usize, n - 1);
    for j in 1..n {
        if j % 2 == 1 {
            first.push(lo);
            lo += 1;
        } else {
            first.push(hi);
            hi -= 1;
        }
    }
    let mut rows: Vec<Vec<usize>> = (0..n)
        .map(|r| first.iter().map(|&c| (c + r) % n).collect())
        .collect();
    if n % 2 == 1 {
        let mirrored: Vec<Vec<usize>> = rows
            .iter()
            .map(|r| r.iter().rev().copied().collect())
            .collect();
        rows.extend(mirrored);
    }
    rows
}

/// The condition order for a participant number.
pub fn order(def: &StudyDef, number: u64) -> Vec<Condition> {
    let c = &def.conditions;
    match def.counterbalance {
        Counterbalance::Fixed => c.clone(),
        Counterbalance::Alternate => {
            if number.is_multiple_of(2) {
                c.clone()
            } else {
                c.iter().rev().copied().collect()
            }
        }
        Counterbalance::Latin => {
            let rows = williams_rows(c.len());
            let row = &rows[(number % rows.len() as u64) as usize];
            row.iter().map(|&i| c[i]).collect()
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BlockKind {
    Practice,
    Test,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Block {
    pub index: usize,
    pub kind: BlockKind,
    pub condition: Condition,
    pub episodes: u32,
    /// Whether the block questionnaire follows it.
    pub questionnaire: bool,
}

/// Where the participant is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stage {
    Consent,
    Instructions,
    /// Playing (or about to play) `episode` of `block`.
    Block {
        block: usize,
        episode: u32,
    },
    /// The questionnaire after `block`, or the final one.
    Questionnaire {
        after_block: Option<usize>,
    },
    Complete,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub order: Vec<Condition>,
    pub blocks: Vec<Block>,
    seed: u64,
    /// What participant-facing text calls the copilot.
    pub copilot_name: String,
}

impl Plan {
    pub fn new(def: &StudyDef, number: u64) -> Plan {
        let order = order(def, number);
        let mut blocks = Vec::new();
        if def.practice_episodes > 0 {
            blocks.push(Block {
                index: 0,
                kind: BlockKind::Practice,
                condition: def.practice_condition,
                episodes: def.practice_episodes,
                questionnaire: false,
            });
        }
        for &c in &order {
            blocks.push(Block {
                index: blocks.len(),
                kind: BlockKind::Test,
                condition: c,
                episodes: def.episodes_per_condition,
                questionnaire: matches!(c, Condition::PilotCopilot | Condition::PilotIntervention)
                    && !def.block_questions.is_empty(),
            });
        }
        Plan {
            order,
            blocks,
            seed: def.seed,
            copilot_name: def.copilot_name.clone(),
        }
    }

    /// The test blocks, in order (what the progress count shows).
    pub fn test_blocks(&self) -> usize {
        self.blocks
            .iter()
            .filter(|b| b.kind == BlockKind::Test)
            .count()
    }

    /// The seed a block's games count episodes from: the same condition gets the same seeds
    /// for every participant whatever the order, so conditions are compared on equal
    /// ground; practice draws its own.
    pub fn block_seed(&self, block: &Block) -> u64 {
        let tag = match block.kind {
            BlockKind::Practice => 0x5052_4143,
            BlockKind::Test => 0x1000 + block.condition as u64,
        };
        self.seed ^ (tag << 20)
    }

    /// The seed of an episode (what the page's game draws for episode `episode` of a
    /// game seeded with [`Plan::block_seed`]).
    pub fn episode_seed(&self, block: &Block, episode: u32) -> u64 {
        sa_episode::episode::episode_seed(self.block_seed(block), episode)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::definition::StudyDef;

    fn def(counterbalance: Counterbalance) -> StudyDef {
        let mut d =
            StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json")).unwrap();
        d.counterbalance = counterbalance;
        // Three conditions (the paper's text's protocol, with a watch block; the first three of
        // Condition::ALL): the shipped study has two, as the authors ran it.
        d.conditions = Condition::ALL[..3].to_vec();
        d
    }

    #[test]
    fn williams_squares_are_balanced() {
        for n in 1..=6 {
            let rows = williams_rows(n);
            assert_eq!(rows.len(), if n % 2 == 1 { 2 * n } else { n });
            // Each item once per row and equally often in every position.
            for r in &rows {
                let mut s = r.clone();
                s.sort();
                assert_eq!(s, (0..n).collect::<Vec<_>>());
            }
            for pos in 0..n {
                for item in 0..n {
                    let count = rows.iter().filter(|r| r[pos] == item).count();
                    assert_eq!(count, rows.len() / n, "n={n} pos={pos} item={item}");
                }
            }
            // Each ordered neighbour pair equally often.
            if n > 1 {
                let mut pairs = std::collections::HashMap::new();
                for r in &rows {
                    for w in r.windows(2) {
                        *pairs.entry((w[0], w[1])).or_insert(0) += 1;
                    }
                }
                assert_eq!(pairs.len(), n * (n - 1), "n={n}");
                let first = *pairs.values().next().unwrap();
                assert!(pairs.values().all(|&c| c == first), "n={n}: {pairs:?}");
            }
        }
    }

    #[test]
    fn latin_order_cycles_with_the_participant_number() {
        let d = def(Counterbalance::Latin);
        let orders: Vec<_> = (0..6).map(|n| order(&d, n)).collect();
        // Three conditions: six distinct orders, then it repeats.
        let mut distinct = orders.clone();
        distinct.sort();
        distinct.dedup();
        assert_eq!(distinct.len(), 6);
        assert_eq!(order(&d, 6), orders[0]);
        assert_eq!(
            orders[0],
            vec![
                Condition::Pilot,
                Condition::PilotCopilot,
                Condition::Copilot
            ]
        );
    }

    #[test]
    fn alternate_and_fixed_orders() {
        let d = def(Counterbalance::Alternate);
        assert_eq!(order(&d, 0), d.conditions);
        let rev: Vec<_> = d.conditions.iter().rev().copied().collect();
        assert_eq!(order(&d, 1), rev);
        let f = def(Counterbalance::Fixed);
        assert_eq!(order(&f, 1), f.conditions);
    }

    #[test]
    fn participant_numbers_come_from_ids() {
        assert_eq!(participant_number("7", None), 7);
        assert_eq!(participant_number("P07", None), 7);
        assert_eq!(participant_number("anything", Some(3)), 3);
        let h = participant_number("5f1e2d3c4b5a", None);
        assert_eq!(h, participant_number("5f1e2d3c4b5a", None));
        assert_ne!(h, participant_number("5f1e2d3c4b5b", None));
        // Pinned so that the same Prolific id gets the same order on every platform and build.
        assert_eq!(participant_number("abc", None), 0xe71fa2190541574b);
    }

    #[test]
    fn the_plan_has_practice_then_the_ordered_blocks() {
        let d = def(Counterbalance::Latin);
        let p = Plan::new(&d, 1);
        assert_eq!(p.blocks.len(), 4);
        assert_eq!(p.blocks[0].kind, BlockKind::Practice);
        assert_eq!(p.blocks[0].episodes, 20);
        assert_eq!(p.test_blocks(), 3);
        let q: Vec<_> = p.blocks.iter().filter(|b| b.questionnaire).collect();
        assert_eq!(q.len(), 1);
        assert_eq!(q[0].condition, Condition::PilotCopilot);
        // Same condition and episode: same seed whatever the order.
        let p0 = Plan::new(&d, 0);
        let find = |p: &Plan, c| {
            p.blocks
                .iter()
                .find(|b| b.condition == c && b.kind == BlockKind::Test)
                .unwrap()
                .clone()
        };
        for c in Condition::ALL[..3].iter().copied() {
            assert_eq!(
                p.episode_seed(&find(&p, c), 3),
                p0.episode_seed(&find(&p0, c), 3)
            );
        }
        assert_ne!(
            p.episode_seed(&find(&p, Condition::Pilot), 3),
            p.episode_seed(&find(&p, Condition::Copilot), 3)
        );
    }
}
