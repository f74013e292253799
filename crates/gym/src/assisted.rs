//! The paper's copilot MDP as an environment: a simulated pilot rides inside, the agent sees
//! `[observation; what it is told of the pilot]` and chooses the executed action.
//!
//! Contract:
//! - The observation is the scene's with the pilot's input appended: the one-hot of the
//!   pilot's action (the paper's raw embedding) or a goal decoder's estimate (Bayesian or
//!   LSTM, as the Rust copilot would see it).
//! - [`GymEnv::pilot_action`] is the action the pilot asks for in that state, the one an
//!   agent hands to control sharing (`shared_action`); a step's `pilot_action` is that of
//!   the state it reached, the final one included (asked once more, embedded nowhere). Under the authors' preset the pilot is
//!   asked twice per step, as their harness did: once for the embedded action, once for this
//!   one; under the paper's, once for both.
//! - `step(action)` executes `action` through [`Episode::step_decided`] (an override when it
//!   is not the pilot's); the reward is general + feedback, what the paper's copilot learns
//!   from, with the goal-dependent shaping in the step's parts only.

use sa_agent::decoder::GoalDecoder;
use sa_episode::episode::Episode;
use sa_episode::pilots::decoding::{DecoderKind, bayes_decoder, lstm_decoder};
use sa_episode::pilots::{Pilot, PilotCalls, PilotKind};
use sa_sim::{Env, SceneKind, SceneView};

use super::{GymEnv, GymError, GymStep, SceneId, SceneOptions, Seeds, action_index, gym_step};

/// What the agent is told of the pilot.
enum Told {
    OneHot,
    Decoded(Box<dyn GoalDecoder>),
}

pub struct Assisted {
    env: Box<dyn Env + Send>,
    pilot: Box<dyn Pilot + Send>,
    calls: PilotCalls,
    told: Told,
    episode: Option<Episode>,
    seeds: Seeds,
    /// The pilot's actions for the current state: embedded, and handed to sharing.
    shown: usize,
    asked: usize,
    obs: Vec<f32>,
}

impl Assisted {
    /// `pilot` under the scene's preset; `decoder` raw (the one-hot), bayes (with `beta`) or
    /// lstm (the shipped decoder).
    pub fn new(
        id: SceneId,
        opts: &SceneOptions,
        pilot: PilotKind,
        decoder: DecoderKind,
        beta: f32,
    ) -> Result<Self, GymError> {
        let kind = match id {
            SceneId::Lander(_) => SceneKind::Lander,
            SceneId::Quadrotor(_) => SceneKind::Quadrotor,
            SceneId::GymLander => {
                return Err(GymError::Config(
                    "the assisted environment runs the paper's tasks (lander-paper, \
                     lander-authors, quadrotor), not Gymnasium's lander"
                        .into(),
                ));
            }
        };
        if opts.continuous {
            return Err(GymError::Config(
                "continuous is an option of the bare lander: the pilots and the copilot of \
                 the assisted environment choose among discrete actions"
                    .into(),
            ));
        }
        let preset = id.preset();
        let config = |e: String| GymError::Config(e);
        let told = match decoder {
            DecoderKind::Raw => Told::OneHot,
            DecoderKind::Bayes => Told::Decoded(Box::new(
                bayes_decoder(kind, preset, beta).map_err(|e| config(e.to_string()))?,
            )),
            DecoderKind::Lstm => Told::Decoded(Box::new(
                lstm_decoder(kind, preset).map_err(|e| config(e.to_string()))?,
            )),
        };
        Ok(Assisted {
            env: id.build(opts)?,
            pilot: pilot
                .make_for(kind, preset)
                .map_err(|e| config(e.to_string()))?,
            calls: PilotCalls::of(preset),
            told,
            episode: None,
            seeds: Seeds::default(),
            shown: 0,
            asked: 0,
            obs: Vec::new(),
        })
    }

    /// Width of what is appended to the scene's observation.
    fn told_dim(&self) -> usize {
        match self.told {
            Told::OneHot => self.env.action_space().len(),
            Told::Decoded(_) => self.env.goal_dim(),
        }
    }

    /// Asks the pilot about the state the episode is in, and builds the agent's observation.
    fn ask(&mut self, scene_obs: &[f32]) {
        let goal = self.env.goal();
        let space = self.env.action_space();
        let first = match self.calls {
            PilotCalls::Once => None,
            _ => Some(self.pilot.act(scene_obs, &goal, space)),
        };
        self.asked = self.pilot.act(scene_obs, &goal, space);
        self.shown = first.unwrap_or(self.asked);
        self.obs.clear();
        self.obs.extend_from_slice(scene_obs);
        match &mut self.told {
            Told::OneHot => {
                let n = space.len();
                self.obs
                    .extend((0..n).map(|a| f32::from(u8::from(a == self.shown))));
            }
            Told::Decoded(d) => {
                d.observe(scene_obs, self.shown);
                self.obs.extend_from_slice(d.estimate());
            }
        }
    }
}

impl GymEnv for Assisted {
    fn obs_dim(&self) -> usize {
        self.env.obs_dim() + self.told_dim()
    }
    fn n_actions(&self) -> usize {
        self.env.action_space().len()
    }
    fn obs_bounds(&self) -> Vec<[f32; 2]> {
        let mut b = self.env.spec().obs_bounds.to_vec();
        // One-hots are 0 or 1; both scenes' goals (pad x, a bearing's cos and sin) lie in
        // [-1, 1].
        let told = match self.told {
            Told::OneHot => [0.0, 1.0],
            Told::Decoded(_) => [-1.0, 1.0],
        };
        b.extend(std::iter::repeat_n(told, self.told_dim()));
        b
    }
    fn reset(&mut self, seed: Option<u64>) -> Result<Vec<f32>, GymError> {
        let seed = self.seeds.next(seed)?;
        let ep = Episode::begin(self.env.as_mut(), 0, seed);
        self.pilot.reset(seed);
        if let Told::Decoded(d) = &mut self.told {
            d.reset();
        }
        let scene_obs = ep.obs().to_vec();
        self.episode = Some(ep);
        self.ask(&scene_obs);
        Ok(self.obs.clone())
    }
    fn step(&mut self, action: i64) -> Result<GymStep, GymError> {
        let a = action_index(action, self.n_actions())?;
        let ep = match &mut self.episode {
            Some(ep) if ep.outcome().is_none() => ep,
            Some(_) => return Err(GymError::ResetNeeded),
            None => return Err(GymError::NotReset),
        };
        let tick = ep.step_decided(self.env.as_mut(), self.asked, a);
        let reward = tick.step.reward.general + tick.step.reward.feedback;
        let mut step = gym_step(tick.step, reward, self.env.steps());
        if step.outcome.is_none() {
            self.ask(&step.obs);
            step.pilot_action = Some(self.asked);
        } else {
            // The episode is over and no decision follows, but the pilot is asked once about
            // the final state, so that every step reports the pilot's action (a logger's
            // column never misses it). Nothing is embedded: the one-hot is empty.
            let goal = self.env.goal();
            step.pilot_action = Some(self.pilot.act(&step.obs, &goal, self.env.action_space()));
            let n = self.env.obs_dim();
            self.obs.truncate(n);
            self.obs.copy_from_slice(&step.obs);
            self.obs.resize(self.obs_dim(), 0.0);
        }
        step.obs.clone_from(&self.obs);
        Ok(step)
    }
    fn episode_seed(&self) -> u64 {
        self.episode.as_ref().map_or(0, |e| e.seed)
    }
    fn goal(&self) -> Vec<f32> {
        self.env.goal()
    }
    fn pilot_action(&self) -> Option<usize> {
        match &self.episode {
            Some(ep) if ep.outcome().is_none() => Some(self.asked),
            _ => None,
        }
    }
    fn view(&self) -> SceneView {
        self.env.view()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_episode::episode::Play;
    use sa_episode::episode::run_episode_as;
    use sa_sim::{EnvConfig, Preset};

    fn assisted(preset: Preset, pilot: PilotKind, decoder: DecoderKind) -> Assisted {
        Assisted::new(
            SceneId::Lander(preset),
            &SceneOptions::default(),
            pilot,
            decoder,
            3.0,
        )
        .unwrap()
    }

    #[test]
    fn executing_the_pilots_action_plays_the_solo_pilots_episode() {
        // Handing back the pilot's own action is the pilot flying alone, asked once a step
        // under the paper's preset: the same episode as the experiments' solo run.
        for pilot in [PilotKind::Laggy, PilotKind::Noisy] {
            let mut gym = assisted(Preset::Paper, pilot, DecoderKind::Raw);
            let mut obs = gym.reset(Some(21)).unwrap();
            let (mut ret, mut steps) = (0.0f64, 0);
            let end = loop {
                let n = gym.env.obs_dim();
                let shown = obs[n..].iter().position(|&v| v == 1.0).unwrap();
                let a = gym.pilot_action().unwrap();
                assert_eq!(shown, a, "one call per step under the paper's preset");
                let s = gym.step(a as i64).unwrap();
                ret += f64::from(s.parts.general + s.parts.feedback);
                steps += 1;
                obs = s.obs.clone();
                if s.terminated || s.truncated {
                    break s;
                }
            };
            let mut scene = EnvConfig::new(SceneKind::Lander).build().unwrap();
            let mut p = pilot.make(SceneKind::Lander).unwrap();
            let play = Play {
                alpha: 0.0,
                train: false,
                calls: PilotCalls::Once,
            };
            let r = run_episode_as(scene.as_mut(), &mut p, None, play, 0, 21);
            assert_eq!(
                (r.outcome, r.steps, r.overrides),
                (end.outcome.unwrap(), steps, 0)
            );
            assert_eq!(r.return_general + r.return_feedback, ret);
        }
    }

    #[test]
    fn under_the_authors_preset_the_embedded_action_is_a_separate_call() {
        let mut gym = assisted(Preset::Authors, PilotKind::Noisy, DecoderKind::Raw);
        let mut obs = gym.reset(Some(3)).unwrap();
        let n = gym.env.obs_dim();
        let mut differ = 0;
        for _ in 0..200 {
            let shown = obs[n..].iter().position(|&v| v == 1.0).unwrap();
            let a = gym.pilot_action().unwrap();
            differ += usize::from(shown != a);
            let s = gym.step(a as i64).unwrap();
            if s.terminated || s.truncated {
                obs = gym.reset(None).unwrap();
            } else {
                obs = s.obs;
            }
        }
        // Each of the noisy pilot's two calls flips each dimension with probability 0.15.
        assert!((20..150).contains(&differ), "{differ} of 200 steps differ");
    }

    #[test]
    fn a_decoded_observation_holds_the_decoders_estimate_within_bounds() {
        let mut gym = assisted(Preset::Paper, PilotKind::Laggy, DecoderKind::Bayes);
        assert_eq!(gym.obs_dim(), 9);
        let bounds = gym.obs_bounds();
        let mut obs = gym.reset(Some(8)).unwrap();
        let candidates: Vec<f32> = (1..=9).map(|k| k as f32 / 5.0 - 1.0).collect();
        loop {
            assert!(candidates.contains(&obs[8]), "MAP pad {}", obs[8]);
            for (v, [lo, hi]) in obs.iter().zip(&bounds) {
                assert!(lo <= v && v <= hi);
            }
            let a = gym.pilot_action().unwrap();
            let s = gym.step(a as i64).unwrap();
            obs = s.obs;
            if s.terminated || s.truncated {
                break;
            }
        }
    }

    #[test]
    fn the_gymnasium_lander_and_unknown_pairings_are_refused() {
        let opts = SceneOptions::default();
        let raw = DecoderKind::Raw;
        assert!(Assisted::new(SceneId::GymLander, &opts, PilotKind::Laggy, raw, 3.0).is_err());
        assert!(
            Assisted::new(
                SceneId::Quadrotor(Preset::Paper),
                &opts,
                PilotKind::Sensor,
                raw,
                3.0
            )
            .is_err()
        );
        assert!(
            Assisted::new(
                SceneId::Quadrotor(Preset::Paper),
                &opts,
                PilotKind::Laggy,
                DecoderKind::Bayes,
                3.0
            )
            .is_err()
        );
        assert!(
            Assisted::new(
                SceneId::Lander(Preset::Paper),
                &opts,
                PilotKind::Laggy,
                DecoderKind::Bayes,
                -1.0
            )
            .is_err()
        );
    }
}
