//! Whether the vector environment's step runs on its worker threads or on the caller's
//! alone, chosen by measuring both.
//!
//! Contract: [`Tuner::parallel`] says how the next call runs and [`Tuner::record`] takes how
//! long it took. Every [`PERIOD`] calls begins with [`PROBES`] calls that alternate between
//! the two ways in blocks of [`BLOCK`] (alternating, so a change of load on the machine falls
//! on both alike); the faster way in total runs the rest of the period. A block's first call
//! is not counted: after serial calls the workers have gone to sleep, and waking them is a
//! cost the parallel way pays only when it has just been switched to. On a machine whose other cores are busy a
//! second thread waits for a core and one thread is faster (measured: 107,609 steps/s on two
//! threads against 180,730 on one); on an idle one two are. The results do not depend on the
//! choice (each scene is stepped alone, in order), only the speed does.

use std::time::Duration;

/// Calls per period: one probe every few seconds at the vector env's speeds.
pub const PERIOD: u64 = 4096;
/// Calls at the start of each period that measure, half each way.
pub const PROBES: u64 = 64;
/// Calls in a row one way while probing.
pub const BLOCK: u64 = 8;

#[derive(Clone, Debug, Default)]
pub struct Tuner {
    calls: u64,
    /// Time spent in the probes of this period: serial, parallel.
    spent: [Duration; 2],
    /// The choice for the rest of the period.
    parallel: bool,
}

impl Tuner {
    /// Whether the next call uses the worker threads.
    pub fn parallel(&self) -> bool {
        let at = self.calls % PERIOD;
        if at < PROBES {
            (at / BLOCK) % 2 == 1
        } else {
            self.parallel
        }
    }

    /// How long the call [`Tuner::parallel`] just described took.
    pub fn record(&mut self, took: Duration) {
        let at = self.calls % PERIOD;
        if at < PROBES {
            if at == 0 {
                self.spent = [Duration::ZERO; 2];
            }
            if at % BLOCK != 0 {
                self.spent[((at / BLOCK) % 2) as usize] += took;
            }
            if at == PROBES - 1 {
                self.parallel = self.spent[1] < self.spent[0];
            }
        }
        self.calls += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `periods` periods with each way costing what `cost` says.
    fn run(t: &mut Tuner, periods: u64, cost: impl Fn(bool) -> u64) -> Vec<bool> {
        let mut after_probes = Vec::new();
        for call in 0..periods * PERIOD {
            let p = t.parallel();
            if call % PERIOD == PROBES {
                after_probes.push(p);
            }
            t.record(Duration::from_micros(cost(p)));
        }
        after_probes
    }

    #[test]
    fn the_probes_alternate_and_the_faster_way_runs_the_rest() {
        let mut t = Tuner::default();
        let ways: Vec<bool> = (0..4 * BLOCK)
            .map(|_| {
                let p = t.parallel();
                t.record(Duration::from_micros(1));
                p
            })
            .collect();
        let blocks: Vec<&[bool]> = ways.chunks(BLOCK as usize).collect();
        assert_eq!(blocks, [[false; 8], [true; 8], [false; 8], [true; 8]]);
        let mut t = Tuner::default();
        assert_eq!(run(&mut t, 2, |p| if p { 60 } else { 100 }), [true, true]);
        let mut t = Tuner::default();
        assert_eq!(
            run(&mut t, 2, |p| if p { 140 } else { 100 }),
            [false, false]
        );
    }

    #[test]
    fn waking_the_workers_at_a_blocks_start_does_not_count() {
        let mut t = Tuner::default();
        let mut call = 0u64;
        let cost = |p: bool, call: u64| match (p, call % BLOCK) {
            (true, 0) => 5_000, // the sleeping workers woken
            (true, _) => 60,
            (false, _) => 100,
        };
        for _ in 0..PROBES {
            let p = t.parallel();
            t.record(Duration::from_micros(cost(p, call)));
            call += 1;
        }
        assert!(t.parallel());
    }

    #[test]
    fn a_change_of_load_is_followed_at_the_next_period() {
        let mut t = Tuner::default();
        assert_eq!(run(&mut t, 1, |p| if p { 60 } else { 100 }), [true]);
        // The other core gets busy: the second thread now waits for it.
        assert_eq!(
            run(&mut t, 2, |p| if p { 170 } else { 100 }),
            [false, false]
        );
    }
}
