//! The one episode step every caller uses: pilot action -> copilot -> scene -> learner.
//!
//! Contract: the caller owns the loop. It asks its pilot (a simulated one, the keyboard, a
//! script) for an action on [`Episode::obs`], hands it to [`Episode::step`] with the copilot
//! (if any) and the alpha to share at, and reads back what happened. The experiments, the
//! page's game, `sa render`, `sa play` and the Gymnasium layer (`gym`, the Python package)
//! all step scenes through here, so they cannot disagree about what a transition is:
//!
//! - a stored transition pairs the next observation with the **next** tick's pilot action
//!   (the pilot's input to the copilot at that state); it waits in `pending` until the next
//!   call brings that action, and a terminal transition, which never bootstraps, is stored at
//!   once with this tick's action;
//! - the learned reward is general + feedback, plus the goal shaping only when the copilot's
//!   input holds the goal (the optimal pilot's training), or the shaping of the goal a
//!   decoder believes in when the copilot asks for it ([`Copilot::shaping_goal`]);
//! - transitions are stored in the order they happen, before the next action is chosen, so
//!   epsilon (which counts stored steps) is the same whatever the caller.
//!
//! Training is the caller's: [`run_episode`] trains after the episode (NFQI, one update per
//! step), the page spreads the same updates over frames.

use serde::{Deserialize, Serialize};

use crate::pilots::{Pilot, PilotCalls};
use sa_agent::copilot::Copilot;
use sa_sim::{Env, Outcome, Step, Throttle};

/// The seed of episode `ep` of the run seeded `seed`: distinct runs never share episodes.
pub fn episode_seed(seed: u64, ep: u32) -> u64 {
    seed.wrapping_mul(1_000_003).wrapping_add(ep as u64)
}

/// A finished episode's summary, the same for the experiments and the page.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EpisodeRecord {
    pub episode: u32,
    pub seed: u64,
    pub outcome: Outcome,
    pub success: bool,
    pub crash: bool,
    pub steps: u32,
    /// Return split as the scene splits it.
    pub return_general: f64,
    pub return_feedback: f64,
    pub return_goal_shaping: f64,
    /// Ticks where the executed action differed from the pilot's.
    pub overrides: u32,
    /// Mean training loss after the episode, if the copilot trained.
    pub loss: Option<f32>,
}

/// Every step of an episode, column by column (all columns have the episode's length): what
/// a study keeps of each episode.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    /// Page clock (`performance.now()`, ms) of the frame that ran the step.
    pub t_ms: Vec<f64>,
    /// The observation the step was decided on.
    pub obs: Vec<Vec<f32>>,
    /// The pilot's action (the keys mapped to an action; the no-op when none is held).
    pub pilot: Vec<u8>,
    /// The action executed after control sharing.
    pub action: Vec<u8>,
    pub overrode: Vec<bool>,
    /// Keys held, as bits (see `game::input::Keys::bits`).
    pub keys: Vec<u8>,
    /// The alpha the step was shared at (0 while no key is held).
    pub alpha: Vec<f32>,
}

impl Trajectory {
    pub fn len(&self) -> usize {
        self.action.len()
    }
    pub fn is_empty(&self) -> bool {
        self.action.is_empty()
    }
    pub fn clear(&mut self) {
        *self = Trajectory::default();
    }
    /// Steps whose executed action differs from the step before.
    pub fn action_changes(&self) -> u32 {
        self.action.windows(2).filter(|w| w[0] != w[1]).count() as u32
    }
    /// Every column has `n` entries, or the first that does not is named.
    pub fn check(&self, n: usize) -> Result<(), TrajectoryError> {
        for (name, len) in [
            ("t_ms", self.t_ms.len()),
            ("obs", self.obs.len()),
            ("pilot", self.pilot.len()),
            ("action", self.action.len()),
            ("overrode", self.overrode.len()),
            ("keys", self.keys.len()),
            ("alpha", self.alpha.len()),
        ] {
            if len != n {
                return Err(TrajectoryError {
                    column: name,
                    len,
                    expected: n,
                });
            }
        }
        Ok(())
    }
}

/// A trajectory column whose length is not the episode's.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("trajectory column {column} has {len} steps, not {expected}")]
pub struct TrajectoryError {
    pub column: &'static str,
    pub len: usize,
    pub expected: usize,
}

/// The copilot's part in a step: who it is, the alpha to share at, and whether it learns
/// (explores and stores the transition) or only acts greedily.
pub struct Assist<'a> {
    pub copilot: &'a mut Copilot,
    pub alpha: f32,
    pub learn: bool,
    /// The pilot action embedded in the copilot's input, when the pilot was asked for it
    /// apart from the action handed to control sharing (the authors' harness asks twice, see
    /// [`PilotCalls`]); `None`: the same action.
    pub shown: Option<usize>,
}

/// What one tick did.
#[derive(Clone, Debug, PartialEq)]
pub struct Tick {
    pub pilot: usize,
    /// The executed action (the pilot's when no copilot assists).
    pub action: usize,
    /// The alpha the tick was shared at (0 without a copilot).
    pub alpha: f32,
    pub overrode: bool,
    pub step: Step,
}

/// A transition waiting for the next tick's pilot action.
struct Pending {
    input: Vec<f32>,
    action: usize,
    reward: f32,
    next_obs: Vec<f32>,
}

/// One running episode: its observation, its sums, and the transition in flight.
pub struct Episode {
    pub index: u32,
    pub seed: u64,
    obs: Vec<f32>,
    general: f64,
    feedback: f64,
    shaping: f64,
    overrides: u32,
    ticks: u32,
    outcome: Option<Outcome>,
    pending: Option<Pending>,
}

impl Episode {
    /// Resets the scene with `seed` and starts counting. (The caller resets its own pilot.)
    pub fn begin(env: &mut dyn Env, index: u32, seed: u64) -> Episode {
        Episode {
            index,
            seed,
            obs: env.reset(seed),
            general: 0.0,
            feedback: 0.0,
            shaping: 0.0,
            overrides: 0,
            ticks: 0,
            outcome: None,
            pending: None,
        }
    }

    /// Forgets the transition waiting for the next tick's pilot action: it was chosen by a
    /// copilot that is being replaced, and must not be stored in the one that replaces it.
    pub fn drop_pending(&mut self) {
        self.pending = None;
    }

    /// The observation the next action is decided on.
    pub fn obs(&self) -> &[f32] {
        &self.obs
    }

    pub fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }

    /// One tick: the copilot (if any) turns the pilot's action into the executed one, the
    /// scene steps, and a learning copilot stores the transition (see the module contract).
    pub fn step(&mut self, env: &mut dyn Env, pilot: usize, assist: Option<Assist<'_>>) -> Tick {
        let (action, alpha, copilot) = match assist {
            Some(Assist {
                copilot,
                alpha,
                learn,
                shown,
            }) => {
                let goal = env.goal();
                let shown = shown.unwrap_or(pilot);
                // A goal decoder sees each tick once, before this state's input is built
                // (both the pending transition's next input and this tick's are that state).
                if self.ticks == 0 {
                    copilot.begin_episode();
                }
                copilot.observe_pilot(&self.obs, shown, &goal);
                if let Some(p) = self.pending.take() {
                    let next = copilot.input(&p.next_obs, shown, &goal);
                    copilot.record(p.input, p.action, p.reward, next, false);
                }
                let input = copilot.input(&self.obs, shown, &goal);
                let action = if learn {
                    copilot.act(&input, pilot, alpha)
                } else {
                    copilot.act_greedy(&input, pilot, alpha)
                };
                (action, alpha, learn.then_some((copilot, input)))
            }
            None => (pilot, 0.0, None),
        };
        self.advance(env, pilot, action, alpha, copilot)
    }

    /// One tick whose executed action was chosen by the caller (an agent outside the
    /// library that shares control itself, as the Python package's assisted environment
    /// lets a PyTorch copilot do): `pilot` is what the pilot asked for, `action` what runs,
    /// counted as an override when they differ.
    pub fn step_decided(&mut self, env: &mut dyn Env, pilot: usize, action: usize) -> Tick {
        self.advance(env, pilot, action, 0.0, None)
    }

    /// One tick on a continuous engine command (Gymnasium's continuous lander), which no
    /// pilot or copilot of the library takes: the scene steps and the sums move.
    pub fn step_throttle(&mut self, env: &mut dyn Env, throttle: Throttle) -> Step {
        let step = env.step_throttle(throttle);
        self.count(&step);
        self.obs.clone_from(&step.obs);
        self.outcome = step.outcome;
        step
    }

    fn count(&mut self, step: &Step) {
        self.ticks += 1;
        self.general += f64::from(step.reward.general);
        self.feedback += f64::from(step.reward.feedback);
        self.shaping += f64::from(step.reward.goal_shaping);
    }

    /// The part of a tick after the executed action is known: the scene steps, the sums
    /// move, and a learning copilot stores the transition.
    fn advance(
        &mut self,
        env: &mut dyn Env,
        pilot: usize,
        action: usize,
        alpha: f32,
        copilot: Option<(&mut Copilot, Vec<f32>)>,
    ) -> Tick {
        let step = env.step(action);
        self.count(&step);
        let overrode = action != pilot;
        self.overrides += u32::from(overrode);
        if let Some((copilot, input)) = copilot {
            let believed = match copilot.shaping_goal() {
                // The decoder's estimate is still the one this tick's input was built on.
                Some(g) if step.outcome.is_none() => env
                    .goal_potential(&step.obs, g)
                    .zip(env.goal_potential(&self.obs, g))
                    .map_or(0.0, |(next, now)| next - now),
                _ => 0.0,
            };
            let reward = step.reward.general
                + step.reward.feedback
                + if copilot.input_mode.sees_goal() {
                    step.reward.goal_shaping
                } else {
                    believed
                };
            if step.outcome.is_some() {
                // Terminal transitions do not bootstrap; any embedding will do.
                let next = copilot.input(&step.obs, pilot, &env.goal());
                copilot.record(input, action, reward, next, true);
            } else {
                self.pending = Some(Pending {
                    input,
                    action,
                    reward,
                    next_obs: step.obs.clone(),
                });
            }
        }
        self.obs.clone_from(&step.obs);
        self.outcome = step.outcome;
        Tick {
            pilot,
            action,
            alpha,
            overrode,
            step,
        }
    }

    /// The summary of the finished episode (`None` while it runs). `loss` is the caller's,
    /// from the training it ran afterwards.
    pub fn record(&self, env: &dyn Env, loss: Option<f32>) -> Option<EpisodeRecord> {
        let outcome = self.outcome?;
        Some(EpisodeRecord {
            episode: self.index,
            seed: self.seed,
            outcome,
            success: outcome == Outcome::Success,
            crash: outcome.is_crash(),
            steps: env.steps(),
            return_general: self.general,
            return_feedback: self.feedback,
            return_goal_shaping: self.shaping,
            overrides: self.overrides,
            loss,
        })
    }
}

/// How [`run_episode_as`] plays: the alpha to share at, whether the copilot learns, and how
/// often each assisted step asks the pilot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Play {
    pub alpha: f32,
    pub train: bool,
    pub calls: PilotCalls,
}

/// Plays one episode from `seed` with a simulated pilot: without a copilot the pilot's
/// actions are executed; with one, shared at `alpha` (and with `train`, the copilot explores,
/// stores the transitions and trains at the end, one update per step). The pilot is asked
/// once per step; [`run_episode_as`] can ask it as the authors' harness did.
pub fn run_episode(
    env: &mut dyn Env,
    pilot: &mut dyn Pilot,
    copilot: Option<&mut Copilot>,
    alpha: f32,
    episode: u32,
    seed: u64,
    train: bool,
) -> EpisodeRecord {
    let play = Play {
        alpha,
        train,
        calls: PilotCalls::Once,
    };
    run_episode_as(env, pilot, copilot, play, episode, seed)
}

/// [`run_episode`] with the pilot asked as `play.calls` says: with
/// [`PilotCalls::TwicePerAssistedStep`] an assisted step asks first for the action the
/// copilot's input embeds, then for the one handed to control sharing.
pub fn run_episode_as(
    env: &mut dyn Env,
    pilot: &mut dyn Pilot,
    mut copilot: Option<&mut Copilot>,
    play: Play,
    episode: u32,
    seed: u64,
) -> EpisodeRecord {
    let Play {
        alpha,
        train,
        calls,
    } = play;
    let space = env.action_space();
    let mut ep = Episode::begin(env, episode, seed);
    pilot.reset(seed);
    while ep.outcome().is_none() {
        let goal = env.goal();
        let shown = match (calls, copilot.is_some()) {
            (PilotCalls::TwicePerAssistedStep, true) | (PilotCalls::TwicePerStep, _) => {
                Some(pilot.act(ep.obs(), &goal, space))
            }
            _ => None,
        };
        let p = pilot.act(ep.obs(), &goal, space);
        let assist = copilot.as_deref_mut().map(|copilot| Assist {
            copilot,
            alpha,
            learn: train,
            shown,
        });
        ep.step(env, p, assist);
    }
    let loss = match (train, copilot) {
        (true, Some(c)) => c.train_after_episode(env.steps() as usize),
        _ => None,
    };
    ep.record(env, loss)
        .expect("the loop ran to the episode's end")
}

/// Replays a recorded episode from its seed and executed actions through the same step.
/// `Ok(outcome)` (the scene's; `None` if the record ends before the episode does) when every
/// recorded observation comes back bit for bit, `Err(i)` at the first step whose recorded
/// observation differs. `on_step` sees the scene after the reset and after every step.
pub fn replay(
    env: &mut dyn Env,
    seed: u64,
    t: &Trajectory,
    mut on_step: impl FnMut(&dyn Env),
) -> Result<Option<Outcome>, usize> {
    let mut ep = Episode::begin(env, 0, seed);
    on_step(env);
    for (i, &a) in t.action.iter().enumerate() {
        if t.obs.get(i).map(Vec::as_slice) != Some(ep.obs()) {
            return Err(i);
        }
        ep.step(env, usize::from(a), None);
        on_step(env);
    }
    Ok(ep.outcome())
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_agent::dqn::DqnConfig;
    use sa_agent::sharing::{SharingRule, authors_cascade};
    use sa_sim::{ActionSpace, EnvConfig, SceneKind};

    /// Counts its calls and answers with a fresh action each time.
    struct Counting(u32);
    impl Pilot for Counting {
        fn reset(&mut self, _seed: u64) {}
        fn act(&mut self, _o: &[f32], _g: &[f32], space: &ActionSpace) -> usize {
            self.0 += 1;
            self.0 as usize % space.len()
        }
        fn name(&self) -> String {
            "counting".into()
        }
    }

    fn copilot() -> Copilot {
        copilot_with(None)
    }

    /// A small one-hot lander copilot that never trains, recurrent if asked.
    fn copilot_with(recurrent: Option<sa_agent::encoder::Recurrence>) -> Copilot {
        let s = SceneKind::Lander.spec();
        Copilot::new(
            s.obs_dim,
            s.actions,
            sa_agent::copilot::PilotInput::OneHot,
            DqnConfig {
                hidden: vec![8],
                learning_starts: 10_000,
                recurrent,
                ..DqnConfig::default()
            },
            1,
        )
    }

    #[test]
    fn the_authors_harness_asks_the_pilot_twice_per_assisted_step_and_once_alone() {
        let mut env = EnvConfig::new(SceneKind::Lander).build().unwrap();
        let mut c = copilot();
        for (calls, assisted, per_step) in [
            (PilotCalls::TwicePerAssistedStep, true, 2),
            (PilotCalls::TwicePerAssistedStep, false, 1),
            (PilotCalls::TwicePerStep, false, 2),
            (PilotCalls::Once, true, 1),
        ] {
            let mut p = Counting(0);
            let play = Play {
                alpha: 0.5,
                train: false,
                calls,
            };
            let r = run_episode_as(env.as_mut(), &mut p, assisted.then_some(&mut c), play, 0, 4);
            assert_eq!(p.0, per_step * r.steps, "{calls:?} assisted {assisted}");
        }
    }

    #[test]
    fn with_two_calls_the_copilot_sees_the_first_answer_and_shares_the_second() {
        // The counting pilot answers 1, 2 at the first step: the stored input's one-hot is
        // the first answer's; at alpha 1 the executed action is the second.
        let mut env = EnvConfig::new(SceneKind::Lander).build().unwrap();
        let mut c = copilot();
        let mut ep = Episode::begin(env.as_mut(), 0, 2);
        let tick = ep.step(
            env.as_mut(),
            2,
            Some(Assist {
                copilot: &mut c,
                alpha: 1.0,
                learn: true,
                shown: Some(1),
            }),
        );
        assert_eq!(tick.action, 2);
        ep.step(
            env.as_mut(),
            4,
            Some(Assist {
                copilot: &mut c,
                alpha: 1.0,
                learn: true,
                shown: Some(3),
            }),
        );
        // The first transition is stored once the second step brings its next input.
        assert_eq!(c.replay_len(), 1);
        let obs = c.obs_dim();
        let stored = c.replay_transition(0);
        assert_eq!(stored.input[obs + 1], 1.0, "one-hot of the shown action");
        assert_eq!(stored.action, 2, "the shared action was executed");
        assert_eq!(
            stored.next_input[obs + 3],
            1.0,
            "next input: the next shown action"
        );
    }

    /// A decoder that records what it was shown and always believes in goal 0.5.
    struct Recording(
        std::sync::Arc<std::sync::Mutex<Vec<(usize, usize)>>>,
        [f32; 1],
    );
    impl sa_agent::decoder::GoalDecoder for Recording {
        fn reset(&mut self) {
            self.0.lock().unwrap().push((usize::MAX, usize::MAX));
        }
        fn observe(&mut self, obs: &[f32], pilot: usize) {
            self.0.lock().unwrap().push((obs.len(), pilot));
        }
        fn estimate(&self) -> &[f32] {
            &self.1
        }
        fn name(&self) -> &'static str {
            "recording"
        }
    }

    #[test]
    fn a_decoder_sees_each_tick_once_and_forgets_each_episode() {
        let mut env = EnvConfig::new(SceneKind::Lander).build().unwrap();
        let seen = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let s = SceneKind::Lander.spec();
        let mut c = Copilot::new(
            s.obs_dim,
            s.actions,
            sa_agent::copilot::PilotInput::Decoded { dim: 1 },
            DqnConfig {
                hidden: vec![8],
                learning_starts: 10_000,
                ..DqnConfig::default()
            },
            1,
        )
        .with_decoder(Box::new(Recording(seen.clone(), [0.5])));
        let mut lens = Vec::new();
        for ep in 0..2 {
            let mut p = Counting(0);
            let play = Play {
                alpha: 0.5,
                train: false,
                calls: PilotCalls::Once,
            };
            lens.push(
                run_episode_as(
                    env.as_mut(),
                    &mut p,
                    Some(&mut c),
                    play,
                    ep,
                    9 + u64::from(ep),
                )
                .steps,
            );
        }
        let seen = seen.lock().unwrap();
        let resets: Vec<usize> = (0..seen.len())
            .filter(|&i| seen[i].0 == usize::MAX)
            .collect();
        assert_eq!(
            resets,
            [0, lens[0] as usize + 1],
            "a reset before each episode"
        );
        assert_eq!(
            seen.len(),
            2 + (lens[0] + lens[1]) as usize,
            "one observation per tick"
        );
        // The counting pilot's answers, in order, within each episode.
        assert_eq!(seen[1], (s.obs_dim, 1));
        assert_eq!(seen[2], (s.obs_dim, 2));
        let input = c.input(&vec![0.0; s.obs_dim], 3, &[-0.8]);
        assert_eq!(
            input[s.obs_dim], 0.5,
            "the input holds the estimate, not the true goal"
        );
    }

    #[test]
    fn a_decoded_copilot_learns_the_shaping_of_the_goal_it_believes_in() {
        let s = SceneKind::Lander.spec();
        let build = |shape: bool| {
            let mut c = Copilot::new(
                s.obs_dim,
                s.actions,
                sa_agent::copilot::PilotInput::Decoded { dim: 1 },
                DqnConfig {
                    hidden: vec![8],
                    learning_starts: 10_000,
                    ..DqnConfig::default()
                },
                1,
            )
            .with_decoder(Box::new(Recording(Default::default(), [0.4])));
            c.shape_decoded = shape;
            c
        };
        let (mut shaped, mut plain) = (build(true), build(false));
        let mut env = EnvConfig::new(SceneKind::Lander).build().unwrap();
        fn assist(copilot: &mut Copilot) -> Assist<'_> {
            Assist {
                copilot,
                alpha: 1.0,
                learn: true,
                shown: None,
            }
        }
        let mut ep = Episode::begin(env.as_mut(), 0, 3);
        let before = ep.obs().to_vec();
        let t = ep.step(env.as_mut(), 2, Some(assist(&mut shaped)));
        ep.step(env.as_mut(), 2, Some(assist(&mut shaped)));
        let mut ep = Episode::begin(env.as_mut(), 0, 3);
        ep.step(env.as_mut(), 2, Some(assist(&mut plain)));
        ep.step(env.as_mut(), 2, Some(assist(&mut plain)));
        let phi = |o: &[f32]| env.goal_potential(o, &[0.4]).unwrap();
        let believed = phi(&t.step.obs) - phi(&before);
        assert!(believed.abs() > 1e-4, "the first tick moves: {believed}");
        let (a, b) = (shaped.replay_transition(0), plain.replay_transition(0));
        assert_eq!(b.reward, t.step.reward.general + t.step.reward.feedback);
        assert_eq!(a.reward, b.reward + believed);
        // The true goal's shaping is not what was added.
        assert_ne!(t.step.reward.goal_shaping, believed);
    }

    /// A recurrent copilot's replayed inputs are the ones it acted on: each transition's
    /// input is the tick's own input followed by a window that ends with that tick, the next
    /// transition's input is this one's next input, and a new episode's window starts empty.
    #[test]
    fn a_recurrent_copilot_stores_the_windows_it_acted_on() {
        let s = SceneKind::Lander.spec();
        let r = sa_agent::encoder::Recurrence {
            hidden: 4,
            window: 3,
            stride: 2,
        };
        let mut c = copilot_with(Some(r));
        let chunk = s.obs_dim + s.actions.len();
        assert_eq!(c.input_dim(), chunk * 4);
        let mut env = EnvConfig::new(SceneKind::Lander).build().unwrap();
        for (episode, seed) in [(0, 3), (1, 4)] {
            let mut ep = Episode::begin(env.as_mut(), episode, seed);
            for k in 0..6 {
                let assist = Assist {
                    copilot: &mut c,
                    alpha: 1.0,
                    learn: true,
                    shown: None,
                };
                ep.step(env.as_mut(), k % 4, Some(assist));
            }
        }
        // Each episode stored five transitions (the sixth, cut off here, waited for its next
        // input).
        assert_eq!(c.replay_len(), 5 + 5);
        let t: Vec<_> = (0..c.replay_len())
            .map(|i| c.replay_transition(i).clone())
            .collect();
        let part = |v: &[f32], k: usize| v[k * chunk..(k + 1) * chunk].to_vec();
        for i in 0..4 {
            assert_eq!(t[i].next_input, t[i + 1].input, "tick {i}");
        }
        for (i, tr) in t.iter().take(5).enumerate() {
            // The window's last entry is the tick itself; the ones before are 2 and 4 ticks
            // back, zeros before the episode began.
            assert_eq!(part(&tr.input, 3), part(&tr.input, 0), "tick {i}");
            let back2 = if i >= 2 {
                part(&t[i - 2].input, 0)
            } else {
                vec![0.0; chunk]
            };
            assert_eq!(part(&tr.input, 2), back2, "tick {i}");
            let back4 = if i >= 4 {
                part(&t[i - 4].input, 0)
            } else {
                vec![0.0; chunk]
            };
            assert_eq!(part(&tr.input, 1), back4, "tick {i}");
        }
        // The second episode's first input starts from an empty window.
        let first = &t[5].input;
        assert!(first[chunk..3 * chunk].iter().all(|&v| v == 0.0));
        assert_eq!(part(first, 3), part(first, 0));
    }

    #[test]
    fn a_cascade_copilot_shares_control_by_the_authors_rule() {
        let mut c = copilot()
            .with_sharing(SharingRule::AuthorsCascade)
            .expect("the cascade needs no judge");
        let space = c.space;
        let mut rng = sa_sim::rng::SimRng::new(5);
        for _ in 0..200 {
            let input: Vec<f32> = (0..c.input_dim()).map(|_| rng.uniform(-1.0, 1.0)).collect();
            let pilot = rng.int_inclusive(0, 5) as usize;
            let q = c.q_values(&input);
            assert_eq!(
                c.act_greedy(&input, pilot, 0.5),
                authors_cascade(&q, pilot, 0.5, space, 1)
            );
        }
    }
}
