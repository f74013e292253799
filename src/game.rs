//! The game as the page plays it, without the page: modes, the paper's key rules, the
//! fixed-rate clock, and NFQI training spread over frames.
//!
//! Contract: the caller (the page's frame loop, or a test) owns the loop. Each display frame
//! it calls [`Game::frame`] with the elapsed time and the held keys; the game steps the scene
//! at its own fixed rate (50 Hz for the lander) however fast the display refreshes, runs at
//! most a budget of training updates, and reports what happened. Data flows one way:
//! keys -> pilot action -> copilot -> scene step. Training happens between episodes, in
//! slices, with the same result as one call (the next episode waits for it).

use serde::Serialize;

use crate::agent::copilot::Copilot;
use crate::experiments::EpisodeRecord;
use crate::pilots::{Pilot, PilotKind};
use crate::sim::{Env, Outcome, SceneKind, make_env};
use crate::study::Trajectory;

const LANDER_COPILOT: &[u8] = include_bytes!("../assets/copilots/lander-noop.safetensors");
const QUADROTOR_COPILOT: &[u8] = include_bytes!("../assets/copilots/quadrotor-noop.safetensors");

/// The copilot shipped for a scene: trained with the no-op pilot, as in the paper (500
/// episodes, `sa train-copilot --pilot none --alpha 0`), ready to be fine-tuned online.
pub fn shipped_copilot(scene: SceneKind) -> Copilot {
    let body = match scene {
        SceneKind::Lander => LANDER_COPILOT,
        SceneKind::Quadrotor => QUADROTOR_COPILOT,
    };
    load_copilot(scene, body, None).expect("the shipped copilot loads (checked by a test)")
}

/// A copilot from a saved body and, optionally, its JSON record (else the embedded one).
pub fn load_copilot(
    scene: SceneKind,
    body: &[u8],
    json: Option<&str>,
) -> Result<Copilot, crate::agent::weights::WeightsError> {
    use crate::agent::weights;
    let env = make_env(scene);
    let json = match json {
        Some(j) => j.to_string(),
        None => weights::embedded_meta(body)?,
    };
    weights::load_new(scene.name(), env.obs_dim(), env.action_space(), body, &json)
}

/// Who flies.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// The person at the keyboard, alone.
    Human,
    /// The person with the copilot.
    HumanCopilot,
    /// The copilot alone (the no-op pilot at alpha 0); nothing to press, watch it.
    Copilot,
    /// A simulated pilot, alone.
    Simulated(PilotKind),
    /// A simulated pilot with the copilot.
    SimulatedCopilot(PilotKind),
}

impl Mode {
    pub fn assisted(self) -> bool {
        matches!(
            self,
            Mode::HumanCopilot | Mode::Copilot | Mode::SimulatedCopilot(_)
        )
    }

    /// Parses `human`, `human-copilot`, `copilot`, `laggy`, `laggy-copilot`, ...
    pub fn parse(s: &str) -> Result<Mode, String> {
        match s {
            "human" => Ok(Mode::Human),
            "human-copilot" => Ok(Mode::HumanCopilot),
            "copilot" => Ok(Mode::Copilot),
            other => {
                let (name, assisted) = match other.strip_suffix("-copilot") {
                    Some(n) => (n, true),
                    None => (other, false),
                };
                let kind: PilotKind = name.parse().map_err(|_| {
                    format!(
                        "unknown mode '{s}' (human, human-copilot, copilot, or a simulated pilot such as laggy or laggy-copilot)"
                    )
                })?;
                Ok(if assisted {
                    Mode::SimulatedCopilot(kind)
                } else {
                    Mode::Simulated(kind)
                })
            }
        }
    }

    pub fn name(self) -> String {
        match self {
            Mode::Human => "human".into(),
            Mode::HumanCopilot => "human-copilot".into(),
            Mode::Copilot => "copilot".into(),
            Mode::Simulated(k) => k.name().into(),
            Mode::SimulatedCopilot(k) => format!("{}-copilot", k.name()),
        }
    }
}

/// Keys held this frame, already mapped to the scene's controls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Keys {
    pub left: bool,
    pub right: bool,
    pub up: bool,
    pub down: bool,
    /// The explicit no-op key.
    pub noop: bool,
    /// Quadrotor yaw keys.
    pub yaw_left: bool,
    pub yaw_right: bool,
}

impl Keys {
    /// The keys as the bits a study record stores: 1 left, 2 right, 4 up, 8 down,
    /// 16 explicit no-op, 32 yaw left, 64 yaw right.
    pub fn bits(self) -> u8 {
        u8::from(self.left)
            | u8::from(self.right) << 1
            | u8::from(self.up) << 2
            | u8::from(self.down) << 3
            | u8::from(self.noop) << 4
            | u8::from(self.yaw_left) << 5
            | u8::from(self.yaw_right) << 6
    }

    pub fn any(self) -> bool {
        self.left
            || self.right
            || self.up
            || self.down
            || self.noop
            || self.yaw_left
            || self.yaw_right
    }
}

/// The human pilot's action and the alpha it is shared at, by the paper's rules: with no key
/// held the copilot flies alone (alpha 0); a held control key or the explicit no-op key is
/// shared at the configured alpha.
pub fn human_action(scene: SceneKind, keys: Keys, noop: usize, alpha: f32) -> (usize, f32) {
    if !keys.any() {
        return (noop, 0.0);
    }
    let space = make_env(scene).action_space();
    let a = match scene {
        SceneKind::Lander => {
            let steer = match (keys.left, keys.right) {
                (true, false) => 0,
                (false, true) => 2,
                _ => 1,
            };
            space.find(&[steer, u8::from(keys.up)])
        }
        SceneKind::Quadrotor => {
            // Arrows move in the drone's frame, Down descends; yaw on its own keys.
            let mv = if keys.left {
                0
            } else if keys.right {
                1
            } else if keys.up {
                2
            } else if keys.down {
                4
            } else {
                5
            };
            let yaw = match (keys.yaw_right, keys.yaw_left) {
                (true, false) => 0,
                (false, true) => 1,
                _ => 2,
            };
            space.find(&[mv, yaw])
        }
    };
    (a.unwrap_or(noop), alpha)
}

/// What one display frame did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameReport {
    pub ticks: u32,
    /// The copilot's executed action differed from the pilot's on the last tick.
    pub overrode: bool,
    /// The alpha used on the last tick.
    pub alpha: f32,
    /// Set when an episode ended during this frame.
    pub finished: Option<EpisodeRecord>,
    pub updates: u32,
}

/// Training status for the HUD.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct TrainStatus {
    pub pending: u32,
    pub total_updates: u64,
    pub replay: usize,
    pub last_loss: Option<f32>,
}

pub struct Game {
    pub scene: SceneKind,
    env: Box<dyn Env>,
    pub mode: Mode,
    /// The configured alpha (the human rules lower it to 0 while no key is held).
    pub alpha: f32,
    pub copilot: Copilot,
    pilot: Option<Box<dyn Pilot + Send>>,
    seed: u64,
    episode: u32,
    obs: Vec<f32>,
    acc: f64,
    pending_updates: u32,
    loss_sum: f64,
    loss_n: u32,
    pub last_loss: Option<f32>,
    /// Counts of finished episodes' outcomes, in `Outcome::ALL` order.
    pub outcomes: [u32; Outcome::ALL.len()],
    pub history: Vec<Outcome>,
    // The running episode's sums.
    general: f64,
    feedback: f64,
    overrides: u32,
    /// Pilot actions and executed actions of the running episode.
    pub trace: Vec<(u8, u8)>,
    /// Whether to learn from episodes (on unless the page turns it off).
    pub learning: bool,
    paused_between: f64,
    /// Seconds a finished episode stays on screen before the next one starts.
    pub between_episodes: f64,
    /// Whether to keep every step of the running episode in [`Game::steps`] (studies do).
    pub record_steps: bool,
    /// The running (or just finished) episode's steps, when `record_steps` is on.
    pub steps: Trajectory,
    /// The caller's clock (ms), stamped on recorded steps; the game never reads a clock.
    pub clock_ms: f64,
}

/// Seconds the finished episode stays on screen before the next one starts.
const BETWEEN_EPISODES: f64 = 1.0;
/// Ticks of catch-up at most per frame, so a long stall never turns into a burst of steps.
const MAX_TICKS_PER_FRAME: u32 = 5;

impl Game {
    pub fn new(
        scene: SceneKind,
        mode: Mode,
        alpha: f32,
        copilot: Copilot,
        seed: u64,
    ) -> Result<Self, String> {
        Game::with_env(make_env(scene), mode, alpha, copilot, seed)
    }

    /// A game on a scene built by the caller (a study's episode time limit, for one).
    pub fn with_env(
        mut env: Box<dyn Env>,
        mode: Mode,
        alpha: f32,
        copilot: Copilot,
        seed: u64,
    ) -> Result<Self, String> {
        let scene = env.kind();
        let pilot = match mode {
            Mode::Simulated(k) | Mode::SimulatedCopilot(k) => {
                Some(k.make(scene).map_err(|e| e.to_string())?)
            }
            _ => None,
        };
        if !(0.0..=1.0).contains(&alpha) {
            return Err(format!("alpha must be in [0, 1], got {alpha}"));
        }
        let obs = env.reset(seed);
        let mut g = Game {
            scene,
            env,
            mode,
            alpha,
            copilot,
            pilot,
            seed,
            episode: 0,
            obs,
            acc: 0.0,
            pending_updates: 0,
            loss_sum: 0.0,
            loss_n: 0,
            last_loss: None,
            outcomes: [0; Outcome::ALL.len()],
            history: Vec::new(),
            general: 0.0,
            feedback: 0.0,
            overrides: 0,
            trace: Vec::new(),
            learning: true,
            paused_between: 0.0,
            between_episodes: BETWEEN_EPISODES,
            record_steps: false,
            steps: Trajectory::default(),
            clock_ms: 0.0,
        };
        g.start_episode();
        Ok(g)
    }

    pub fn env(&self) -> &dyn Env {
        self.env.as_ref()
    }

    pub fn episode(&self) -> u32 {
        self.episode
    }

    pub fn episode_seed(&self) -> u64 {
        crate::experiments::episode_seed(self.seed, self.episode)
    }

    fn start_episode(&mut self) {
        let s = self.episode_seed();
        self.obs = self.env.reset(s);
        if let Some(p) = self.pilot.as_mut() {
            p.reset(s);
        }
        self.general = 0.0;
        self.feedback = 0.0;
        self.overrides = 0;
        self.trace.clear();
        self.steps.clear();
    }

    /// Starts episode `episode` now (a resumed study block), dropping the running one.
    pub fn restart_at(&mut self, episode: u32) {
        self.episode = episode;
        self.paused_between = 0.0;
        self.acc = 0.0;
        self.start_episode();
    }

    /// Whether the game is waiting between episodes (the last one shown, training done).
    pub fn between(&self) -> bool {
        self.paused_between > 0.0 && self.pending_updates == 0
    }

    pub fn training(&self) -> TrainStatus {
        TrainStatus {
            pending: self.pending_updates,
            total_updates: self.copilot.dqn.updates,
            replay: self.copilot.dqn.replay_len(),
            last_loss: self.last_loss,
        }
    }

    /// One display frame: `dt` seconds since the last one. Steps the scene at its fixed
    /// rate, then spends at most `update_budget` training updates.
    pub fn frame(&mut self, dt: f64, keys: Keys, update_budget: u32) -> FrameReport {
        let mut report = FrameReport {
            alpha: self.alpha,
            ..Default::default()
        };
        // Train first: the next episode waits for the last one's updates.
        if self.pending_updates > 0 {
            let n = self.pending_updates.min(update_budget);
            if let Some(l) = self.copilot.train_after_episode(n as usize) {
                self.loss_sum += f64::from(l) * f64::from(n);
                self.loss_n += n;
            }
            self.pending_updates -= n;
            report.updates = n;
            if self.pending_updates == 0 && self.loss_n > 0 {
                self.last_loss = Some((self.loss_sum / f64::from(self.loss_n)) as f32);
            }
            return report;
        }
        if self.paused_between > 0.0 {
            self.paused_between -= dt;
            if self.paused_between <= 0.0 {
                self.episode += 1;
                self.start_episode();
                self.acc = 0.0;
            }
            return report;
        }
        let tick = 1.0 / f64::from(self.env.fps());
        self.acc += dt.clamp(0.0, 0.25);
        while self.acc >= tick && report.ticks < MAX_TICKS_PER_FRAME {
            self.acc -= tick;
            report.ticks += 1;
            let (overrode, alpha, done) = self.tick(keys);
            report.overrode = overrode;
            report.alpha = alpha;
            if let Some(r) = done {
                report.finished = Some(r);
                self.acc = 0.0;
                break;
            }
        }
        if report.ticks == MAX_TICKS_PER_FRAME {
            // Far behind (a stall): drop the backlog rather than fast-forward.
            self.acc = self.acc.min(tick);
        }
        report
    }

    /// One fixed tick: pilot action, copilot, scene step, learning bookkeeping.
    fn tick(&mut self, keys: Keys) -> (bool, f32, Option<EpisodeRecord>) {
        let goal = self.env.goal();
        let noop = self.env.noop_action();
        let space = self.env.action_space();
        let (pilot_action, alpha) = match self.mode {
            Mode::Human | Mode::HumanCopilot => human_action(self.scene, keys, noop, self.alpha),
            Mode::Copilot => (noop, 0.0),
            Mode::Simulated(_) | Mode::SimulatedCopilot(_) => {
                let p = self.pilot.as_mut().expect("simulated modes have a pilot");
                (p.act(&self.obs, &goal, space), self.alpha)
            }
        };
        let assisted = self.mode.assisted();
        let (action, input) = if assisted {
            let input = self.copilot.input(&self.obs, pilot_action, &goal);
            self.copilot.alpha = alpha;
            let a = if self.learning {
                self.copilot.act(&input, pilot_action).0
            } else {
                self.copilot.act_greedy(&input, pilot_action)
            };
            (a, Some(input))
        } else {
            (pilot_action, None)
        };
        if self.record_steps {
            let t = &mut self.steps;
            t.t_ms.push(self.clock_ms);
            t.obs.push(self.obs.clone());
            t.pilot.push(pilot_action as u8);
            t.action.push(action as u8);
            t.overrode.push(assisted && action != pilot_action);
            t.keys.push(keys.bits());
            t.alpha.push(if assisted { alpha } else { 0.0 });
        }
        let step = self.env.step(action);
        self.general += f64::from(step.reward.general);
        self.feedback += f64::from(step.reward.feedback);
        let overrode = assisted && action != pilot_action;
        self.overrides += u32::from(overrode);
        self.trace.push((pilot_action as u8, action as u8));
        if let (true, Some(input)) = (self.learning, input) {
            // The stored next input pairs the next observation with this tick's pilot
            // action: the next one is not known until the next frame's keys.
            let next = self.copilot.input(&step.obs, pilot_action, &goal);
            self.copilot.record(
                input,
                action,
                step.reward.general + step.reward.feedback,
                next,
                step.outcome.is_some(),
            );
        }
        self.obs = step.obs;
        let done = step.outcome.map(|o| self.finish(o));
        (overrode, alpha, done)
    }

    fn finish(&mut self, outcome: Outcome) -> EpisodeRecord {
        let idx = Outcome::ALL.iter().position(|o| *o == outcome).unwrap_or(0);
        self.outcomes[idx] += 1;
        self.history.push(outcome);
        if self.mode.assisted() && self.learning {
            self.pending_updates = self.env.steps();
            self.loss_sum = 0.0;
            self.loss_n = 0;
        }
        self.paused_between = self.between_episodes.max(1e-3);
        EpisodeRecord {
            episode: self.episode,
            seed: self.episode_seed(),
            outcome,
            success: outcome == Outcome::Success,
            crash: outcome.is_crash(),
            steps: self.env.steps(),
            return_general: self.general,
            return_feedback: self.feedback,
            return_goal_shaping: 0.0,
            overrides: self.overrides,
            loss: None,
        }
    }

    pub fn successes(&self) -> u32 {
        self.history
            .iter()
            .filter(|o| **o == Outcome::Success)
            .count() as u32
    }

    pub fn crashes(&self) -> u32 {
        self.history.iter().filter(|o| o.is_crash()).count() as u32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::agent::copilot::PilotInput;
    use crate::agent::dqn::DqnConfig;

    fn copilot(scene: SceneKind) -> Copilot {
        let env = make_env(scene);
        Copilot::new(
            env.obs_dim(),
            env.action_space(),
            PilotInput::OneHot,
            0.6,
            DqnConfig {
                learning_starts: 50,
                ..DqnConfig::default()
            },
            0,
        )
    }

    #[test]
    fn no_key_means_alpha_zero_and_a_key_the_configured_alpha() {
        let noop = 1;
        assert_eq!(
            human_action(SceneKind::Lander, Keys::default(), noop, 0.6),
            (noop, 0.0)
        );
        let up = Keys {
            up: true,
            ..Keys::default()
        };
        assert_eq!(human_action(SceneKind::Lander, up, noop, 0.6), (4, 0.6));
        let explicit = Keys {
            noop: true,
            ..Keys::default()
        };
        assert_eq!(
            human_action(SceneKind::Lander, explicit, noop, 0.6),
            (noop, 0.6)
        );
        let left_up = Keys {
            left: true,
            up: true,
            ..Keys::default()
        };
        assert_eq!(
            human_action(SceneKind::Lander, left_up, noop, 0.6),
            (3, 0.6)
        );
    }

    #[test]
    fn the_scene_steps_at_its_own_rate_whatever_the_display_rate() {
        let count = |hz: f64| {
            let mut g = Game::new(
                SceneKind::Lander,
                Mode::Human,
                0.6,
                copilot(SceneKind::Lander),
                0,
            )
            .unwrap();
            let mut ticks = 0;
            for _ in 0..(hz as usize) {
                let r = g.frame(1.0 / hz, Keys::default(), 0);
                ticks += r.ticks;
                if r.finished.is_some() {
                    break;
                }
            }
            ticks
        };
        // One second of frames at 60, 120 and 144 Hz: 50 ticks each (one may straddle).
        for hz in [60.0, 120.0, 144.0] {
            let t = count(hz);
            assert!((49..=50).contains(&t), "{hz} Hz: {t} ticks");
        }
    }

    #[test]
    fn a_stall_does_not_fast_forward() {
        let mut g = Game::new(
            SceneKind::Lander,
            Mode::Human,
            0.6,
            copilot(SceneKind::Lander),
            0,
        )
        .unwrap();
        let r = g.frame(3.0, Keys::default(), 0);
        assert!(r.ticks <= MAX_TICKS_PER_FRAME);
    }

    #[test]
    fn assisted_episodes_train_in_slices_before_the_next_starts() {
        let mut g = Game::new(
            SceneKind::Quadrotor,
            Mode::SimulatedCopilot(PilotKind::Noisy),
            0.5,
            copilot(SceneKind::Quadrotor),
            3,
        )
        .unwrap();
        let mut finished = 0;
        let mut trained = 0;
        for _ in 0..20_000 {
            let r = g.frame(1.0 / 60.0, Keys::default(), 64);
            trained += r.updates;
            if r.finished.is_some() {
                finished += 1;
                assert_eq!(g.training().pending, g.env().steps());
            }
            if r.updates > 0 {
                assert_eq!(r.ticks, 0, "the scene stepped while training");
                assert!(r.updates <= 64);
            }
            if finished == 3 && g.training().pending == 0 {
                break;
            }
        }
        assert_eq!(finished, 3);
        assert!(trained > 0);
        assert_eq!(g.history.len(), 3);
    }

    #[test]
    fn shipped_copilots_load_with_a_pilot_input() {
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            let c = shipped_copilot(scene);
            assert_eq!(c.input_mode, PilotInput::OneHot);
            assert!(c.dqn.updates > 0);
        }
        assert!(load_copilot(SceneKind::Lander, b"not weights", None).is_err());
    }

    #[test]
    fn recorded_steps_replay_to_the_same_observations() {
        let env = crate::sim::make_env_limited(SceneKind::Lander, Some(120));
        let mut g = Game::with_env(
            env,
            Mode::HumanCopilot,
            0.6,
            shipped_copilot(SceneKind::Lander),
            5,
        )
        .unwrap();
        g.record_steps = true;
        g.restart_at(2);
        let keys = Keys {
            up: true,
            ..Keys::default()
        };
        let mut finished = None;
        for i in 0..2_000 {
            g.clock_ms = f64::from(i) * 16.0;
            let r = g.frame(
                1.0 / 60.0,
                if i % 3 == 0 { keys } else { Keys::default() },
                0,
            );
            if let Some(f) = r.finished {
                finished = Some(f);
                break;
            }
        }
        let f = finished.expect("the 120-tick limit ends the episode");
        assert_eq!(f.episode, 2);
        let t = &g.steps;
        assert_eq!(t.len(), f.steps as usize);
        assert!(t.keys.contains(&4) && t.keys.contains(&0));
        assert!(t.alpha.iter().all(|&a| a == 0.0 || a == 0.6));
        let mut env = crate::sim::make_env_limited(SceneKind::Lander, Some(120));
        let mut obs = env.reset(f.seed);
        for (o, &a) in t.obs.iter().zip(&t.action) {
            assert_eq!(*o, obs);
            obs = env.step(usize::from(a)).obs;
        }
        assert_eq!(env.outcome(), Some(f.outcome));
    }

    #[test]
    fn modes_parse_and_bad_ones_are_named() {
        assert_eq!(
            Mode::parse("laggy-copilot").unwrap(),
            Mode::SimulatedCopilot(PilotKind::Laggy)
        );
        assert_eq!(Mode::parse("copilot").unwrap(), Mode::Copilot);
        assert_eq!(Mode::parse("noisy").unwrap().name(), "noisy");
        assert!(Mode::parse("robot").unwrap_err().contains("robot"));
    }
}
