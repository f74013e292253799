//! Whether the vector environment's step runs on its worker threads or on the caller's
//! alone, chosen by measuring both.
//!
//! Contract: [`Tuner::parallel`] says how the next call runs and [`Tuner::record`] takes how
//! long it took. Every period begins with four blocks of [`BLOCK`] calls, serial, parallel,
//! parallel, serial (so that a cost drifting steadily over the probes, as the episodes of
//! scenes reset together all reach the ground at once, falls on both ways alike); the faster
//! way over the second halves of its blocks runs the rest of the period. A period is [`PERIOD`] calls, doubled (up to [`MAX_PERIOD`]) each time the probes
//! choose as they did before, so that probing the slower way costs under 1% once the choice
//! is settled, and a change of load is still followed within seconds. Probing the threads
//! costs most when they lose (a parallel call waits for a busy core): a parallel block
//! [`FAR_SLOWER`] times as slow as the serial one ends the probes at once, and a settled
//! serial choice probes up to [`MAX_SERIAL_PERIOD`] apart. Only second halves count because switching has costs of its own that
//! the steady state does not pay: the workers sleep through serial calls, and a woken thread
//! is often put on its waker's core, sharing it with the caller until the scheduler moves it
//! a few milliseconds later (measured: two threads no faster than one when the two ways
//! alternated every eight calls, 1.55 times as fast when they ran apart). On a machine whose other cores are busy a
//! second thread waits for a core and one thread is faster (measured: 107,609 steps/s on two
//! threads against 180,730 on one); on an idle one two are. The results do not depend on the
//! choice (each scene is stepped alone, in order), only the speed does.

use std::time::Duration;

/// Calls in the first period, and in one after the choice changed.
pub const PERIOD: u64 = 4096;
/// The longest period: a few seconds at the vector env's speeds.
pub const MAX_PERIOD: u64 = 32 * 1024;
/// The longest period while the caller alone is faster: probing the threads costs most then
/// (a parallel call waits for a busy core, measured 20 times a serial one's time), so the
/// probes come less often (about 12 s apart at the vector env's serial speed; measured in
/// `benches/vector_threads.rs`: two threads 8% slower than one with the other core busy at
/// `MAX_PERIOD`).
pub const MAX_SERIAL_PERIOD: u64 = 4 * MAX_PERIOD;
/// A parallel probe block this many times as slow as the serial one before it ends the
/// probes at once (the caller alone wins): the rest of them would only cost.
const FAR_SLOWER: u32 = 3;
/// Calls in a row one way while probing.
pub const BLOCK: u64 = 64;
/// Calls at the start of each period that measure: two blocks each way.
pub const PROBES: u64 = 4 * BLOCK;

/// Whether block `b` (0..4) of the probes is parallel: serial, parallel, parallel, serial.
fn parallel_block(b: u64) -> bool {
    b == 1 || b == 2
}

#[derive(Clone, Debug)]
pub struct Tuner {
    /// Calls into the current period, and its length.
    at: u64,
    period: u64,
    /// Time spent in the counted probes of this period: serial, parallel.
    spent: [Duration; 2],
    /// The choice for the rest of the period; `None` before the first.
    parallel: Option<bool>,
}

impl Default for Tuner {
    fn default() -> Self {
        Tuner {
            at: 0,
            period: PERIOD,
            spent: [Duration::ZERO; 2],
            parallel: None,
        }
    }
}

impl Tuner {
    /// Whether the next call uses the worker threads.
    pub fn parallel(&self) -> bool {
        if self.at < PROBES {
            parallel_block(self.at / BLOCK)
        } else {
            self.parallel.unwrap_or(true)
        }
    }

    /// How long the call [`Tuner::parallel`] just described took.
    pub fn record(&mut self, took: Duration) {
        let at = self.at;
        if at < PROBES {
            if at == 0 {
                self.spent = [Duration::ZERO; 2];
            }
            if at % BLOCK >= BLOCK / 2 {
                self.spent[usize::from(parallel_block(at / BLOCK))] += took;
            }
            if at == 2 * BLOCK - 1 && self.spent[1] > self.spent[0] * FAR_SLOWER {
                self.decide(false);
                self.at = PROBES;
                return self.wrap();
            }
            if at == PROBES - 1 {
                self.decide(self.spent[1] < self.spent[0]);
            }
        }
        self.at += 1;
        self.wrap();
    }

    fn decide(&mut self, parallel: bool) {
        let max = if parallel {
            MAX_PERIOD
        } else {
            MAX_SERIAL_PERIOD
        };
        self.period = if self.parallel == Some(parallel) {
            (self.period * 2).min(max)
        } else {
            PERIOD
        };
        self.parallel = Some(parallel);
    }

    fn wrap(&mut self) {
        if self.at == self.period {
            self.at = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Runs `periods` periods with each way costing what `cost` says: the choice after each
    /// period's probes.
    fn run(t: &mut Tuner, periods: u64, cost: impl Fn(bool) -> u64) -> Vec<bool> {
        let mut after_probes = Vec::new();
        while after_probes.len() < periods as usize {
            let p = t.parallel();
            t.record(Duration::from_micros(cost(p)));
            if t.at == PROBES {
                after_probes.push(t.parallel());
            }
        }
        after_probes
    }

    #[test]
    fn the_probes_run_serial_parallel_parallel_serial_and_the_faster_way_the_rest() {
        let mut t = Tuner::default();
        let ways: Vec<bool> = (0..PROBES)
            .map(|_| {
                let p = t.parallel();
                t.record(Duration::from_micros(1));
                p
            })
            .collect();
        let blocks: Vec<&[bool]> = ways.chunks(BLOCK as usize).collect();
        let (s, p) = ([false; BLOCK as usize], [true; BLOCK as usize]);
        assert_eq!(blocks, [&s[..], &p[..], &p[..], &s[..]]);
        let mut t = Tuner::default();
        assert_eq!(run(&mut t, 2, |p| if p { 60 } else { 100 }), [true, true]);
        let mut t = Tuner::default();
        assert_eq!(
            run(&mut t, 2, |p| if p { 140 } else { 100 }),
            [false, false]
        );
    }

    #[test]
    fn the_first_half_of_a_block_does_not_count() {
        // The parallel way is slow until the woken workers have moved to their own cores.
        let mut t = Tuner::default();
        for call in 0..PROBES {
            let p = t.parallel();
            let settling = p && call % BLOCK < BLOCK / 2;
            t.record(Duration::from_micros(match (p, settling) {
                (true, true) => 400,
                (true, false) => 60,
                (false, _) => 100,
            }));
        }
        assert!(t.parallel());
    }

    #[test]
    fn a_cost_rising_through_the_probes_does_not_favour_the_earlier_way() {
        // Every call dearer than the last (episodes reset together reaching the ground), the
        // parallel way 20% cheaper than the serial one at the same moment.
        let mut t = Tuner::default();
        for call in 0..PROBES {
            let p = t.parallel();
            let base = 100 + 4 * call;
            t.record(Duration::from_micros(if p { base * 8 / 10 } else { base }));
        }
        assert!(t.parallel());
    }

    #[test]
    fn a_settled_choice_probes_less_often_and_a_change_starts_over() {
        let mut t = Tuner::default();
        run(&mut t, 1, |p| if p { 60 } else { 100 });
        assert_eq!(t.period, PERIOD);
        run(&mut t, 6, |p| if p { 60 } else { 100 });
        assert_eq!(t.period, MAX_PERIOD);
        run(&mut t, 1, |p| if p { 170 } else { 100 });
        assert_eq!((t.period, t.parallel), (PERIOD, Some(false)));
    }

    /// With the other core busy two threads were 8% slower than one: the probes of the
    /// threads, each call waiting for a core, cost that much every 32,768 calls.
    #[test]
    fn regression_probing_threads_that_lose_badly_costs_little() {
        let mut t = Tuner::default();
        let mut parallel_calls = 0;
        let cost = |p: bool| if p { 2000 } else { 100 };
        // Settle on serial, then count the parallel calls over many calls.
        run(&mut t, 8, cost);
        assert_eq!((t.parallel, t.period), (Some(false), MAX_SERIAL_PERIOD));
        let calls = 4 * MAX_SERIAL_PERIOD;
        for _ in 0..calls {
            let p = t.parallel();
            parallel_calls += u64::from(p);
            t.record(Duration::from_micros(cost(p)));
        }
        // One parallel block per period, each call 20 times a serial one: under 1% extra.
        assert_eq!(parallel_calls, 4 * BLOCK);
        let extra = parallel_calls as f64 * 19.0 / calls as f64;
        assert!(extra < 0.01, "{extra}");
        // A parallel way only somewhat slower still runs all four probe blocks.
        let mut t = Tuner::default();
        let mut n = 0;
        for _ in 0..PROBES {
            n += u64::from(t.parallel());
            t.record(Duration::from_micros(if t.parallel() { 250 } else { 100 }));
        }
        assert_eq!(n, 2 * BLOCK);
        assert_eq!(t.parallel, Some(false));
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
