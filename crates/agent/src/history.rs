//! The recent past of an episode as a recurrent copilot sees it: a window of its per-tick
//! inputs.
//!
//! Contract: `push` once per tick with that tick's input (the same number of values every
//! time); `write` appends the window that ends at the last push: `window` entries, `stride`
//! ticks apart, oldest first, with zeros for ticks before the episode began, so every input
//! has the same length and the window of a state is a function of the episode alone (what
//! replay stores and what acting sees are the same). `clear` starts a new episode.

#[derive(Clone, Debug, PartialEq)]
pub struct History {
    chunk: usize,
    window: usize,
    stride: usize,
    /// The last `span()` pushes, a ring of `chunk`-sized entries.
    ring: Vec<f32>,
    /// Where the next push goes, and how many entries are held.
    next: usize,
    held: usize,
}

impl History {
    pub fn new(chunk: usize, window: usize, stride: usize) -> Self {
        assert!(
            chunk > 0 && window > 0 && stride > 0,
            "a history needs sizes"
        );
        let span = (window - 1) * stride + 1;
        History {
            chunk,
            window,
            stride,
            ring: vec![0.0; span * chunk],
            next: 0,
            held: 0,
        }
    }

    fn span(&self) -> usize {
        (self.window - 1) * self.stride + 1
    }

    /// Values `write` appends.
    pub fn width(&self) -> usize {
        self.window * self.chunk
    }

    pub fn clear(&mut self) {
        self.next = 0;
        self.held = 0;
    }

    pub fn push(&mut self, input: &[f32]) {
        assert_eq!(input.len(), self.chunk, "one tick's input");
        let c = self.chunk;
        self.ring[self.next * c..(self.next + 1) * c].copy_from_slice(input);
        self.next = (self.next + 1) % self.span();
        self.held = (self.held + 1).min(self.span());
    }

    pub fn write(&self, out: &mut Vec<f32>) {
        let (c, span) = (self.chunk, self.span());
        for k in (0..self.window).rev() {
            // `back` ticks before the last push.
            let back = k * self.stride;
            if back < self.held {
                let slot = (self.next + span - 1 - back) % span;
                out.extend_from_slice(&self.ring[slot * c..(slot + 1) * c]);
            } else {
                out.extend(std::iter::repeat_n(0.0, c));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn window(h: &History) -> Vec<f32> {
        let mut v = Vec::new();
        h.write(&mut v);
        assert_eq!(v.len(), h.width());
        v
    }

    #[test]
    fn the_window_holds_every_strideth_tick_oldest_first() {
        let mut h = History::new(1, 3, 2);
        assert_eq!(window(&h), [0.0, 0.0, 0.0], "nothing before the episode");
        h.push(&[1.0]);
        assert_eq!(window(&h), [0.0, 0.0, 1.0]);
        h.push(&[2.0]);
        assert_eq!(window(&h), [0.0, 0.0, 2.0], "tick 0 is before the first");
        h.push(&[3.0]);
        assert_eq!(window(&h), [0.0, 1.0, 3.0]);
        for x in 4..=10 {
            h.push(&[x as f32]);
        }
        assert_eq!(window(&h), [6.0, 8.0, 10.0]);
    }

    #[test]
    fn clearing_starts_a_new_episode() {
        let mut h = History::new(2, 2, 1);
        h.push(&[1.0, 2.0]);
        h.push(&[3.0, 4.0]);
        assert_eq!(window(&h), [1.0, 2.0, 3.0, 4.0]);
        h.clear();
        h.push(&[5.0, 6.0]);
        assert_eq!(window(&h), [0.0, 0.0, 5.0, 6.0]);
    }

    #[test]
    fn a_window_of_one_is_the_last_tick() {
        let mut h = History::new(1, 1, 5);
        for x in 1..=4 {
            h.push(&[x as f32]);
            assert_eq!(window(&h), [x as f32]);
        }
    }
}
