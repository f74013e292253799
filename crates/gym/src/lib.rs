//! Gymnasium's semantics over the one episode step: what the Python package binds, usable from
//! Rust too.
//!
//! Contract:
//! - [`GymEnv`] is one environment as Gymnasium sees it: `reset(seed)` then `step(action)`,
//!   each step saying `terminated` (the task ended: success, crash, leaving, landing off
//!   target) apart from `truncated` (the time limit), with the reward split and the hidden
//!   goal beside the learner's scalar reward. Every step goes through [`Episode`].
//! - Seeds: `reset(Some(s))` plays the episode of seed `s` (the same trajectory the golden
//!   tests hash for `s`) and seeds the stream later unseeded resets draw from; `reset(None)`
//!   before any seed is refused (the Python layer passes its own entropy).
//! - A bad action or a step after the episode ended is refused with [`GymError`] and changes
//!   nothing.
//! - [`Bare`] is a scene alone (reward: the sum of all three parts, Gymnasium's return);
//!   [`assisted::Assisted`] is the paper's copilot MDP with a simulated pilot inside;
//!   [`vector::VectorEnv`] steps many of either in one call.

pub mod assisted;
pub mod recorded;
pub mod tuner;
pub mod vector;

use core::str::FromStr;

use serde::{Deserialize, Serialize};

use sa_episode::episode::Episode;
use sa_sim::rng::SimRng;
use sa_sim::{
    Env, EnvConfig, EnvConfigError, LanderTask, Outcome, Preset, Reward, SceneKind, SceneView,
    Step, Throttle, Wind,
};

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GymError {
    #[error("action {action} is not in the action space (0..{n})")]
    InvalidAction { action: i64, n: usize },
    #[error("throttle [{0}, {1}] is not a pair of finite numbers")]
    InvalidThrottle(f32, f32),
    #[error(
        "this environment is continuous (continuous=True): its action is the [main, lateral] \
         throttle, not an index"
    )]
    ContinuousAction,
    #[error("this environment takes an action index: a throttle needs continuous=True")]
    DiscreteAction,
    #[error("the episode has ended: call reset() before stepping again")]
    ResetNeeded,
    /// A step before any reset said "the episode has ended" of an episode never begun.
    #[error("step() before reset(): call reset() first")]
    NotReset,
    #[error("reset needs a seed the first time")]
    Unseeded,
    #[error("{0}")]
    Config(String),
}

/// One step as Gymnasium reports it, plus what the library knows beside it.
#[derive(Clone, Debug, PartialEq)]
pub struct GymStep {
    pub obs: Vec<f32>,
    /// What the learner is paid: the bare scene's total, the assisted copilot's general +
    /// feedback.
    pub reward: f32,
    pub terminated: bool,
    pub truncated: bool,
    pub parts: Reward,
    pub outcome: Option<Outcome>,
    /// The assisted environment's pilot action for the next decision (the one control sharing
    /// takes); `None` for a bare scene or at the end.
    pub pilot_action: Option<usize>,
    /// Ticks since reset.
    pub steps: u32,
}

/// The time limit is truncation; every other ending is termination.
pub fn ending(outcome: Option<Outcome>) -> (bool, bool) {
    match outcome {
        None => (false, false),
        Some(Outcome::Timeout) => (false, true),
        Some(_) => (true, false),
    }
}

/// One environment with Gymnasium's step semantics (see the module contract).
pub trait GymEnv: Send {
    fn obs_dim(&self) -> usize;
    fn n_actions(&self) -> usize;
    /// `[low, high]` per observation component.
    fn obs_bounds(&self) -> Vec<[f32; 2]>;
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, GymError>;
    fn step(&mut self, action: i64) -> Result<GymStep, GymError>;
    /// The seed of the episode running now.
    fn episode_seed(&self) -> u64;
    /// The private goal of the episode (the lander's pad x; the quadrotor's bearing).
    fn goal(&self) -> Vec<f32>;
    /// The assisted environment's pilot action for the current observation.
    fn pilot_action(&self) -> Option<usize> {
        None
    }
    /// Gymnasium's continuous lander: actions are `[main, lateral]` throttles
    /// ([`GymEnv::step_throttle`]), and [`GymEnv::step`] is refused.
    fn continuous(&self) -> bool {
        false
    }
    /// One step on a throttle (see [`Throttle`]), each part clipped to [-1, 1].
    fn step_throttle(&mut self, _: [f32; 2]) -> Result<GymStep, GymError> {
        Err(GymError::DiscreteAction)
    }
    fn view(&self) -> SceneView;
    /// The state a copy needs, for an environment that keeps it ([`recorded::Recorded`]).
    fn snapshot(&self) -> Option<recorded::Snapshot> {
        None
    }
    /// Puts a snapshot back: see [`recorded::Recorded`].
    fn restore(&mut self, _: &recorded::Snapshot) -> Result<(), GymError> {
        Err(GymError::Config(
            "this environment keeps no state to restore".into(),
        ))
    }
}

/// The environments the package registers, by the name it gives them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SceneId {
    /// The paper's lander task (random pad, six actions) under a preset.
    Lander(Preset),
    /// Gymnasium's LunarLander-v3 task on our physics.
    GymLander,
    /// The quadrotor; its scene is the same under both presets, its pilots follow the preset.
    Quadrotor(Preset),
}

impl FromStr for SceneId {
    type Err = GymError;
    fn from_str(s: &str) -> Result<Self, GymError> {
        Ok(match s {
            "lander" | "lander-paper" => SceneId::Lander(Preset::Paper),
            "lander-authors" => SceneId::Lander(Preset::Authors),
            "gym-lander" => SceneId::GymLander,
            "quadrotor" | "quadrotor-paper" => SceneId::Quadrotor(Preset::Paper),
            "quadrotor-authors" => SceneId::Quadrotor(Preset::Authors),
            other => {
                return Err(GymError::Config(format!(
                    "unknown scene '{}': expected lander-paper, lander-authors, gym-lander, \
                     quadrotor-paper or quadrotor-authors",
                    cut(other)
                )));
            }
        })
    }
}

impl SceneId {
    /// The name [`FromStr`] reads back (the preset always spelled out).
    pub fn name(self) -> &'static str {
        match self {
            SceneId::Lander(Preset::Paper) => "lander-paper",
            SceneId::Lander(Preset::Authors) => "lander-authors",
            SceneId::GymLander => "gym-lander",
            SceneId::Quadrotor(Preset::Paper) => "quadrotor-paper",
            SceneId::Quadrotor(Preset::Authors) => "quadrotor-authors",
        }
    }
}

impl std::fmt::Display for SceneId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings a caller may change, all optional (the scene's defaults otherwise). Written
/// back as JSON (`Serialize`) when a Python environment is pickled.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SceneOptions {
    pub max_episode_steps: Option<u32>,
    /// Gymnasium's `enable_wind`, `wind_power` and `turbulence_power` (the Gymnasium lander).
    pub enable_wind: bool,
    pub wind_power: Option<f32>,
    pub turbulence_power: Option<f32>,
    /// Gymnasium's `continuous` (the lander, either task, bare): the action is the
    /// `[main, lateral]` throttle.
    pub continuous: bool,
    /// Gymnasium's `gravity` (the lander, either task), in (-12, 0).
    pub gravity: Option<f32>,
}

/// A user's string, cut to what an error message should echo.
pub fn cut(s: &str) -> String {
    const MAX: usize = 80;
    match s.char_indices().nth(MAX) {
        Some((i, _)) => format!("{}...", &s[..i]),
        None => s.to_string(),
    }
}

impl SceneId {
    pub fn preset(self) -> Preset {
        match self {
            SceneId::Lander(p) | SceneId::Quadrotor(p) => p,
            SceneId::GymLander => Preset::Paper,
        }
    }

    /// Builds the scene, refusing options it does not take or values that would break it.
    pub fn build(self, opts: &SceneOptions) -> Result<Box<dyn Env + Send>, GymError> {
        let windy =
            opts.enable_wind || opts.wind_power.is_some() || opts.turbulence_power.is_some();
        let (scene, task) = match self {
            SceneId::Lander(_) => (SceneKind::Lander, LanderTask::Paper),
            SceneId::GymLander => (SceneKind::Lander, LanderTask::Gym),
            SceneId::Quadrotor(_) => (SceneKind::Quadrotor, LanderTask::Paper),
        };
        // Gymnasium's wind: on with enable_wind, its powers defaulting to Gymnasium's; the
        // powers alone are refused off the Gymnasium lander, as wind itself is.
        let wind = match (windy, opts.enable_wind) {
            (false, _) => None,
            (true, true) => {
                let d = Wind::default();
                Some(Wind {
                    power: opts.wind_power.unwrap_or(d.power),
                    turbulence: opts.turbulence_power.unwrap_or(d.turbulence),
                })
            }
            (true, false) if self != SceneId::GymLander => {
                return Err(GymError::Config(
                    EnvConfigError::WindNeedsGymTask.to_string(),
                ));
            }
            (true, false) => None,
        };
        let env = EnvConfig {
            task,
            wind,
            gravity: opts.gravity,
            max_steps: opts.max_episode_steps,
            ..EnvConfig::new(scene).preset(self.preset())
        }
        .build()
        .map_err(|e| GymError::Config(e.to_string()))?;
        if opts.continuous && !env.steps_throttle() {
            return Err(GymError::Config(
                "continuous is an option of the lander: the quadrotor's actions are discrete"
                    .into(),
            ));
        }
        Ok(env)
    }
}

/// The seeds of one environment's episodes: the one asked for, else the next of a stream
/// seeded by the last one asked for.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Seeds(Option<SimRng>);

impl Seeds {
    pub fn next(&mut self, seed: Option<u64>) -> Result<u64, GymError> {
        match seed {
            Some(s) => {
                self.0 = Some(SimRng::new(s ^ 0x5eed_5eed_5eed_5eed));
                Ok(s)
            }
            None => Ok(self.0.as_mut().ok_or(GymError::Unseeded)?.next_u64()),
        }
    }
}

/// Checks a throttle from outside: both parts finite (clipping to [-1, 1] is the scene's).
pub(crate) fn throttle_checked(t: [f32; 2]) -> Result<[f32; 2], GymError> {
    match t {
        [m, l] if m.is_finite() && l.is_finite() => Ok(t),
        [m, l] => Err(GymError::InvalidThrottle(m, l)),
    }
}

/// Checks an action from outside against the space.
pub(crate) fn action_index(action: i64, n: usize) -> Result<usize, GymError> {
    usize::try_from(action)
        .ok()
        .filter(|&a| a < n)
        .ok_or(GymError::InvalidAction { action, n })
}

/// A scene alone, with Gymnasium's semantics.
pub struct Bare {
    env: Box<dyn Env + Send>,
    episode: Option<Episode>,
    seeds: Seeds,
    continuous: bool,
}

impl Bare {
    pub fn new(id: SceneId, opts: &SceneOptions) -> Result<Self, GymError> {
        Ok(Bare {
            env: id.build(opts)?,
            episode: None,
            seeds: Seeds::default(),
            continuous: opts.continuous,
        })
    }

    /// The scene, and the running episode if a step may be taken in it.
    fn running(&mut self) -> Result<(&mut dyn Env, &mut Episode), GymError> {
        match &mut self.episode {
            Some(ep) if ep.outcome().is_none() => Ok((self.env.as_mut(), ep)),
            Some(_) => Err(GymError::ResetNeeded),
            None => Err(GymError::NotReset),
        }
    }

    pub fn env(&self) -> &dyn Env {
        self.env.as_ref()
    }
}

/// What a scene's step means to Gymnasium.
pub(crate) fn gym_step(step: Step, reward: f32, steps: u32) -> GymStep {
    let (terminated, truncated) = ending(step.outcome);
    GymStep {
        obs: step.obs,
        reward,
        terminated,
        truncated,
        parts: step.reward,
        outcome: step.outcome,
        pilot_action: None,
        steps,
    }
}

impl GymEnv for Bare {
    fn obs_dim(&self) -> usize {
        self.env.obs_dim()
    }
    fn n_actions(&self) -> usize {
        self.env.action_space().len()
    }
    fn obs_bounds(&self) -> Vec<[f32; 2]> {
        self.env.spec().obs_bounds.to_vec()
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, GymError> {
        let seed = self.seeds.next(seed)?;
        let ep = Episode::begin(self.env.as_mut(), 0, seed);
        let obs = ep.obs().to_vec();
        self.episode = Some(ep);
        Ok(obs)
    }
    fn step(&mut self, action: i64) -> Result<GymStep, GymError> {
        if self.continuous {
            return Err(GymError::ContinuousAction);
        }
        let a = action_index(action, self.n_actions())?;
        let (env, ep) = self.running()?;
        let tick = ep.step(env, a, None);
        let reward = tick.step.reward.total();
        Ok(gym_step(tick.step, reward, self.env.steps()))
    }
    fn continuous(&self) -> bool {
        self.continuous
    }
    fn step_throttle(&mut self, throttle: [f32; 2]) -> Result<GymStep, GymError> {
        if !self.continuous {
            return Err(GymError::DiscreteAction);
        }
        let [main, lateral] = throttle_checked(throttle)?;
        let (env, ep) = self.running()?;
        let step = ep.step_throttle(env, Throttle { main, lateral });
        let reward = step.reward.total();
        Ok(gym_step(step, reward, self.env.steps()))
    }
    fn episode_seed(&self) -> u64 {
        self.episode.as_ref().map_or(0, |e| e.seed)
    }
    fn goal(&self) -> Vec<f32> {
        self.env.goal()
    }
    fn view(&self) -> SceneView {
        self.env.view()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_episode::golden;
    use sa_sim::hash::TrajectoryHash;

    fn bare(id: SceneId) -> Bare {
        Bare::new(id, &SceneOptions::default()).unwrap()
    }

    /// The Python package kept its arguments as strings and parsed them on every build; it
    /// now parses them once and writes these back when pickled, so both must read back.
    #[test]
    fn scene_ids_and_options_read_back_what_they_write() {
        for id in [
            SceneId::Lander(Preset::Paper),
            SceneId::Lander(Preset::Authors),
            SceneId::GymLander,
            SceneId::Quadrotor(Preset::Paper),
            SceneId::Quadrotor(Preset::Authors),
        ] {
            assert_eq!(id.name().parse::<SceneId>().unwrap(), id);
        }
        let opts = SceneOptions {
            max_episode_steps: Some(3000),
            gravity: Some(-6.5),
            wind_power: Some(0.1),
            continuous: true,
            ..SceneOptions::default()
        };
        let json = serde_json::to_string(&opts).unwrap();
        assert_eq!(serde_json::from_str::<SceneOptions>(&json).unwrap(), opts);
    }

    #[test]
    fn random_rollouts_stay_within_every_scenes_observation_bounds() {
        for id in [
            SceneId::Lander(Preset::Paper),
            SceneId::Lander(Preset::Authors),
            SceneId::GymLander,
            SceneId::Quadrotor(Preset::Paper),
        ] {
            let mut gym = bare(id);
            let bounds = gym.obs_bounds();
            let mut rng = SimRng::new(3);
            let check = |o: &[f32], at: &str| {
                assert_eq!(o.len(), bounds.len());
                for (i, (v, [lo, hi])) in o.iter().zip(&bounds).enumerate() {
                    if id == SceneId::GymLander && (i == 1 || i == 4) {
                        continue; // Gymnasium's own height and angle bounds, see GYM_SPEC
                    }
                    assert!(
                        lo <= v && v <= hi,
                        "{id:?} {at}: obs[{i}] = {v} outside [{lo}, {hi}]"
                    );
                }
            };
            for ep in 0..40 {
                check(&gym.reset(Some(ep)).unwrap(), "reset");
                // Half the episodes hold one action throughout, to reach the walls.
                let hold = (ep % 2 == 0).then(|| rng.int_inclusive(0, gym.n_actions() as i64 - 1));
                loop {
                    let a =
                        hold.unwrap_or_else(|| rng.int_inclusive(0, gym.n_actions() as i64 - 1));
                    let s = gym.step(a).unwrap();
                    check(&s.obs, "step");
                    if s.terminated || s.truncated {
                        break;
                    }
                }
            }
        }
    }

    #[test]
    fn a_seeded_reset_plays_the_golden_trajectory_of_that_seed() {
        // What `golden::paper_lander` hashes (seeds 11..15, its action stream, every value's
        // bits), played through a Bare env: the committed constant must come out.
        let mut gym = bare(SceneId::Lander(Preset::Paper));
        let mut h = TrajectoryHash::default();
        let mut actions = SimRng::new(11 ^ 0xa5a5);
        for seed in 11..15 {
            h.f32s(&gym.reset(Some(seed)).unwrap());
            h.f32s(&gym.goal());
            let mut steps = 0;
            for _ in 0..1000 {
                let s = gym.step(actions.int_inclusive(0, 5)).unwrap();
                steps += 1;
                h.f32s(&s.obs);
                h.f32s(&[s.parts.general, s.parts.feedback, s.parts.goal_shaping]);
                if let Some(o) = s.outcome {
                    h.bytes(o.name().as_bytes());
                    break;
                }
            }
            h.u32(steps);
        }
        assert_eq!(h.finish(), golden::PAPER_LANDER);
    }

    #[test]
    fn unseeded_resets_follow_the_last_seed_and_are_refused_before_any() {
        let mut gym = bare(SceneId::Quadrotor(Preset::Paper));
        assert_eq!(gym.reset(None), Err(GymError::Unseeded));
        let a = gym.reset(Some(5)).unwrap();
        let b1 = gym.reset(None).unwrap();
        let b2 = gym.reset(None).unwrap();
        assert_eq!(gym.reset(Some(5)).unwrap(), a);
        assert_eq!(gym.reset(None).unwrap(), b1);
        assert_eq!(gym.reset(None).unwrap(), b2);
        assert_ne!(b1, b2);
    }

    #[test]
    fn a_bad_action_or_a_step_after_the_end_is_refused_and_changes_nothing() {
        let mut gym = bare(SceneId::GymLander);
        gym.reset(Some(1)).unwrap();
        for bad in [-1, 4, i64::MAX] {
            assert_eq!(
                gym.step(bad),
                Err(GymError::InvalidAction { action: bad, n: 4 })
            );
        }
        assert_eq!(gym.env().steps(), 0);
        let end = loop {
            let s = gym.step(2).unwrap();
            if s.terminated || s.truncated {
                break s;
            }
        };
        assert_eq!(gym.step(0), Err(GymError::ResetNeeded));
        assert_eq!(gym.env().steps(), end.steps);
    }

    #[test]
    fn the_time_limit_is_truncation_and_a_crash_termination() {
        let opts = SceneOptions {
            max_episode_steps: Some(5),
            ..Default::default()
        };
        let mut gym = Bare::new(SceneId::Lander(Preset::Paper), &opts).unwrap();
        gym.reset(Some(2)).unwrap();
        let last = (0..5).map(|_| gym.step(1).unwrap()).last().unwrap();
        assert_eq!((last.terminated, last.truncated), (false, true));
        let mut gym = bare(SceneId::Lander(Preset::Paper));
        gym.reset(Some(2)).unwrap();
        let last = loop {
            let s = gym.step(1).unwrap();
            if s.terminated || s.truncated {
                break s;
            }
        };
        assert_eq!(last.outcome, Some(Outcome::Crash), "free fall crashes");
        assert_eq!((last.terminated, last.truncated), (true, false));
    }

    #[test]
    fn wind_is_refused_outside_the_gymnasium_lander_and_bad_limits_everywhere() {
        let windy = SceneOptions {
            enable_wind: true,
            ..Default::default()
        };
        assert!(Bare::new(SceneId::GymLander, &windy).is_ok());
        assert!(Bare::new(SceneId::Quadrotor(Preset::Paper), &windy).is_err());
        assert!(Bare::new(SceneId::Lander(Preset::Paper), &windy).is_err());
        let zero = SceneOptions {
            max_episode_steps: Some(0),
            ..Default::default()
        };
        assert!(Bare::new(SceneId::Quadrotor(Preset::Paper), &zero).is_err());
        let storm = SceneOptions {
            enable_wind: true,
            wind_power: Some(f32::NAN),
            ..Default::default()
        };
        assert!(Bare::new(SceneId::GymLander, &storm).is_err());
        assert!("lander-nope".parse::<SceneId>().is_err());
    }
}
