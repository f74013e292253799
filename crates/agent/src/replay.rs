//! Replay memory: a fixed-capacity ring of transitions, sampled uniformly.
//!
//! Contract: once the ring is full the oldest entry is overwritten, or handed out by
//! `recycle_oldest` to be refilled in place so its buffers are reused;
//! sampling draws indices from the caller's seeded generator, so training is reproducible.

use sa_sim::rng::SimRng;

/// A ring buffer of `T`: holds the last `capacity` values pushed.
#[derive(Clone, Debug)]
pub struct Ring<T> {
    items: Vec<T>,
    capacity: usize,
    next: usize,
}

impl<T> Ring<T> {
    pub fn new(capacity: usize) -> Self {
        assert!(capacity > 0, "a ring needs room for one item");
        Ring {
            items: Vec::with_capacity(capacity.min(1 << 16)),
            capacity,
            next: 0,
        }
    }

    pub fn push(&mut self, item: T) {
        if self.items.len() < self.capacity {
            self.items.push(item);
        } else {
            self.items[self.next] = item;
        }
        self.next = (self.next + 1) % self.capacity;
    }

    /// Once the ring is full, the slot the next push would overwrite, handed out to be
    /// refilled in place and counted as pushed (values that own buffers keep them); `None`
    /// while there is still room, when the caller pushes instead.
    pub fn recycle_oldest(&mut self) -> Option<&mut T> {
        if self.items.len() < self.capacity {
            return None;
        }
        let i = self.next;
        self.next = (self.next + 1) % self.capacity;
        Some(&mut self.items[i])
    }

    /// The storage slot of the most recent push (or recycled slot); 0 before any.
    pub fn last_slot(&self) -> usize {
        (self.next + self.capacity - 1) % self.capacity
    }

    pub fn len(&self) -> usize {
        self.items.len()
    }

    pub fn is_empty(&self) -> bool {
        self.items.is_empty()
    }

    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// The item at storage slot `i` (0..len), in no particular age order.
    pub fn get(&self, i: usize) -> &T {
        &self.items[i]
    }

    /// The storage slots in order and the slot the next push goes to: what a checkpoint
    /// keeps, so a restored ring samples the same slots.
    pub fn parts(&self) -> (&[T], usize) {
        (&self.items, self.next)
    }

    /// A ring from [`Ring::parts`]; `None` unless they fit `capacity`.
    pub fn from_parts(items: Vec<T>, capacity: usize, next: usize) -> Option<Self> {
        let full = items.len() == capacity;
        let ok = capacity > 0
            && items.len() <= capacity
            && next < capacity
            && (full || next == items.len() % capacity);
        ok.then_some(Ring {
            items,
            capacity,
            next,
        })
    }

    /// Items from oldest to newest.
    pub fn iter_oldest_first(&self) -> impl Iterator<Item = &T> {
        let split = if self.items.len() < self.capacity {
            0
        } else {
            self.next
        };
        self.items[split..].iter().chain(self.items[..split].iter())
    }
}

/// One step of experience, with the copilot's input (observation and pilot embedding).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Transition {
    pub input: Vec<f32>,
    pub action: u32,
    pub reward: f32,
    pub next_input: Vec<f32>,
    /// The episode ended here: no bootstrapping from `next_input`.
    pub done: bool,
}

/// Uniform sampling of `batch` slot indices (with replacement, as the authors' code does).
pub fn sample_indices(len: usize, batch: usize, rng: &mut SimRng, out: &mut Vec<usize>) {
    out.clear();
    for _ in 0..batch {
        out.push(rng.int_inclusive(0, len as i64 - 1) as usize);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ring_keeps_the_newest_values() {
        let mut r = Ring::new(3);
        assert!(r.is_empty());
        for i in 0..5 {
            r.push(i);
        }
        assert_eq!(r.len(), 3);
        assert_eq!(
            r.iter_oldest_first().copied().collect::<Vec<_>>(),
            [2, 3, 4]
        );
        r.push(5);
        assert_eq!(
            r.iter_oldest_first().copied().collect::<Vec<_>>(),
            [3, 4, 5]
        );
    }

    #[test]
    fn a_recycled_slot_is_the_oldest_and_counts_as_a_push() {
        let mut r = Ring::new(3);
        assert!(r.recycle_oldest().is_none());
        for i in 0..3 {
            r.push(i);
        }
        let slot = r.recycle_oldest().expect("full");
        assert_eq!(*slot, 0);
        *slot = 9;
        assert_eq!(
            r.iter_oldest_first().copied().collect::<Vec<_>>(),
            [1, 2, 9]
        );
        r.push(10);
        assert_eq!(
            r.iter_oldest_first().copied().collect::<Vec<_>>(),
            [2, 9, 10]
        );
    }

    #[test]
    fn ring_before_full_is_in_push_order() {
        let mut r = Ring::new(10);
        r.push(7);
        r.push(8);
        assert_eq!(r.iter_oldest_first().copied().collect::<Vec<_>>(), [7, 8]);
        assert_eq!(*r.get(1), 8);
        assert_eq!(r.last_slot(), 1);
    }

    #[test]
    fn the_last_slot_follows_pushes_and_recycling_round_the_ring() {
        let mut r = Ring::new(3);
        for i in 0..3 {
            r.push(i);
            assert_eq!(r.last_slot(), i);
        }
        *r.recycle_oldest().expect("full") = 30;
        assert_eq!((r.last_slot(), *r.get(r.last_slot())), (0, 30));
        r.push(40);
        assert_eq!((r.last_slot(), *r.get(r.last_slot())), (1, 40));
    }

    #[test]
    fn sampling_is_seeded_and_in_range() {
        let (mut a, mut b) = (Vec::new(), Vec::new());
        sample_indices(5, 100, &mut SimRng::new(3), &mut a);
        sample_indices(5, 100, &mut SimRng::new(3), &mut b);
        assert_eq!(a, b);
        assert!(a.iter().all(|&i| i < 5));
        assert!((0..5).all(|i| a.contains(&i)));
    }
}
