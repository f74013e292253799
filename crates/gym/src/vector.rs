//! Many environments stepped in one call, on worker threads, with Gymnasium's next-step or
//! same-step autoreset.
//!
//! Contract:
//! - `reset(Some(s))` resets environment `i` with seed `s + i` (Gymnasium's vector rule);
//!   `reset(None)` draws each environment's next seed from its own stream.
//! - `step(actions)` checks every action before any environment moves (a bad one is refused
//!   and nothing changes). An environment whose episode ended on the previous step is reset
//!   instead of stepped, its action ignored, with reward 0 and neither flag set (Gymnasium's
//!   `AutoresetMode.NEXT_STEP`). With [`Autoreset::SameStep`] it is reset in the step that
//!   ended it instead: that step's reward and flags, the new episode's first observation, and
//!   the last one in [`Batch::final_obs`] (Gymnasium's `SAME_STEP`).
//! - The environments are split into contiguous chunks, one per thread; the results are the
//!   same bit for bit whatever the thread count, since each environment is stepped alone.
//!   Whether a step runs on the threads or on the caller's alone is measured as it goes
//!   ([`super::tuner`]), so that more threads are never slower than one on a busy machine.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::tuner::Tuner;
use super::{GymEnv, GymError, GymStep, action_index, throttle_checked};
use sa_sim::Outcome;

/// A vector environment's state: each environment's snapshot, and whether its next step is
/// its autoreset.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VectorSnapshot {
    pub envs: Vec<(super::recorded::Snapshot, bool)>,
}

/// Gymnasium's autoreset modes (`gymnasium.vector.AutoresetMode`) that the vector
/// environment offers.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Autoreset {
    #[default]
    NextStep,
    SameStep,
}

/// One step of every environment, as flat columns.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Batch {
    /// `num_envs * obs_dim`, environment by environment.
    pub obs: Vec<f32>,
    pub reward: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// The reward's parts: general, feedback, goal shaping.
    pub parts: Vec<[f32; 3]>,
    pub outcome: Vec<Option<Outcome>>,
    /// The assisted pilot's next action (`-1`: none, a bare scene or the episode's end).
    pub pilot_action: Vec<i64>,
    /// Whether the environment was reset by this call (instead of stepped, or, same-step,
    /// after the step that ended its episode).
    pub reset: Vec<bool>,
    /// Same-step autoreset: an ended episode's last observation (`num_envs * obs_dim`,
    /// zeros where none ended); empty under next-step autoreset.
    pub final_obs: Vec<f32>,
    /// Same-step autoreset: the assisted pilot's action at an ended episode's last state
    /// (`-1` where none ended or there is no pilot); `pilot_action` is then the new
    /// episode's. Empty under next-step autoreset.
    pub final_pilot_action: Vec<i64>,
    /// The episode's hidden goal (`num_envs * goal_dim`), seed and ticks since its reset, as
    /// the single environment's info has them (after an autoreset, the new episode's).
    pub goal: Vec<f32>,
    pub seed: Vec<u64>,
    pub steps: Vec<u32>,
    /// Same-step autoreset: the ended episode's goal, seed and steps (empty under next-step).
    pub final_goal: Vec<f32>,
    pub final_seed: Vec<u64>,
    pub final_steps: Vec<u32>,
}

impl Batch {
    fn sized(n: usize, obs_dim: usize, goal_dim: usize, mode: Autoreset) -> Batch {
        let same = mode == Autoreset::SameStep;
        let ended = |k: usize| if same { k } else { 0 };
        Batch {
            goal: vec![0.0; n * goal_dim],
            seed: vec![0; n],
            steps: vec![0; n],
            final_goal: vec![0.0; ended(n * goal_dim)],
            final_seed: vec![0; ended(n)],
            final_steps: vec![0; ended(n)],
            final_obs: if same {
                vec![0.0; n * obs_dim]
            } else {
                Vec::new()
            },
            final_pilot_action: if same { vec![-1; n] } else { Vec::new() },
            obs: vec![0.0; n * obs_dim],
            reward: vec![0.0; n],
            terminated: vec![false; n],
            truncated: vec![false; n],
            parts: vec![[0.0; 3]; n],
            outcome: vec![None; n],
            pilot_action: vec![-1; n],
            reset: vec![false; n],
        }
    }
}

/// One environment's action, checked against its space.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Action {
    Index(usize),
    /// A continuous environment's `[main, lateral]` throttle.
    Throttle([f32; 2]),
}

/// A contiguous slice of the environments, owned by one thread at a time.
struct Chunk {
    envs: Vec<Box<dyn GymEnv>>,
    /// The episode ended on the last step: reset on the next.
    done: Vec<bool>,
    actions: Vec<Action>,
    out: Batch,
    mode: Autoreset,
}

impl Chunk {
    fn step(&mut self, obs_dim: usize) -> Result<(), GymError> {
        for (i, gym) in self.envs.iter_mut().enumerate() {
            let pilot;
            let obs = if self.done[i] {
                let obs = gym.reset(None)?;
                self.done[i] = false;
                self.out.reward[i] = 0.0;
                self.out.terminated[i] = false;
                self.out.truncated[i] = false;
                self.out.parts[i] = [0.0; 3];
                self.out.outcome[i] = None;
                self.out.reset[i] = true;
                self.out.steps[i] = 0;
                pilot = gym.pilot_action();
                obs
            } else {
                let s: GymStep = match self.actions[i] {
                    Action::Index(a) => gym.step(a as i64)?,
                    Action::Throttle(t) => gym.step_throttle(t)?,
                };
                let ended = s.terminated || s.truncated;
                self.out.reward[i] = s.reward;
                self.out.terminated[i] = s.terminated;
                self.out.truncated[i] = s.truncated;
                self.out.parts[i] = [s.parts.general, s.parts.feedback, s.parts.goal_shaping];
                self.out.outcome[i] = s.outcome;
                if ended && self.mode == Autoreset::SameStep {
                    self.out.final_obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(&s.obs);
                    self.out.final_pilot_action[i] = s.pilot_action.map_or(-1, |a| a as i64);
                    let g = gym.goal();
                    self.out.final_goal[i * g.len()..(i + 1) * g.len()].copy_from_slice(&g);
                    self.out.final_seed[i] = gym.episode_seed();
                    self.out.final_steps[i] = s.steps;
                    let obs = gym.reset(None)?;
                    self.out.reset[i] = true;
                    self.out.steps[i] = 0;
                    pilot = gym.pilot_action();
                    obs
                } else {
                    if self.mode == Autoreset::SameStep {
                        self.out.final_obs[i * obs_dim..(i + 1) * obs_dim].fill(0.0);
                        self.out.final_pilot_action[i] = -1;
                    }
                    self.done[i] = ended;
                    self.out.reset[i] = false;
                    self.out.steps[i] = s.steps;
                    pilot = s.pilot_action;
                    s.obs
                }
            };
            self.out.pilot_action[i] = pilot.map_or(-1, |a| a as i64);
            self.out.obs[i * obs_dim..(i + 1) * obs_dim].copy_from_slice(&obs);
            let g = gym.goal();
            self.out.goal[i * g.len()..(i + 1) * g.len()].copy_from_slice(&g);
            self.out.seed[i] = gym.episode_seed();
        }
        Ok(())
    }
}

fn lock(c: &Mutex<Chunk>) -> MutexGuard<'_, Chunk> {
    c.lock().unwrap_or_else(PoisonError::into_inner)
}

/// How long a waiting thread spins before it sleeps: a step of a few dozen scenes takes tens
/// of microseconds, and waking a sleeping thread on a virtual machine can take longer than
/// that (measured: two threads slower than one when each step woke a sleeping worker).
const SPIN: Duration = Duration::from_micros(200);

/// A counter one thread raises and another waits to see move: spinning first, then asleep.
#[derive(Default)]
struct Signal {
    raised: AtomicU64,
    lock: Mutex<()>,
    wake: Condvar,
}

impl Signal {
    fn raise(&self) {
        self.raised.fetch_add(1, Ordering::AcqRel);
        // Taken after the increment, so a waiter that checked before it is already asleep.
        let _g = self.lock.lock().unwrap_or_else(PoisonError::into_inner);
        self.wake.notify_all();
    }

    /// Waits until the counter differs from `seen`, and returns it.
    fn wait_past(&self, seen: u64) -> u64 {
        let start = Instant::now();
        let mut spins = 0u32;
        loop {
            let now = self.raised.load(Ordering::Acquire);
            if now != seen {
                return now;
            }
            spins = spins.wrapping_add(1);
            if spins.is_multiple_of(64) && start.elapsed() > SPIN {
                break;
            }
            std::hint::spin_loop();
        }
        let mut g = self.lock.lock().unwrap_or_else(PoisonError::into_inner);
        loop {
            let now = self.raised.load(Ordering::Acquire);
            if now != seen {
                return now;
            }
            g = self.wake.wait(g).unwrap_or_else(PoisonError::into_inner);
        }
    }
}

/// What a worker thread and the caller share.
#[derive(Default)]
struct Mailbox {
    go: Signal,
    done: Signal,
    stop: AtomicBool,
    result: Mutex<Option<Result<(), GymError>>>,
}

/// A worker thread stepping one chunk.
struct Worker {
    mail: Arc<Mailbox>,
    done_seen: u64,
    handle: Option<JoinHandle<()>>,
}

pub struct VectorEnv {
    chunks: Vec<Arc<Mutex<Chunk>>>,
    /// One per chunk after the first (the calling thread runs the first).
    workers: Vec<Worker>,
    num_envs: usize,
    obs_dim: usize,
    n_actions: usize,
    continuous: bool,
    /// Whether a step uses the workers (see [`super::tuner`]).
    tuner: Tuner,
}

impl VectorEnv {
    /// `envs` must agree on their sizes; `threads` is capped at the number of environments
    /// (and falls back to fewer where the platform cannot start a thread).
    pub fn new(envs: Vec<Box<dyn GymEnv>>, threads: usize) -> Result<VectorEnv, GymError> {
        Self::with_autoreset(envs, threads, Autoreset::NextStep)
    }

    pub fn with_autoreset(
        envs: Vec<Box<dyn GymEnv>>,
        threads: usize,
        mode: Autoreset,
    ) -> Result<VectorEnv, GymError> {
        let Some(first) = envs.first() else {
            return Err(GymError::Config(
                "a vector environment needs at least one".into(),
            ));
        };
        let (obs_dim, n_actions, continuous, goal_dim) = (
            first.obs_dim(),
            first.n_actions(),
            first.continuous(),
            first.goal().len(),
        );
        if envs.iter().any(|e| {
            e.obs_dim() != obs_dim
                || e.n_actions() != n_actions
                || e.continuous() != continuous
                || e.goal().len() != goal_dim
        }) {
            return Err(GymError::Config(
                "the environments of a vector environment must have the same spaces".into(),
            ));
        }
        let num_envs = envs.len();
        let threads = threads.clamp(1, num_envs);
        let per = num_envs.div_ceil(threads);
        let mut chunks = Vec::new();
        let mut rest = envs.into_iter();
        loop {
            let envs: Vec<_> = rest.by_ref().take(per).collect();
            if envs.is_empty() {
                break;
            }
            let n = envs.len();
            chunks.push(Arc::new(Mutex::new(Chunk {
                envs,
                done: vec![false; n],
                actions: vec![Action::Index(0); n],
                out: Batch::sized(n, obs_dim, goal_dim, mode),
                mode,
            })));
        }
        let mut workers = Vec::new();
        for chunk in chunks.iter().skip(1) {
            let mail = Arc::new(Mailbox::default());
            let (m, chunk) = (Arc::clone(&mail), Arc::clone(chunk));
            let spawned = std::thread::Builder::new()
                .name("vector-env".into())
                .spawn(move || {
                    let mut seen = 0;
                    loop {
                        seen = m.go.wait_past(seen);
                        if m.stop.load(Ordering::Acquire) {
                            break;
                        }
                        let r = lock(&chunk).step(obs_dim);
                        *m.result.lock().unwrap_or_else(PoisonError::into_inner) = Some(r);
                        m.done.raise();
                    }
                });
            match spawned {
                Ok(h) => workers.push(Worker {
                    mail,
                    done_seen: 0,
                    handle: Some(h),
                }),
                // No thread (a platform without them, or none left): the caller's thread
                // steps the chunks that have no worker.
                Err(_) => break,
            }
        }
        Ok(VectorEnv {
            chunks,
            workers,
            num_envs,
            obs_dim,
            n_actions,
            continuous,
            tuner: Tuner::default(),
        })
    }

    /// Whether the environments take throttles ([`VectorEnv::step_throttles`]).
    pub fn continuous(&self) -> bool {
        self.continuous
    }

    pub fn num_envs(&self) -> usize {
        self.num_envs
    }
    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }
    pub fn n_actions(&self) -> usize {
        self.n_actions
    }
    /// Threads stepping the environments, the caller's included.
    pub fn threads(&self) -> usize {
        1 + self.workers.len()
    }

    /// Visits every environment in order.
    pub fn for_each(&self, mut f: impl FnMut(usize, &dyn GymEnv)) {
        let mut i = 0;
        for c in &self.chunks {
            for e in &lock(c).envs {
                f(i, e.as_ref());
                i += 1;
            }
        }
    }

    /// Every environment's state (see [`super::recorded`]) and whether its next step is its
    /// autoreset; `None` if one keeps no state.
    pub fn snapshot(&self) -> Option<VectorSnapshot> {
        let mut envs = Vec::with_capacity(self.num_envs);
        for c in &self.chunks {
            let c = lock(c);
            for (e, &d) in c.envs.iter().zip(&c.done) {
                envs.push((e.snapshot()?, d));
            }
        }
        Some(VectorSnapshot { envs })
    }

    /// Puts a [`VectorEnv::snapshot`] back, on environments freshly built with the same
    /// arguments; refused, changing nothing that matters, if its count differs.
    pub fn restore(&mut self, s: &VectorSnapshot) -> Result<(), GymError> {
        if s.envs.len() != self.num_envs {
            return Err(GymError::Config(format!(
                "the saved state holds {} environments, this one {}",
                s.envs.len(),
                self.num_envs
            )));
        }
        let mut saved = s.envs.iter();
        for c in &self.chunks {
            let mut c = lock(c);
            let Chunk { envs, done, .. } = &mut *c;
            for (e, d) in envs.iter_mut().zip(done.iter_mut()) {
                let (snap, due) = saved.next().expect("counted above");
                e.restore(snap)?;
                *d = *due;
            }
        }
        Ok(())
    }

    /// Resets every environment: `(obs, pilot_action)` columns.
    /// Every environment's (goal, episode seed) now, in order: a reset's infos.
    pub fn episode_infos(&self) -> (Vec<f32>, Vec<u64>) {
        let (mut goals, mut seeds) = (Vec::new(), Vec::new());
        self.for_each(|_, e| {
            goals.extend(e.goal());
            seeds.push(e.episode_seed());
        });
        (goals, seeds)
    }

    pub fn reset(&mut self, seed: Option<u64>) -> Result<(Vec<f32>, Vec<i64>), GymError> {
        let seeds: Vec<_> = (0..self.num_envs as u64)
            .map(|i| seed.map(|s| s.wrapping_add(i)))
            .collect();
        self.reset_each(&seeds)
    }

    /// Resets environment `i` with `seeds[i]` (`None`: the next of its own stream), as
    /// Gymnasium's `reset(seed=[...])`. A wrong count is refused before any reset.
    pub fn reset_each(&mut self, seeds: &[Option<u64>]) -> Result<(Vec<f32>, Vec<i64>), GymError> {
        if seeds.len() != self.num_envs {
            return Err(GymError::Config(format!(
                "{} seeds for {} environments",
                seeds.len(),
                self.num_envs
            )));
        }
        let mut obs = Vec::with_capacity(self.num_envs * self.obs_dim);
        let mut pilot = Vec::with_capacity(self.num_envs);
        let mut seeds = seeds.iter();
        for c in &self.chunks {
            let mut c = lock(c);
            let Chunk { envs, done, .. } = &mut *c;
            for (e, d) in envs.iter_mut().zip(done.iter_mut()) {
                obs.extend(e.reset(*seeds.next().expect("counted above"))?);
                pilot.push(e.pilot_action().map_or(-1, |a| a as i64));
                *d = false;
            }
        }
        Ok((obs, pilot))
    }

    fn count(&self, n: usize) -> Result<(), GymError> {
        if n == self.num_envs {
            Ok(())
        } else {
            Err(GymError::Config(format!(
                "{n} actions for {} environments",
                self.num_envs
            )))
        }
    }

    /// Steps (or autoresets) every environment; see the module contract.
    pub fn step(&mut self, actions: &[i64]) -> Result<Batch, GymError> {
        self.count(actions.len())?;
        if self.continuous {
            return Err(GymError::ContinuousAction);
        }
        let checked = actions
            .iter()
            .map(|&a| action_index(a, self.n_actions).map(Action::Index))
            .collect::<Result<Vec<_>, _>>()?;
        self.run(&checked)
    }

    /// [`VectorEnv::step`] for continuous environments: one `[main, lateral]` throttle each,
    /// every one checked finite before any environment moves.
    pub fn step_throttles(&mut self, throttles: &[[f32; 2]]) -> Result<Batch, GymError> {
        self.count(throttles.len())?;
        if !self.continuous {
            return Err(GymError::DiscreteAction);
        }
        let checked = throttles
            .iter()
            .map(|&t| throttle_checked(t).map(Action::Throttle))
            .collect::<Result<Vec<_>, _>>()?;
        self.run(&checked)
    }

    fn run(&mut self, checked: &[Action]) -> Result<Batch, GymError> {
        let mut at = 0;
        for c in &self.chunks {
            let mut c = lock(c);
            let n = c.envs.len();
            c.actions.copy_from_slice(&checked[at..at + n]);
            at += n;
        }
        let started = Instant::now();
        let parallel = !self.workers.is_empty() && self.tuner.parallel();
        let mut first = Ok(());
        if parallel {
            for w in &self.workers {
                w.mail.go.raise();
            }
            // Worker k steps chunk k + 1; the caller the first chunk and any whose thread
            // could not start.
            for (i, c) in self.chunks.iter().enumerate() {
                if i == 0 || i > self.workers.len() {
                    first = first.and(lock(c).step(self.obs_dim));
                }
            }
            for w in &mut self.workers {
                w.done_seen = w.mail.done.wait_past(w.done_seen);
                let r = w
                    .mail
                    .result
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .take();
                first = first.and(r.unwrap_or_else(|| Err(worker_lost())));
            }
        } else {
            for c in &self.chunks {
                first = first.and(lock(c).step(self.obs_dim));
            }
        }
        if !self.workers.is_empty() {
            self.tuner.record(started.elapsed());
        }
        first?;
        let mut out = Batch::default();
        for c in &self.chunks {
            let c = lock(c);
            let b = &c.out;
            out.obs.extend_from_slice(&b.obs);
            out.reward.extend_from_slice(&b.reward);
            out.terminated.extend_from_slice(&b.terminated);
            out.truncated.extend_from_slice(&b.truncated);
            out.parts.extend_from_slice(&b.parts);
            out.outcome.extend_from_slice(&b.outcome);
            out.pilot_action.extend_from_slice(&b.pilot_action);
            out.reset.extend_from_slice(&b.reset);
            out.final_obs.extend_from_slice(&b.final_obs);
            out.final_pilot_action
                .extend_from_slice(&b.final_pilot_action);
            out.goal.extend_from_slice(&b.goal);
            out.seed.extend_from_slice(&b.seed);
            out.steps.extend_from_slice(&b.steps);
            out.final_goal.extend_from_slice(&b.final_goal);
            out.final_seed.extend_from_slice(&b.final_seed);
            out.final_steps.extend_from_slice(&b.final_steps);
        }
        Ok(out)
    }
}

fn worker_lost() -> GymError {
    GymError::Config("a vector environment's worker thread has stopped".into())
}

impl Drop for VectorEnv {
    fn drop(&mut self) {
        for mut w in self.workers.drain(..) {
            w.mail.stop.store(true, Ordering::Release);
            w.mail.go.raise();
            if let Some(h) = w.handle.take() {
                let _ = h.join();
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Bare, SceneId, SceneOptions};
    use sa_sim::Preset;
    use sa_sim::rng::SimRng;

    fn envs(n: usize) -> Vec<Box<dyn GymEnv>> {
        (0..n)
            .map(|_| {
                Box::new(
                    Bare::new(SceneId::Lander(Preset::Paper), &SceneOptions::default()).unwrap(),
                ) as Box<dyn GymEnv>
            })
            .collect()
    }

    fn play(threads: usize, steps: usize) -> Vec<Batch> {
        let mut v = VectorEnv::new(envs(5), threads).unwrap();
        v.reset(Some(40)).unwrap();
        let mut rng = SimRng::new(1);
        (0..steps)
            .map(|_| {
                let a: Vec<i64> = (0..5).map(|_| rng.int_inclusive(0, 5)).collect();
                v.step(&a).unwrap()
            })
            .collect()
    }

    #[test]
    fn a_restored_vector_env_continues_bit_for_bit_with_its_pending_autoresets() {
        use crate::recorded::Recorded;
        let recorded = |n: usize| -> Vec<Box<dyn GymEnv>> {
            (0..n)
                .map(|_| {
                    Box::new(Recorded::new(
                        Bare::new(SceneId::Lander(Preset::Paper), &SceneOptions::default())
                            .unwrap(),
                    )) as Box<dyn GymEnv>
                })
                .collect()
        };
        let mut a = VectorEnv::new(recorded(4), 2).unwrap();
        a.reset(Some(3)).unwrap();
        let mut rng = SimRng::new(8);
        let mut actions = || -> Vec<i64> { (0..4).map(|_| rng.int_inclusive(0, 5)).collect() };
        let mut pending = false;
        for _ in 0..400 {
            let b = a.step(&actions()).unwrap();
            pending = b.terminated.iter().zip(&b.truncated).any(|(t, u)| *t || *u);
            if pending {
                break;
            }
        }
        assert!(pending, "an episode ended, so an autoreset is due");
        let json = serde_json::to_string(&a.snapshot().unwrap()).unwrap();
        let mut b = VectorEnv::new(recorded(4), 1).unwrap();
        b.restore(&serde_json::from_str(&json).unwrap()).unwrap();
        for _ in 0..600 {
            let acts = actions();
            assert_eq!(a.step(&acts).unwrap(), b.step(&acts).unwrap());
        }
        assert!(VectorEnv::new(envs(2), 1).unwrap().snapshot().is_none());
        assert!(
            VectorEnv::new(recorded(3), 1)
                .unwrap()
                .restore(&a.snapshot().unwrap())
                .is_err()
        );
    }

    #[test]
    fn same_step_autoreset_returns_the_new_episode_and_keeps_the_last_observation() {
        let run = |mode| {
            // One action held throughout, so that the two modes' steps line up.
            let mut v = VectorEnv::with_autoreset(envs(3), 2, mode).unwrap();
            v.reset(Some(12)).unwrap();
            (0..900)
                .map(|_| v.step(&[0, 1, 2]).unwrap())
                .collect::<Vec<_>>()
        };
        let (next, same) = (run(Autoreset::NextStep), run(Autoreset::SameStep));
        let d = 8;
        let mut ended = 0;
        // Environment 0 under both modes: same-step folds next-step's reset step into the
        // step that ended the episode, so its steps run one ahead after each end.
        let mut j = 0;
        for b in &same[..600] {
            while next[j].reset[0] {
                j += 1;
            }
            let n = &next[j];
            assert_eq!(
                (b.reward[0], b.terminated[0], b.truncated[0]),
                (n.reward[0], n.terminated[0], n.truncated[0])
            );
            if b.terminated[0] || b.truncated[0] {
                ended += 1;
                assert!(b.reset[0]);
                assert_eq!(
                    &b.final_obs[..d],
                    &n.obs[..d],
                    "the last observation is kept"
                );
                assert_eq!(
                    &b.obs[..d],
                    &next[j + 1].obs[..d],
                    "the new episode's first"
                );
            } else {
                assert!(!b.reset[0]);
                assert_eq!(&b.obs[..d], &n.obs[..d]);
            }
            j += 1;
        }
        assert!(ended > 2, "episodes ended ({ended})");
        assert!(next.iter().all(|b| b.final_obs.is_empty()));
    }

    #[test]
    fn the_thread_count_changes_nothing() {
        let one = play(1, 300);
        assert_eq!(one, play(2, 300));
        assert_eq!(one, play(3, 300));
    }

    #[test]
    fn an_ended_episode_is_reset_on_the_next_step_with_its_action_ignored() {
        let batches = play(2, 300);
        let mut seen = 0;
        for w in batches.windows(2) {
            for i in 0..5 {
                if w[0].terminated[i] || w[0].truncated[i] {
                    seen += 1;
                    assert!(w[1].reset[i]);
                    assert_eq!(w[1].reward[i], 0.0);
                    assert!(!w[1].terminated[i] && !w[1].truncated[i]);
                } else {
                    assert!(!w[1].reset[i]);
                }
            }
        }
        assert!(seen > 5, "random play ends episodes ({seen})");
        // Environment i was reset with seed 40 + i, as a lone environment would be.
        let mut lone = Bare::new(SceneId::Lander(Preset::Paper), &SceneOptions::default()).unwrap();
        let v = VectorEnv::new(envs(3), 2).unwrap();
        let mut v = v;
        let (obs, _) = v.reset(Some(7)).unwrap();
        assert_eq!(&obs[16..24], lone.reset(Some(9)).unwrap().as_slice());
    }

    #[test]
    fn one_bad_action_is_refused_before_any_environment_moves() {
        let mut v = VectorEnv::new(envs(4), 2).unwrap();
        v.reset(Some(1)).unwrap();
        let before = v.step(&[1, 1, 1, 1]).unwrap();
        assert!(v.step(&[1, 1, 9, 1]).is_err());
        assert!(v.step(&[1, 1]).is_err());
        let mut steps = Vec::new();
        v.for_each(|_, e| steps.push(e.view()));
        let mut again = VectorEnv::new(envs(4), 2).unwrap();
        again.reset(Some(1)).unwrap();
        assert_eq!(again.step(&[1, 1, 1, 1]).unwrap(), before);
        let mut views = Vec::new();
        again.for_each(|_, e| views.push(e.view()));
        assert_eq!(steps, views);
    }
}
