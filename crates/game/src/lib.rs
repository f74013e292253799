//! The game as the page plays it, without the page: the fixed-rate clock, the modes, and
//! NFQI training spread over frames.
//!
//! Contract: the caller (the page's frame loop, or a test) owns the loop. Each display frame
//! it calls [`Game::frame`] with the elapsed time and the held keys; the game steps the scene
//! at its own fixed rate (50 Hz for the lander) however fast the display refreshes, runs at
//! most a budget of training updates, and reports what happened. Every tick goes through
//! [`sa_episode::episode::Episode::step`], the step the experiments use, so a copilot learns the
//! same from a person as from a simulated pilot. Training happens between episodes, in
//! slices, with the same result as one call (the next episode waits for it).

pub mod input;
pub mod mode;
pub mod protocol;
pub mod rehearsal;
pub mod remote;
pub mod settings;
pub mod solo;
pub mod task;

use serde::Serialize;

use sa_agent::copilot::Copilot;
use sa_agent::sharing::SharingRule;
use sa_agent::weights::{self, WeightsError};
use sa_episode::episode::{Assist, Episode, EpisodeRecord, Trajectory, episode_seed};
use sa_episode::pilots::decoding::DecoderKind;
use sa_episode::pilots::{Pilot, PilotKind};
use sa_episode::shipped::Shipped;
use sa_sim::{Env, EnvConfig, Outcome, Preset, SceneKind};

pub use input::{Keys, human_action};
pub use mode::Mode;

/// The copilot shipped for a scene: trained with the no-op pilot, as in the paper (500
/// episodes, `sa train-copilot --pilot none --alpha 0`), ready to be fine-tuned online.
pub fn shipped_copilot(scene: SceneKind) -> Copilot {
    let body = Shipped::copilot(scene).bytes();
    load_copilot(scene, body, None).expect("the shipped copilot loads (checked by a test)")
}

pub use sa_episode::pilots::decoding::{PAGE_RECURRENCE, recurrent_copilot};

/// The shipped networks a page needs: the scene's copilot always (free play and studies
/// start from it or fall back to it); the optimal pilot when the mode's simulated pilot is
/// built on it, a goal decoder is on (the Bayesian decoder's user model, and the warm start
/// of every decoded copilot) or the copilot intervenes (`intervenes`: intervention's judge);
/// the LSTM decoder only for `lstm`.
pub fn networks_needed(
    scene: SceneKind,
    preset: Preset,
    mode: Mode,
    decoder: DecoderKind,
    rules: &[SharingRule],
) -> Vec<Shipped> {
    // Intervention and IDA are judged by the optimal pilot's network; the diffusion rules
    // act through the diffusion copilot.
    let intervenes = rules.iter().any(|r| match r {
        SharingRule::Intervention(_) => true,
        SharingRule::Diffusion(d) => d.ida,
        _ => false,
    });
    let diffuses = rules.iter().any(|r| matches!(r, SharingRule::Diffusion(_)));
    let pilot = match mode {
        Mode::Simulated(k) | Mode::SimulatedCopilot(k) => Some(k),
        Mode::Human | Mode::HumanCopilot | Mode::Copilot => None,
    };
    let mut out = vec![Shipped::copilot(scene)];
    if intervenes || decoder != DecoderKind::Raw || pilot.is_some_and(PilotKind::uses_optimal_pilot)
    {
        out.push(Shipped::optimal_pilot(scene, preset));
    }
    if decoder == DecoderKind::Lstm {
        out.push(Shipped::goal_decoder(scene, preset));
    }
    if diffuses {
        out.push(Shipped::diffusion(scene, preset));
    }
    out
}

/// A copilot for `scene` from a saved body and, optionally, its JSON record.
pub fn load_copilot(
    scene: SceneKind,
    body: &[u8],
    json: Option<&str>,
) -> Result<Copilot, WeightsError> {
    weights::load_for(scene.spec(), body, json)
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
    /// Private: a copilot is put in only through [`Game::replace_copilot`], which drops the
    /// old one's pending transition.
    copilot: Copilot,
    pilot: Option<Box<dyn Pilot + Send>>,
    seed: u64,
    /// The running (or just finished) episode.
    ep: Episode,
    acc: f64,
    pending_updates: u32,
    /// Whether training runs on a learner elsewhere (a worker): see [`remote`].
    remote: bool,
    /// Whether the finished episode's [`remote::TrainingJob`] has been handed out.
    job_out: bool,
    loss_sum: f64,
    loss_n: u32,
    pub last_loss: Option<f32>,
    /// Outcomes of the finished episodes, in order.
    pub history: Vec<Outcome>,
    /// Whether to learn from episodes (on unless the page turns it off).
    pub learning: bool,
    paused_between: f64,
    /// Seconds the finished episode has waited past its pause for its training, and what
    /// the running episode waited before it started ([`Game::waited_s`]).
    wait_acc: f64,
    waited_before: f64,
    /// A finished episode waits for its pause and its training before the next one starts.
    waiting: bool,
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
/// Seconds of simulated time the clock owes at most: dropped frames up to this are caught up
/// over the next frames (at most [`MAX_TICKS_PER_FRAME`] each), so a display that drops
/// frames under load still runs the scene in real time; a longer stall is let go.
const MAX_BACKLOG_S: f64 = 0.5;

/// Why a game could not be set up.
#[derive(Debug, PartialEq, thiserror::Error)]
pub enum GameError {
    #[error(transparent)]
    Pilot(#[from] sa_episode::pilots::PilotError),
    #[error(transparent)]
    Setting(#[from] sa_sim::error::OutOfRange),
    #[error("the plan has no block {0}")]
    NoBlock(usize),
}

impl Game {
    pub fn new(
        scene: SceneKind,
        mode: Mode,
        alpha: f32,
        copilot: Copilot,
        seed: u64,
    ) -> Result<Self, GameError> {
        Game::new_for(scene, Preset::Paper, mode, alpha, copilot, seed)
    }

    /// A game under a preset (free play's `preset=authors`): the scene's rules, the
    /// simulated pilots and the copilot's control-sharing rule follow it, unless the copilot
    /// comes sharing by intervention (free play's `assist=intervention`), which it keeps.
    pub fn new_for(
        scene: SceneKind,
        preset: Preset,
        mode: Mode,
        alpha: f32,
        copilot: Copilot,
        seed: u64,
    ) -> Result<Self, GameError> {
        let copilot = match copilot.sharing() {
            SharingRule::Intervention(_) | SharingRule::Diffusion(_) => copilot,
            _ => copilot.with_preset_sharing(preset),
        };
        Game::build(
            EnvConfig::new(scene)
                .preset(preset)
                .build()
                .expect("a scene's defaults build"),
            preset,
            mode,
            alpha,
            copilot,
            seed,
        )
    }

    /// A game on a scene built by the caller (a study's episode time limit, for one), its
    /// simulated pilots those of the paper's preset.
    pub fn with_env(
        env: Box<dyn Env>,
        mode: Mode,
        alpha: f32,
        copilot: Copilot,
        seed: u64,
    ) -> Result<Self, GameError> {
        Game::build(env, Preset::Paper, mode, alpha, copilot, seed)
    }

    /// The pilot is built once, under the game's preset: building the paper's first and
    /// replacing it once asked the authors' page for a network it had not fetched (pinned by
    /// `a_page_asks_only_for_the_networks_it_fetched`).
    fn build(
        mut env: Box<dyn Env>,
        preset: Preset,
        mode: Mode,
        alpha: f32,
        copilot: Copilot,
        seed: u64,
    ) -> Result<Self, GameError> {
        let scene = env.kind();
        let pilot = match mode {
            Mode::Simulated(k) | Mode::SimulatedCopilot(k) => Some(k.make_for(scene, preset)?),
            _ => None,
        };
        sa_agent::sharing::check_alpha(alpha)?;
        let ep = Episode::begin(env.as_mut(), 0, episode_seed(seed, 0));
        let mut g = Game {
            scene,
            env,
            mode,
            alpha,
            copilot,
            pilot,
            seed,
            ep,
            acc: 0.0,
            pending_updates: 0,
            remote: false,
            job_out: false,
            loss_sum: 0.0,
            loss_n: 0,
            last_loss: None,
            history: Vec::new(),
            learning: true,
            paused_between: 0.0,
            wait_acc: 0.0,
            waited_before: 0.0,
            waiting: false,
            between_episodes: BETWEEN_EPISODES,
            record_steps: false,
            steps: Trajectory::default(),
            clock_ms: 0.0,
        };
        g.start_episode(0);
        Ok(g)
    }

    pub fn env(&self) -> &dyn Env {
        self.env.as_ref()
    }

    /// The copilot flying this game.
    pub fn copilot(&self) -> &Copilot {
        &self.copilot
    }

    /// The game's copilot, taken out (a study's next block starts from it).
    pub fn into_copilot(self) -> Copilot {
        self.copilot
    }

    /// Puts `copilot` in place of this game's (free play's import and reset), returning the
    /// old one. The running episode's pending transition holds the old copilot's input and
    /// action, so it is dropped: the new copilot stores only transitions it chose.
    pub fn replace_copilot(&mut self, mut copilot: Copilot) -> Copilot {
        self.ep.drop_pending();
        if self.remote {
            copilot.act_for_learner();
        }
        std::mem::replace(&mut self.copilot, copilot)
    }

    pub fn episode(&self) -> u32 {
        self.ep.index
    }

    pub fn episode_seed(&self) -> u64 {
        self.ep.seed
    }

    fn start_episode(&mut self, index: u32) {
        let s = episode_seed(self.seed, index);
        self.ep = Episode::begin(self.env.as_mut(), index, s);
        if let Some(p) = self.pilot.as_mut() {
            p.reset(s);
        }
        self.steps.clear();
    }

    /// Starts episode `episode` now (a resumed study block), dropping the running one.
    pub fn restart_at(&mut self, episode: u32) {
        self.paused_between = 0.0;
        self.wait_acc = 0.0;
        self.waited_before = 0.0;
        self.waiting = false;
        self.acc = 0.0;
        self.start_episode(episode);
    }

    /// Whether the game is waiting between episodes (the last one shown, training done).
    pub fn between(&self) -> bool {
        self.waiting && self.pending_updates == 0
    }

    /// Whether a finished episode is waiting for its pause or its training (the scene stands
    /// still, so training may take more of each frame).
    pub fn waiting(&self) -> bool {
        self.waiting
    }

    /// Seconds of the pause left while a finished episode waits (0 once the pause is over
    /// and only its training is left), `None` while an episode runs.
    pub fn pause_left(&self) -> Option<f64> {
        self.waiting.then(|| self.paused_between.max(0.0))
    }

    /// Seconds the running episode's start waited, after the pause, for the training of
    /// the episode before it (frame time, as the pause is counted): the record's
    /// `learner_wait_ms`. 0 when the training ended inside the pause.
    pub fn waited_s(&self) -> f64 {
        self.waited_before
    }

    /// Sets the pause after the episode that just finished to `seconds` (counted from its
    /// end, training included): a study pads every condition's pause to one length.
    pub fn set_pause(&mut self, seconds: f64) {
        if self.waiting {
            self.paused_between = seconds.max(1e-3);
        }
    }

    /// What the copilot's decoder believes about the goal, for display only: each candidate
    /// goal's first value (the lander's pad x) with its probability, or a decoder's single
    /// estimate with probability 1. `None` without a decoder.
    pub fn belief(&self) -> Option<Vec<(f32, f64)>> {
        let d = self.copilot.decoder.as_ref()?;
        match d.belief() {
            Some((candidates, probs)) => Some(
                candidates
                    .iter()
                    .zip(probs)
                    .filter_map(|(c, p)| Some((*c.first()?, p)))
                    .collect(),
            ),
            None => Some(vec![(*d.estimate().first()?, 1.0)]),
        }
    }

    pub fn training(&self) -> TrainStatus {
        TrainStatus {
            pending: self.pending_updates,
            total_updates: self.copilot.updates(),
            replay: self.copilot.replay_len(),
            last_loss: self.last_loss,
        }
    }

    /// One display frame: `dt` seconds since the last one. Steps the scene at its fixed
    /// rate, then spends at most `update_budget` training updates.
    pub fn frame(&mut self, dt: f64, keys: Keys, update_budget: u32) -> FrameReport {
        let mut report = FrameReport::default();
        // The pause between episodes runs while the last one's updates are made, so training
        // shows as a longer pause only when it outlasts the pause (see `set_pause`).
        if self.waiting {
            let dt = dt.max(0.0);
            if self.pending_updates > 0 {
                // The part of this frame past the pause's end is spent waiting for training.
                self.wait_acc += (dt - self.paused_between.max(0.0)).max(0.0);
            }
            self.paused_between -= dt;
        }
        // Train first: the next episode waits for the last one's updates (made elsewhere
        // when training is remote).
        if self.pending_updates > 0 && self.remote {
            return report;
        }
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
            return report;
        }
        if self.waiting {
            self.waiting = false;
            self.paused_between = 0.0;
            self.waited_before = std::mem::take(&mut self.wait_acc);
            self.start_episode(self.ep.index + 1);
            self.acc = 0.0;
            return report;
        }
        let tick = 1.0 / f64::from(self.env.fps());
        self.acc = (self.acc + dt.max(0.0)).min(MAX_BACKLOG_S);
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
        report
    }

    /// One fixed tick: the pilot's action (keys, or the simulated pilot), then the one
    /// episode step.
    fn tick(&mut self, keys: Keys) -> (bool, f32, Option<EpisodeRecord>) {
        let spec = self.env.spec();
        let (pilot_action, alpha) = match self.mode {
            Mode::Human | Mode::HumanCopilot => human_action(self.scene, keys, self.alpha),
            Mode::Copilot => (spec.noop, 0.0),
            Mode::Simulated(_) | Mode::SimulatedCopilot(_) => {
                let p = self.pilot.as_mut().expect("simulated modes have a pilot");
                (
                    p.act(self.ep.obs(), &self.env.goal(), spec.actions),
                    self.alpha,
                )
            }
        };
        if self.record_steps {
            self.steps.obs.push(self.ep.obs().to_vec());
        }
        let assist = self.mode.assisted().then_some(Assist {
            copilot: &mut self.copilot,
            alpha,
            learn: self.learning,
            shown: None,
        });
        let t = self.ep.step(self.env.as_mut(), pilot_action, assist);
        if self.record_steps {
            let s = &mut self.steps;
            s.t_ms.push(self.clock_ms);
            s.pilot.push(t.pilot as u8);
            s.action.push(t.action as u8);
            s.overrode.push(t.overrode);
            s.keys.push(keys.bits());
            s.alpha.push(t.alpha);
        }
        let done = t.step.outcome.map(|o| self.finish(o));
        (t.overrode, t.alpha, done)
    }

    fn finish(&mut self, outcome: Outcome) -> EpisodeRecord {
        self.history.push(outcome);
        if self.mode.assisted() && self.learning {
            self.pending_updates = self.env.steps();
            self.loss_sum = 0.0;
            self.loss_n = 0;
        }
        self.paused_between = self.between_episodes.max(1e-3);
        self.waiting = true;
        self.ep
            .record(self.env.as_ref(), None)
            .expect("called on the tick the episode ended")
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
    use sa_agent::copilot::PilotInput;
    use sa_agent::dqn::DqnConfig;
    use sa_episode::pilots::PilotKind;

    fn copilot(scene: SceneKind) -> Copilot {
        let spec = scene.spec();
        Copilot::new(
            spec.obs_dim,
            spec.actions,
            PilotInput::OneHot,
            DqnConfig {
                learning_starts: 50,
                ..DqnConfig::default()
            },
            0,
        )
    }

    fn human_lander() -> Game {
        Game::new(
            SceneKind::Lander,
            Mode::Human,
            0.6,
            copilot(SceneKind::Lander),
            0,
        )
        .unwrap()
    }

    /// Free play swapped its copilot mid-episode by assignment, so the old copilot's
    /// pending transition (its input and action) was stored in the new one's replay on the
    /// next tick.
    #[test]
    fn a_copilot_replaced_mid_episode_never_stores_the_old_ones_pending_transition() {
        let mut g = Game::new(
            SceneKind::Lander,
            Mode::SimulatedCopilot(PilotKind::None),
            0.6,
            copilot(SceneKind::Lander),
            0,
        )
        .unwrap();
        g.restart_at(0);
        let mut before = 0;
        while before < 10 {
            let r = g.frame(1.0 / 50.0, Keys::default(), 0);
            assert!(
                r.finished.is_none(),
                "a third of a second in, the lander still flies"
            );
            before += r.ticks;
        }
        assert!(g.copilot().replay_len() > 0);
        let old = g.replace_copilot(copilot(SceneKind::Lander));
        assert_eq!(
            old.replay_len() as u32,
            before - 1,
            "the last tick's is pending"
        );
        assert_eq!(g.copilot().replay_len(), 0);
        let mut after = 0;
        while after < 5 {
            after += g.frame(1.0 / 50.0, Keys::default(), 0).ticks;
        }
        // The first tick after the swap has nothing of the new copilot's to store.
        assert_eq!(g.copilot().replay_len() as u32, after - 1);
    }

    #[test]
    fn the_scene_steps_at_its_own_rate_whatever_the_display_rate() {
        let count = |hz: f64| {
            let mut g = human_lander();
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
        let mut g = human_lander();
        let r = g.frame(3.0, Keys::default(), 0);
        assert!(r.ticks <= MAX_TICKS_PER_FRAME);
        // What is owed past the bound is let go: the next frames catch up half a second.
        let owed: u32 = (0..20)
            .map(|_| g.frame(0.0, Keys::default(), 0).ticks)
            .sum();
        assert!((24..=25).contains(&(owed + r.ticks)), "{}", owed + r.ticks);
    }

    /// At a 29.9 Hz display under load, a 1,000-tick episode once took 21.2 s: frames the
    /// browser dropped were dropped from the scene's clock too. At 30 Hz with a 150 ms
    /// stall every third of a second, each episode now runs its wall time in ticks (to a
    /// tick or two at its end).
    #[test]
    fn a_30_hz_display_that_drops_frames_keeps_real_time() {
        let mut g = human_lander();
        g.restart_at(0);
        // Wall time before the frame an episode ended in (that frame's rest is not owed).
        let (mut wall, mut ticks, mut frame) = (0.0f64, 0u32, 0u32);
        let (mut owed, mut done, mut episodes) = (0u32, 0u32, 0u32);
        while frame < 600 {
            let dt = if frame % 10 == 9 { 0.15 } else { 1.0 / 30.0 };
            frame += 1;
            let keys = Keys {
                up: frame % 3 == 0,
                ..Keys::default()
            };
            let r = g.frame(dt, keys, 0);
            ticks += r.ticks;
            if r.finished.is_some() {
                let before = (wall * 50.0).floor() as u32;
                assert!(ticks + 3 >= before, "{ticks} ticks in {wall:.2} s");
                (owed, done, episodes) = (owed + before, done + ticks, episodes + 1);
                (wall, ticks) = (0.0, 0);
                g.restart_at(0);
            } else {
                wall += dt;
            }
        }
        assert!(episodes > 0);
        assert!(
            done + 3 * episodes >= owed,
            "{done} ticks where {owed} were owed, over {episodes} episodes"
        );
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

    /// The page fetches only `networks_needed`; building what it builds for any scene,
    /// preset, mode and decoder (the game, and the copilot free play and studies start from)
    /// must ask for nothing else.
    // Native only: on wasm32 the networks come from the page's fetch, which a test lacks.
    #[cfg(not(target_arch = "wasm32"))]
    #[test]
    fn a_page_asks_only_for_the_networks_it_fetched() {
        use sa_episode::pilots::decoding::{CopilotPlan, assisted_copilot};
        let mut fetched = Vec::new();
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            for preset in [Preset::Paper, Preset::Authors] {
                let mut modes = vec![Mode::Human, Mode::HumanCopilot, Mode::Copilot];
                for k in PilotKind::ALL {
                    if k.make_for(scene, preset).is_ok() {
                        modes.extend([Mode::Simulated(k), Mode::SimulatedCopilot(k)]);
                    }
                }
                for mode in modes {
                    for decoder in [DecoderKind::Raw, DecoderKind::Bayes, DecoderKind::Lstm] {
                        sa_episode::shipped::take_asked();
                        let copilot = match decoder {
                            DecoderKind::Raw => shipped_copilot(scene),
                            d => {
                                let plan = CopilotPlan {
                                    decoder: d,
                                    warm_start: true,
                                    ..CopilotPlan::default()
                                };
                                match assisted_copilot(
                                    scene,
                                    preset,
                                    plan,
                                    DqnConfig::fine_tuning(),
                                    0,
                                ) {
                                    Ok(c) => c,
                                    // A decoder the scene has no goal space for: refused.
                                    Err(_) => continue,
                                }
                            }
                        };
                        Game::new_for(scene, preset, mode, 0.5, copilot, 1).unwrap();
                        let needed = networks_needed(scene, preset, mode, decoder, &[]);
                        fetched.extend(needed.iter().copied());
                        for a in sa_episode::shipped::take_asked() {
                            assert!(
                                needed.contains(&a),
                                "{scene:?} {preset:?} {} {decoder:?} asked for {} (fetched: {needed:?})",
                                mode.name(),
                                a.path()
                            );
                        }
                        // Intervention's judge is fetched when the copilot intervenes, the
                        // diffusion copilot (and for IDA the judge) when it diffuses.
                        for rule in ["intervention", "diffusion", "ida"] {
                            let rule: SharingRule = rule.parse().unwrap();
                            let judged = sa_episode::pilots::decoding::share_by(
                                shipped_copilot(scene),
                                scene,
                                preset,
                                rule,
                            );
                            Game::new_for(scene, preset, mode, 0.5, judged, 1).unwrap();
                            let needed = networks_needed(scene, preset, mode, decoder, &[rule]);
                            fetched.extend(needed.iter().copied());
                            for a in sa_episode::shipped::take_asked() {
                                assert!(needed.contains(&a), "{rule} asked for {}", a.path());
                            }
                        }
                    }
                }
            }
        }
        for a in Shipped::ALL {
            assert!(fetched.contains(&a), "{} is fetched by no page", a.path());
        }
    }

    /// The browser test flies the quadrotor page with the optimal pilot (it knows the
    /// target) at seed 4 and expects the banner to report a landing facing the target: the
    /// same episode, natively.
    /// The browser test flies the quadrotor page with the optimal pilot (it knows the
    /// target) at seed 4 and expects the banner to report a landing facing the target: the
    /// same episode, natively.
    #[test]
    fn probe_seeds() {
        for seed in 0..16u64 {
            let mut g = Game::new_for(
                SceneKind::Quadrotor,
                Preset::Paper,
                Mode::Simulated(PilotKind::Optimal),
                0.0,
                shipped_copilot(SceneKind::Quadrotor),
                seed,
            )
            .unwrap();
            let mut outcome = None;
            let mut ticks = 0;
            for i in 0..20_000 {
                g.clock_ms = f64::from(i) * 16.0;
                let r = g.frame(1.0 / 60.0, Keys::default(), 0);
                ticks += r.ticks;
                if let Some(f) = r.finished {
                    outcome = Some(f.outcome);
                    break;
                }
            }
            eprintln!("PROBE seed {seed}: {outcome:?} after {ticks} ticks");
        }
    }

    #[test]
    fn the_optimal_pilot_lands_the_browser_tests_quadrotor_episode_facing_its_target() {
        let mut g = Game::new_for(
            SceneKind::Quadrotor,
            Preset::Paper,
            Mode::Simulated(PilotKind::Optimal),
            0.0,
            shipped_copilot(SceneKind::Quadrotor),
            4,
        )
        .unwrap();
        let mut outcome = None;
        for i in 0..20_000 {
            g.clock_ms = f64::from(i) * 16.0;
            if let Some(f) = g.frame(1.0 / 60.0, Keys::default(), 0).finished {
                outcome = Some(f.outcome);
                break;
            }
        }
        assert_eq!(outcome, Some(Outcome::Success));
    }

    #[test]
    fn shipped_copilots_load_with_a_pilot_input() {
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            let c = shipped_copilot(scene);
            assert_eq!(c.input_mode, PilotInput::OneHot);
            assert!(c.updates() > 0);
        }
        assert!(load_copilot(SceneKind::Lander, b"not weights", None).is_err());
    }

    #[test]
    fn recorded_steps_replay_to_the_same_observations() {
        let env = EnvConfig::new(SceneKind::Lander)
            .max_steps(Some(120))
            .build()
            .unwrap();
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
        let mut env = EnvConfig::new(SceneKind::Lander)
            .max_steps(Some(120))
            .build()
            .unwrap();
        let replayed = sa_episode::episode::replay(env.as_mut(), f.seed, t, |_| {});
        assert_eq!(replayed, Ok(Some(f.outcome)));
    }

    /// The page once stored each transition's next input with the tick's own pilot action
    /// (the next one "not yet known"), while the experiments used the next tick's: a copilot
    /// learning from a person learned another target. Both now go through one step.
    #[test]
    fn game_pairs_the_next_input_with_the_next_pilot_action_as_the_experiments_do() {
        use sa_experiments::{CopilotSpec, RunSpec, run_with};
        let (scene, pilot, seed, episodes) = (SceneKind::Quadrotor, PilotKind::Laggy, 11, 3);
        let cfg = DqnConfig {
            learning_starts: 50,
            ..DqnConfig::default()
        };
        // Through the experiments' runner.
        let spec = RunSpec::episodes(
            scene,
            Preset::Paper,
            pilot,
            Some(CopilotSpec::raw(0.5)),
            episodes,
            seed,
        );
        let mut by_run = Copilot::new(
            scene.spec().obs_dim,
            scene.spec().actions,
            PilotInput::OneHot,
            cfg.clone(),
            seed,
        );
        let result = run_with(&spec, Some(&mut by_run), &mut |_, _| {}).unwrap();
        // Through the page's game, at an odd display rate and training budget.
        let by_game = Copilot::new(
            scene.spec().obs_dim,
            scene.spec().actions,
            PilotInput::OneHot,
            cfg,
            seed,
        );
        let mut g = Game::new(scene, Mode::SimulatedCopilot(pilot), 0.5, by_game, seed).unwrap();
        let mut finished = Vec::new();
        while finished.len() < episodes as usize || g.training().pending > 0 {
            let r = g.frame(1.0 / 37.0, Keys::default(), 13);
            finished.extend(r.finished);
        }
        let trained: Vec<EpisodeRecord> = result
            .records
            .into_iter()
            .map(|r| EpisodeRecord { loss: None, ..r })
            .collect();
        assert_eq!(finished, trained);
        assert!(g.copilot.updates() > 0);
        assert_eq!(g.copilot.updates(), by_run.updates());
        assert_eq!(g.copilot.q_params(), by_run.q_params());
    }
}
