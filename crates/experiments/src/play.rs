//! `sa play`'s episodes: a scene flown by a simple policy (uniformly random actions, the
//! no-op, a hand-written controller that knows the goal, or a cycled script of actions),
//! through the one episode step.
//!
//! Contract: episode `i` runs on seed `seed + i`; the random policy draws from its own
//! generator, seeded from `seed`, so a run is reproducible from its arguments alone.

use sa_episode::episode::Episode;
use sa_episode::pilots::{HeuristicLander, HeuristicQuadrotor};
use sa_sim::rng::SimRng;
use sa_sim::{EnvConfig, EnvConfigError};
use sa_sim::{Outcome, SceneKind};

#[derive(Clone, Debug, PartialEq)]
pub enum SimplePolicy {
    Random,
    Noop,
    /// The scene's hand-written controller, which reads the goal.
    Heuristic,
    /// These actions, cycled from the first tick.
    Script(Vec<usize>),
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScriptError {
    #[error("'{0}' is not an action index")]
    NotAnIndex(String),
    #[error("action {action} out of range 0..{n}")]
    OutOfRange { action: usize, n: usize },
}

impl SimplePolicy {
    /// A script from comma-separated action indices (`4,4,1,0`) for a scene of `n_actions`.
    pub fn script(text: &str, n_actions: usize) -> Result<Self, ScriptError> {
        let mut out = Vec::new();
        for part in text.split(',') {
            let part = part.trim();
            let action: usize = part
                .parse()
                .map_err(|_| ScriptError::NotAnIndex(part.to_string()))?;
            if action >= n_actions {
                return Err(ScriptError::OutOfRange {
                    action,
                    n: n_actions,
                });
            }
            out.push(action);
        }
        Ok(SimplePolicy::Script(out))
    }
}

/// One episode's end.
#[derive(Clone, Debug, PartialEq)]
pub struct Played {
    pub episode: u32,
    pub seed: u64,
    pub outcome: Outcome,
    pub steps: u32,
    pub ret: f64,
}

/// A run's outcome shares (in `Outcome::ALL`'s order) and mean return.
#[derive(Clone, Debug, PartialEq)]
pub struct PlaySummary {
    pub episodes: u32,
    pub mean_return: f64,
    pub shares: Vec<(Outcome, f64)>,
}

/// Flies `episodes` episodes of the scene `cfg` builds, calling `each` as each ends.
pub fn play(
    cfg: &EnvConfig,
    policy: &SimplePolicy,
    episodes: u32,
    seed: u64,
    mut each: impl FnMut(&Played),
) -> Result<PlaySummary, EnvConfigError> {
    let mut env = cfg.build()?;
    let n_actions = env.action_space().len();
    let mut rng = SimRng::new(seed ^ 0x0005_eed0_fa11);
    let mut counts = [0u32; Outcome::ALL.len()];
    let mut total_return = 0.0f64;
    for ep in 0..episodes {
        let ep_seed = seed + u64::from(ep);
        let mut episode = Episode::begin(env.as_mut(), ep, ep_seed);
        let mut ret = 0.0f64;
        let outcome = loop {
            let t = env.steps() as usize;
            let obs = episode.obs();
            let action = match policy {
                SimplePolicy::Random => rng.int_inclusive(0, n_actions as i64 - 1) as usize,
                SimplePolicy::Noop => env.noop_action(),
                SimplePolicy::Script(script) => script[t % script.len()],
                SimplePolicy::Heuristic => match cfg.scene {
                    SceneKind::Lander => {
                        HeuristicLander.act(obs, env.goal()[0], env.action_space())
                    }
                    SceneKind::Quadrotor => HeuristicQuadrotor.act(obs, &env.goal()),
                },
            };
            let tick = episode.step(env.as_mut(), action, None);
            ret += f64::from(tick.step.reward.total());
            if let Some(o) = tick.step.outcome {
                break o;
            }
        };
        let idx = Outcome::ALL.iter().position(|o| *o == outcome).unwrap_or(0);
        counts[idx] += 1;
        total_return += ret;
        each(&Played {
            episode: ep,
            seed: ep_seed,
            outcome,
            steps: env.steps(),
            ret,
        });
    }
    let n = f64::from(episodes.max(1));
    Ok(PlaySummary {
        episodes,
        mean_return: total_return / n,
        shares: Outcome::ALL
            .iter()
            .zip(counts)
            .map(|(o, c)| (*o, f64::from(c) / n))
            .collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_script_is_read_and_checked_against_the_scene() {
        assert_eq!(
            SimplePolicy::script("4, 4,1,0", 6),
            Ok(SimplePolicy::Script(vec![4, 4, 1, 0]))
        );
        assert_eq!(
            SimplePolicy::script("1,x", 6),
            Err(ScriptError::NotAnIndex("x".into()))
        );
        assert_eq!(
            SimplePolicy::script("9", 6).unwrap_err().to_string(),
            "action 9 out of range 0..6"
        );
    }

    #[test]
    fn a_run_is_reproducible_and_its_shares_sum_to_one() {
        let cfg = EnvConfig::new(SceneKind::Lander);
        let mut seen = Vec::new();
        let a = play(&cfg, &SimplePolicy::Random, 3, 7, |p| seen.push(p.clone())).unwrap();
        let mut again = Vec::new();
        let b = play(&cfg, &SimplePolicy::Random, 3, 7, |p| again.push(p.clone())).unwrap();
        assert_eq!((a.clone(), seen.clone()), (b, again));
        assert_eq!(seen.iter().map(|p| p.seed).collect::<Vec<_>>(), [7, 8, 9]);
        let total: f64 = a.shares.iter().map(|(_, s)| s).sum();
        assert!((total - 1.0).abs() < 1e-12);
        let mean = seen.iter().map(|p| p.ret).sum::<f64>() / 3.0;
        assert_eq!(a.mean_return, mean);
    }

    #[test]
    fn the_heuristic_flies_both_scenes_and_lands_the_lander_more_than_noop() {
        let lander = EnvConfig::new(SceneKind::Lander);
        let heuristic = play(&lander, &SimplePolicy::Heuristic, 4, 1, |_| {}).unwrap();
        let noop = play(&lander, &SimplePolicy::Noop, 4, 1, |_| {}).unwrap();
        let success = |s: &PlaySummary| {
            s.shares
                .iter()
                .find(|(o, _)| *o == Outcome::Success)
                .unwrap()
                .1
        };
        assert!(
            success(&heuristic) > success(&noop),
            "{heuristic:?} against {noop:?}"
        );
        play(
            &EnvConfig::new(SceneKind::Quadrotor),
            &SimplePolicy::Heuristic,
            1,
            1,
            |_| {},
        )
        .unwrap();
    }
}
