//! Proportional prioritised replay's index: a sum tree over the replay's slots.
//!
//! Contract: slot `i` is drawn with probability `priority(i) / total()`; setting a priority
//! costs O(log n) and every internal node is recomputed from its two children, never
//! adjusted by a difference, so the sums do not drift however long a run is. Sampling is
//! stratified (one draw in each of `batch` equal slices of the total mass) from the caller's
//! seeded generator, so prioritised training is as reproducible as uniform training.

use sa_sim::rng::SimRng;

#[derive(Clone, Debug)]
pub struct SumTree {
    /// Leaves at `leaves..leaves + capacity`, node `k`'s children at `2k` and `2k + 1`,
    /// the root at 1 (index 0 unused).
    nodes: Vec<f64>,
    leaves: usize,
    capacity: usize,
}

impl SumTree {
    pub fn new(capacity: usize) -> Self {
        assert!(capacity > 0, "a sum tree needs one slot");
        let leaves = capacity.next_power_of_two();
        SumTree {
            nodes: vec![0.0; 2 * leaves],
            leaves,
            capacity,
        }
    }

    /// Every node, for a checkpoint.
    pub fn nodes(&self) -> &[f64] {
        &self.nodes
    }

    /// A tree from [`SumTree::nodes`]; `None` unless the count fits `capacity` and every
    /// internal node is the sum of its children (a checkpoint is not trusted blindly).
    pub fn from_nodes(capacity: usize, nodes: Vec<f64>) -> Option<Self> {
        let mut t = SumTree::new(capacity.max(1));
        if capacity == 0 || nodes.len() != t.nodes.len() {
            return None;
        }
        let leaves = t.leaves;
        for i in 0..capacity {
            let p = nodes[leaves + i];
            if !(p.is_finite() && p >= 0.0) {
                return None;
            }
            t.set(i, p);
        }
        (t.nodes == nodes).then_some(t)
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    pub fn total(&self) -> f64 {
        self.nodes[1]
    }

    pub fn priority(&self, i: usize) -> f64 {
        self.nodes[self.leaves + i]
    }

    /// Sets slot `i`'s priority (finite and at least 0; anything else is stored as 0, so one
    /// bad value cannot poison the total).
    pub fn set(&mut self, i: usize, priority: f64) {
        assert!(i < self.capacity, "slot {i} of {}", self.capacity);
        let p = if priority.is_finite() && priority > 0.0 {
            priority
        } else {
            0.0
        };
        let mut k = self.leaves + i;
        self.nodes[k] = p;
        while k > 1 {
            k /= 2;
            self.nodes[k] = self.nodes[2 * k] + self.nodes[2 * k + 1];
        }
    }

    /// The slot whose share of the cumulative mass contains `mass` (0 <= mass < total).
    /// Rounding can carry a search past the last non-empty leaf; it then steps back to a
    /// slot with mass, so a zero-priority slot is never returned while any has mass.
    pub fn find(&self, mass: f64) -> usize {
        let mut k = 1;
        let mut m = mass.max(0.0);
        while k < self.leaves {
            let left = self.nodes[2 * k];
            if m < left || self.nodes[2 * k + 1] <= 0.0 {
                k *= 2;
            } else {
                m -= left;
                k = 2 * k + 1;
            }
        }
        (k - self.leaves).min(self.capacity - 1)
    }

    /// `batch` slots, one from each equal slice of the total mass; empty if the tree has no
    /// mass.
    pub fn sample(&self, batch: usize, rng: &mut SimRng, out: &mut Vec<usize>) {
        out.clear();
        let total = self.total();
        if total <= 0.0 {
            return;
        }
        let slice = total / batch as f64;
        for j in 0..batch {
            let u = f64::from(rng.unit());
            out.push(self.find((j as f64 + u) * slice));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_root_is_the_sum_of_the_leaves_after_any_updates() {
        let mut t = SumTree::new(5);
        for (i, p) in [3.0, 1.0, 4.0, 1.0, 5.0].into_iter().enumerate() {
            t.set(i, p);
        }
        assert_eq!(t.total(), 14.0);
        t.set(2, 0.0);
        t.set(4, 2.0);
        assert_eq!(t.total(), 7.0);
        assert_eq!(t.priority(4), 2.0);
    }

    #[test]
    fn find_walks_the_cumulative_mass() {
        let mut t = SumTree::new(4);
        for (i, p) in [1.0, 2.0, 3.0, 4.0].into_iter().enumerate() {
            t.set(i, p);
        }
        // Cumulative: [0,1) -> 0, [1,3) -> 1, [3,6) -> 2, [6,10) -> 3.
        let found: Vec<usize> = [0.0, 0.99, 1.0, 2.5, 3.0, 5.9, 6.0, 9.99]
            .into_iter()
            .map(|m| t.find(m))
            .collect();
        assert_eq!(found, [0, 0, 1, 1, 2, 2, 3, 3]);
    }

    #[test]
    fn mass_past_the_total_never_lands_on_an_empty_slot() {
        let mut t = SumTree::new(6);
        t.set(0, 1.0);
        t.set(1, 1.0);
        assert_eq!(t.find(2.0), 1);
        assert_eq!(t.find(1e9), 1);
    }

    #[test]
    fn bad_priorities_are_stored_as_zero() {
        let mut t = SumTree::new(3);
        t.set(0, 2.0);
        t.set(1, f64::NAN);
        t.set(2, -1.0);
        assert_eq!(t.total(), 2.0);
        t.set(2, f64::INFINITY);
        assert_eq!(t.total(), 2.0);
    }

    #[test]
    fn sampling_follows_the_priorities() {
        let mut t = SumTree::new(3);
        t.set(0, 1.0);
        t.set(1, 0.0);
        t.set(2, 3.0);
        let mut rng = SimRng::new(9);
        let mut counts = [0usize; 3];
        let mut out = Vec::new();
        for _ in 0..1000 {
            t.sample(8, &mut rng, &mut out);
            for &i in &out {
                counts[i] += 1;
            }
        }
        assert_eq!(counts[1], 0, "a slot of priority 0 is never drawn");
        let share = counts[2] as f64 / 8000.0;
        assert!((share - 0.75).abs() < 0.02, "share of slot 2: {share}");
        let (mut a, mut b) = (Vec::new(), Vec::new());
        t.sample(8, &mut SimRng::new(4), &mut a);
        t.sample(8, &mut SimRng::new(4), &mut b);
        assert_eq!(a, b, "seeded");
    }

    #[test]
    fn an_empty_tree_samples_nothing() {
        let t = SumTree::new(4);
        let mut out = vec![1];
        t.sample(4, &mut SimRng::new(0), &mut out);
        assert!(out.is_empty());
    }
}
