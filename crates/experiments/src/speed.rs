//! The two speed figures the benchmarks, `sa speed` and the page report: simulation steps
//! per second and double-DQN minibatch updates per second, measured by the same code on
//! every platform so that their ratio (wasm32 in the browser / native) means something.
//!
//! Contract: the caller passes its clock (`now`, in seconds), so nothing here reads one; the
//! work is seeded and identical on every platform.

use sa_agent::dqn::{Dqn, DqnConfig};
use sa_agent::encoder::Recurrence;
use sa_agent::replay::Transition;
use sa_sim::Env;
use sa_sim::rng::SimRng;

/// Steps per second of `env` under a seeded random policy, resetting episodes as they end,
/// measured for at least `seconds`.
pub fn sim_rate(env: &mut dyn Env, seed: u64, now: &dyn Fn() -> f64, seconds: f64) -> f64 {
    let mut rng = SimRng::new(seed);
    let n = env.action_space().len() as i64;
    let mut episode = seed;
    env.reset(episode);
    let mut steps = 0u64;
    let start = now();
    while now() - start < seconds {
        for _ in 0..500 {
            let a = rng.int_inclusive(0, n - 1) as usize;
            if env.step(a).outcome.is_some() {
                episode += 1;
                env.reset(episode);
            }
            steps += 1;
        }
    }
    steps as f64 / (now() - start)
}

/// A double DQN with the lander copilot's sizes (14 inputs, 64-64, 6 actions, batch 32) and a
/// replay memory of 50,000 random transitions, warmed up.
pub fn update_bench_dqn() -> Dqn {
    update_bench_learner(None)
}

/// The same, recurrent (`recurrent`'s window of past inputs, each of 14, beside the current
/// one); `None` is [`update_bench_dqn`].
pub fn update_bench_learner(recurrent: Option<Recurrence>) -> Dqn {
    let dim = recurrent.map_or(14, |r| r.input_dim(14));
    let cfg = DqnConfig {
        recurrent,
        ..DqnConfig::default()
    };
    let mut dqn = Dqn::new(dim, 6, cfg, 0);
    let mut rng = SimRng::new(1);
    for _ in 0..50_000 {
        let input: Vec<f32> = (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let next_input: Vec<f32> = (0..dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
        dqn.observe(Transition {
            input,
            action: rng.int_inclusive(0, 5) as u32,
            reward: rng.uniform(-1.0, 1.0),
            next_input,
            done: false,
        });
    }
    dqn.train(200);
    dqn
}

/// Minibatch updates per second of `dqn`, measured for at least `seconds`.
pub fn update_rate(dqn: &mut Dqn, now: &dyn Fn() -> f64, seconds: f64) -> f64 {
    let mut n = 0u64;
    let start = now();
    while now() - start < seconds {
        dqn.train(50);
        n += 50;
    }
    n as f64 / (now() - start)
}

/// The figures `sa speed` and the page's `saSpeed` report.
#[derive(Clone, Copy, Debug, serde::Serialize)]
pub struct Figures {
    pub lander_steps_per_s: f64,
    pub quadrotor_steps_per_s: f64,
    pub updates_per_s: f64,
}

/// All three figures, `seconds` each.
pub fn measure(now: &dyn Fn() -> f64, seconds: f64) -> Figures {
    use sa_sim::{EnvConfig, SceneKind};
    let lander = sim_rate(
        EnvConfig::new(SceneKind::Lander)
            .build()
            .expect("a scene's defaults build")
            .as_mut(),
        0,
        now,
        seconds,
    );
    let quadrotor = sim_rate(
        EnvConfig::new(SceneKind::Quadrotor)
            .build()
            .expect("a scene's defaults build")
            .as_mut(),
        0,
        now,
        seconds,
    );
    let mut dqn = update_bench_dqn();
    Figures {
        lander_steps_per_s: lander,
        quadrotor_steps_per_s: quadrotor,
        updates_per_s: update_rate(&mut dqn, now, seconds),
    }
}
