//! The keyboard participant: a surrogate for a person at the page's arrow keys, built on
//! the goal-knowing optimal pilot's intent. It is a model for rehearsing a study, not a
//! person, and is named as such wherever its figures appear.
//!
//! What it models, each from a stated range a cohort draws from (one draw per simulated
//! participant, so a cohort varies as people do):
//! - a reaction time: it acts on the intent it formed a reaction time ago (200-300 ms);
//! - a decision rate: it decides a few times a second (3-6 Hz) and holds its keys between
//!   decisions;
//! - releasing the keys when it means "do nothing": a person lets go rather than press the
//!   explicit no-op key, which it holds for a share of its no-op intents (`noop_key`);
//! - idle stretches (0.5-2 s with no key held, at 2-6% of decisions);
//! - lapses (0.3-1 s holding a wrong, uniformly drawn action, at 2-8% of decisions), which
//!   can fall over the practice episodes as people learn (`practice_learning`).
//!
//! Contract: every draw comes from the participant seed (its traits) and the episode seed
//! given to `reset` (its moments), so a rehearsal is reproducible. [`Pilot::holding`] says
//! whether the last action came from a held key; a caller that plays by the page's rules
//! (`sa rehearse`) holds no key then, which shares control at alpha 0.

use std::collections::VecDeque;

use super::{OptimalPilot, Pilot};
use sa_sim::ActionSpace;
use sa_sim::rng::SimRng;

/// A closed range a trait is drawn from, uniformly; `lo == hi` fixes it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Range {
    pub lo: f32,
    pub hi: f32,
}

impl Range {
    const fn new(lo: f32, hi: f32) -> Range {
        Range { lo, hi }
    }
    fn draw(self, rng: &mut SimRng) -> f32 {
        self.lo + (self.hi - self.lo) * rng.unit()
    }
    fn mid(self) -> f32 {
        0.5 * (self.lo + self.hi)
    }
}

/// The ranges a cohort of keyboard participants draws its traits from.
#[derive(Clone, Debug, PartialEq)]
pub struct Cohort {
    pub reaction_ms: Range,
    pub decision_hz: Range,
    /// The share of no-op intents held as the explicit no-op key (the rest: no key).
    pub noop_key: Range,
    /// Per decision: the chance an idle stretch starts, and its length.
    pub idle: Range,
    pub idle_s: Range,
    /// Per decision: the chance a lapse starts, and its length.
    pub lapse: Range,
    pub lapse_s: Range,
    /// The lapse rate at the first practice episode as a multiple of the participant's
    /// own, falling linearly to 1 by the last practice episode; 1 turns learning off.
    pub practice_learning: f32,
}

impl Default for Cohort {
    fn default() -> Cohort {
        Cohort {
            reaction_ms: Range::new(200.0, 300.0),
            decision_hz: Range::new(3.0, 6.0),
            noop_key: Range::new(0.0, 0.5),
            idle: Range::new(0.02, 0.06),
            idle_s: Range::new(0.5, 2.0),
            lapse: Range::new(0.02, 0.08),
            lapse_s: Range::new(0.3, 1.0),
            practice_learning: 2.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CohortError {
    #[error(
        "unknown keyboard parameter '{0}' (reaction_ms, decision_hz, noop_key, idle, idle_s, lapse, lapse_s, practice_learning)"
    )]
    Unknown(String),
    #[error("keyboard parameter {name}: '{value}' is not a number or a range LO..HI")]
    NotANumber { name: String, value: String },
    #[error("keyboard parameter {name}: {why}")]
    OutOfRange { name: String, why: String },
    #[error("'{0}' is not key=value")]
    NotKeyValue(String),
}

impl Cohort {
    /// `key=value` pairs, comma-separated, over the defaults: `reaction_ms=250` fixes a
    /// trait, `reaction_ms=150..350` gives its range.
    pub fn parse(spec: &str) -> Result<Cohort, CohortError> {
        let mut c = Cohort::default();
        for pair in spec.split(',').filter(|p| !p.trim().is_empty()) {
            let (k, v) = pair
                .split_once('=')
                .ok_or_else(|| CohortError::NotKeyValue(pair.into()))?;
            let (k, v) = (k.trim(), v.trim());
            let num = |s: &str| {
                s.trim()
                    .parse::<f32>()
                    .ok()
                    .filter(|x| x.is_finite())
                    .ok_or_else(|| CohortError::NotANumber {
                        name: k.into(),
                        value: v.into(),
                    })
            };
            let range = match v.split_once("..") {
                Some((lo, hi)) => Range::new(num(lo)?, num(hi)?),
                None => Range::new(num(v)?, num(v)?),
            };
            let bad = |why: &str| CohortError::OutOfRange {
                name: k.into(),
                why: why.into(),
            };
            if range.lo > range.hi {
                return Err(bad("the range's low end is above its high end"));
            }
            let probability = |r: Range| match r.lo >= 0.0 && r.hi <= 1.0 {
                true => Ok(r),
                false => Err(bad("a probability is in 0..1")),
            };
            let positive = |r: Range| match r.lo > 0.0 {
                true => Ok(r),
                false => Err(bad("must be above 0")),
            };
            let at_least_zero = |r: Range| match r.lo >= 0.0 {
                true => Ok(r),
                false => Err(bad("must be at least 0")),
            };
            match k {
                "reaction_ms" => c.reaction_ms = at_least_zero(range)?,
                "decision_hz" => c.decision_hz = positive(range)?,
                "noop_key" => c.noop_key = probability(range)?,
                "idle" => c.idle = probability(range)?,
                "idle_s" => c.idle_s = at_least_zero(range)?,
                "lapse" => c.lapse = probability(range)?,
                "lapse_s" => c.lapse_s = at_least_zero(range)?,
                "practice_learning" if range.lo == range.hi && range.lo >= 1.0 => {
                    c.practice_learning = range.lo
                }
                "practice_learning" => return Err(bad("one number, at least 1")),
                _ => return Err(CohortError::Unknown(k.into())),
            }
        }
        if c.idle.hi + c.lapse.hi > 1.0 {
            return Err(CohortError::OutOfRange {
                name: "idle + lapse".into(),
                why: "the two chances per decision add up to more than 1".into(),
            });
        }
        Ok(c)
    }

    /// The ranges in [`Traits::new`]'s order.
    fn ranges(&self) -> [Range; 7] {
        [
            self.reaction_ms,
            self.decision_hz,
            self.noop_key,
            self.idle,
            self.idle_s,
            self.lapse,
            self.lapse_s,
        ]
    }

    /// One participant's traits, drawn from `seed`, at `fps` ticks a second.
    pub fn draw(&self, seed: u64, fps: u32) -> Traits {
        let mut rng = SimRng::new(seed ^ 0x6b65_7962);
        Traits::new(fps, self.ranges().map(|r| r.draw(&mut rng)))
    }

    /// The cohort's middle participant (every trait at its range's midpoint): the keyboard
    /// pilot of the experiments.
    pub fn typical(&self, fps: u32) -> Traits {
        Traits::new(fps, self.ranges().map(Range::mid))
    }
}

/// One participant's traits, in ticks.
#[derive(Clone, Debug, PartialEq)]
pub struct Traits {
    pub reaction_ticks: usize,
    pub hold_ticks: u32,
    pub noop_key: f32,
    pub idle: f32,
    pub idle_ticks: u32,
    pub lapse: f32,
    pub lapse_ticks: u32,
}

impl Traits {
    fn new(fps: u32, v: [f32; 7]) -> Traits {
        let [reaction_ms, hz, noop_key, idle, idle_s, lapse, lapse_s] = v;
        let ticks = |s: f32| (s * fps as f32).round().max(0.0) as u32;
        Traits {
            reaction_ticks: ticks(reaction_ms / 1e3) as usize,
            hold_ticks: ticks(1.0 / hz).max(1),
            noop_key,
            idle,
            idle_ticks: ticks(idle_s).max(1),
            lapse,
            lapse_ticks: ticks(lapse_s).max(1),
        }
    }
}

/// The keyboard participant (see the module contract).
pub struct KeyboardPilot {
    inner: OptimalPilot,
    pub traits: Traits,
    /// The lapse rate's multiple now (practice learning; 1 outside practice).
    pub lapse_scale: f32,
    /// The intents of the last reaction time, oldest first.
    seen: VecDeque<usize>,
    /// The action held (`None`: no key).
    held: Option<usize>,
    until_decision: u32,
    rng: SimRng,
    noop: usize,
}

impl KeyboardPilot {
    pub fn new(inner: OptimalPilot, traits: Traits, noop: usize) -> KeyboardPilot {
        KeyboardPilot {
            inner,
            traits,
            lapse_scale: 1.0,
            seen: VecDeque::new(),
            held: None,
            until_decision: 0,
            rng: SimRng::new(0),
            noop,
        }
    }

    /// The lapse multiple for practice episode `episode` of `of` under `cohort`'s learning.
    pub fn practice_scale(cohort: &Cohort, episode: u32, of: u32) -> f32 {
        let k = cohort.practice_learning;
        match of {
            0 | 1 => k,
            _ => k + (1.0 - k) * episode as f32 / (of - 1) as f32,
        }
    }

    fn decide(&mut self, space: &ActionSpace) {
        let t = &self.traits;
        let u = self.rng.unit();
        let lapse = (t.lapse * self.lapse_scale).min(1.0 - t.idle);
        if u < lapse {
            self.held = Some(self.rng.int_inclusive(0, space.len() as i64 - 1) as usize);
            self.until_decision = t.lapse_ticks;
        } else if u < lapse + t.idle {
            self.held = None;
            self.until_decision = t.idle_ticks;
        } else {
            // What it saw a reaction time ago; nothing yet at the episode's start.
            let intent = match self.seen.len() > t.reaction_ticks {
                true => self.seen.front().copied(),
                false => None,
            };
            self.held = match intent {
                Some(a) if a == self.noop && self.rng.unit() >= t.noop_key => None,
                other => other,
            };
            self.until_decision = t.hold_ticks;
        }
    }
}

impl Pilot for KeyboardPilot {
    fn reset(&mut self, seed: u64) {
        self.rng = SimRng::new(seed ^ 0x6b62_6400);
        self.inner.reset(seed);
        self.seen.clear();
        self.held = None;
        self.until_decision = 0;
    }

    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize {
        self.seen.push_back(self.inner.act(obs, goal, space));
        while self.seen.len() > self.traits.reaction_ticks + 1 {
            self.seen.pop_front();
        }
        if self.until_decision == 0 {
            self.decide(space);
        }
        self.until_decision -= 1;
        self.held.unwrap_or(self.noop)
    }

    fn holding(&self) -> bool {
        self.held.is_some()
    }

    fn name(&self) -> String {
        "keyboard".into()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::Episode;
    use sa_sim::{EnvConfig, Preset, SceneKind};

    #[test]
    fn a_cohort_reads_its_parameters_and_refuses_bad_ones() {
        let c = Cohort::parse("reaction_ms=250, lapse=0.01..0.03").unwrap();
        assert_eq!(c.reaction_ms, Range::new(250.0, 250.0));
        assert_eq!(c.lapse, Range::new(0.01, 0.03));
        assert_eq!(Cohort::parse("").unwrap(), Cohort::default());
        for bad in [
            "reaction=250",
            "lapse=2",
            "lapse=0.3..0.1",
            "decision_hz=0",
            "reaction_ms=fast",
            "lapse",
            "practice_learning=0.5",
            "idle=0.6,lapse=0.6",
        ] {
            assert!(Cohort::parse(bad).is_err(), "{bad}");
        }
        assert!(matches!(
            Cohort::parse("reaction=250"),
            Err(CohortError::Unknown(_))
        ));
    }

    #[test]
    fn participants_differ_and_each_is_reproducible() {
        let c = Cohort::default();
        let (a, b) = (c.draw(1, 50), c.draw(2, 50));
        assert_ne!(a, b);
        assert_eq!(a, c.draw(1, 50));
        for t in [&a, &b] {
            assert!((10..=15).contains(&t.reaction_ticks), "{t:?}");
            assert!((8..=17).contains(&t.hold_ticks), "{t:?}");
        }
    }

    /// It holds each decision for its hold time, acts on what it saw a reaction time ago,
    /// and holds no key at the start of an episode (it has not reacted yet).
    #[test]
    fn it_reacts_late_and_holds_its_keys() {
        let scene = SceneKind::Lander;
        let mut env = EnvConfig::new(scene).build().unwrap();
        let spec = env.spec();
        let mut t = Cohort::default().typical(spec.fps);
        t.idle = 0.0;
        t.lapse = 0.0;
        t.noop_key = 1.0;
        let (reaction, hold) = (t.reaction_ticks, t.hold_ticks as usize);
        let mut p = KeyboardPilot::new(
            OptimalPilot::shipped_for(scene, Preset::Paper),
            t,
            spec.noop,
        );
        let mut optimal = OptimalPilot::shipped_for(scene, Preset::Paper);
        // Through the one episode step, the keyboard participant flying alone.
        let mut ep = Episode::begin(env.as_mut(), 0, 3);
        p.reset(3);
        optimal.reset(3);
        let (mut acts, mut intents, mut holding) = (vec![], vec![], vec![]);
        for _ in 0..200 {
            let (obs, goal) = (ep.obs().to_vec(), env.goal());
            intents.push(optimal.act(&obs, &goal, spec.actions));
            acts.push(p.act(&obs, &goal, spec.actions));
            holding.push(p.holding());
            if ep
                .step(env.as_mut(), acts[acts.len() - 1], None)
                .step
                .outcome
                .is_some()
            {
                break;
            }
        }
        assert!(!holding[0], "no key before its first reaction");
        for (i, &a) in acts.iter().enumerate() {
            let decided_at = i - i % hold;
            if decided_at >= reaction {
                assert_eq!(a, intents[decided_at - reaction], "tick {i}");
            }
        }
    }
}
