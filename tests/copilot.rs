//! Pilot, copilot and scene together: reproducible for a seed, learning without NaNs, and
//! the solo pilot path executing exactly the pilot's actions.

use sa_agent::copilot::{Copilot, PilotInput};
use sa_agent::dqn::DqnConfig;
use sa_episode::episode::{EpisodeRecord, run_episode};
use sa_episode::pilots::{HeuristicLander, LaggyPilot, SensorPilot};
use sa_sim::{Env, Lander, LanderConfig};

fn quick_cfg() -> DqnConfig {
    DqnConfig {
        learning_starts: 200,
        total_steps: 5_000,
        ..DqnConfig::default()
    }
}

fn train(seed: u64, episodes: u32) -> (Vec<EpisodeRecord>, Copilot) {
    let mut env = Lander::new(LanderConfig::default());
    let mut pilot = LaggyPilot::new(HeuristicLander, 0.85);
    let mut copilot = Copilot::new(
        env.obs_dim(),
        env.action_space(),
        PilotInput::OneHot,
        quick_cfg(),
        seed,
    );
    let records = (0..episodes)
        .map(|ep| {
            run_episode(
                &mut env,
                &mut pilot,
                Some(&mut copilot),
                0.8,
                ep,
                seed + ep as u64,
                true,
            )
        })
        .collect();
    (records, copilot)
}

#[test]
fn same_seed_same_training_run() {
    let (a, ca) = train(5, 6);
    let (b, cb) = train(5, 6);
    assert_eq!(a, b);
    assert_eq!(ca.q_params(), cb.q_params());
    assert!(a.iter().any(|r| r.loss.is_some()), "training never started");
}

#[test]
fn training_keeps_weights_finite_and_counts_every_step() {
    let (records, copilot) = train(1, 8);
    let steps: u64 = records.iter().map(|r| r.steps as u64).sum();
    assert_eq!(copilot.env_steps(), steps);
    assert!(copilot.q_params().iter().all(|p| p.is_finite()));
    for r in &records {
        assert!(r.return_general.is_finite());
        assert!(r.overrides <= r.steps);
    }
}

#[test]
fn without_a_copilot_the_pilot_flies_alone() {
    let mut env = Lander::new(LanderConfig::default());
    let r = run_episode(&mut env, &mut SensorPilot, None, 0.0, 0, 3, false);
    assert_eq!(r.overrides, 0);
    assert!(r.loss.is_none());
    // The sensor pilot never fires the main engine: it falls and crashes.
    assert!(r.crash, "{r:?}");
}

/// The short version of the 10,000-episode soak (`cargo bench --bench soak` runs the long
/// one and prints memory): replay stays at its capacity, weights stay finite.
#[test]
fn long_run_keeps_replay_bounded_and_weights_finite() {
    use sa_episode::pilots::PilotKind;
    use sa_sim::{Quadrotor, QuadrotorConfig};
    let mut env = Quadrotor::new(QuadrotorConfig::default());
    let mut pilot = PilotKind::Noisy.make(env.kind()).unwrap();
    let cap = 1500;
    let mut copilot = Copilot::new(
        env.obs_dim(),
        env.action_space(),
        PilotInput::OneHot,
        DqnConfig {
            buffer_size: cap,
            learning_starts: 200,
            ..DqnConfig::default()
        },
        9,
    );
    let mut steps = 0u64;
    for ep in 0..40 {
        let r = run_episode(
            &mut env,
            &mut pilot,
            Some(&mut copilot),
            0.5,
            ep,
            ep as u64,
            true,
        );
        steps += r.steps as u64;
        assert!(copilot.replay_len() <= cap);
        if let Some(loss) = r.loss {
            assert!(loss.is_finite(), "episode {ep}: loss {loss}");
        }
    }
    assert!(
        steps > cap as u64,
        "the buffer never wrapped ({steps} steps)"
    );
    assert_eq!(copilot.replay_len(), cap);
    assert!(copilot.q_params().iter().all(|p| p.is_finite()));
    assert!(copilot.is_finite());
}
