//! Simulation speed on one core, next to Gymnasium's LunarLander-v3 measured in the same run.
//!
//! `cargo bench --bench sim_speed` prints steps per second for our lander (random policy,
//! episodes reset as they end, the same work as the Gymnasium loop), resets per second, the
//! quadrotor's steps per second, and Gymnasium's rate with the ratio when a Python with
//! Gymnasium is available (`.venv/bin/python`, made by `scripts/fidelity.sh`, or `$GYM_PYTHON`).
//! The targets live here, not in tests: the machine is shared and noisy.

#[path = "common/mod.rs"]
mod common;

use std::time::{Duration, Instant};

use sa_experiments::speed;
use sa_sim::{Env, Lander, LanderConfig, Quadrotor, QuadrotorConfig};

const WINDOW: Duration = Duration::from_secs(3);

fn steps_per_second(env: &mut dyn Env, seed: u64) -> f64 {
    let clock = Instant::now();
    let now = move || clock.elapsed().as_secs_f64();
    speed::sim_rate(env, seed, &now, WINDOW.as_secs_f64())
}

fn resets_per_second(env: &mut dyn Env) -> f64 {
    let mut n = 0u64;
    let start = Instant::now();
    while start.elapsed() < WINDOW {
        for _ in 0..100 {
            env.reset(n);
            n += 1;
        }
    }
    n as f64 / start.elapsed().as_secs_f64()
}

const GYM_LOOP: &str = r#"
import time, gymnasium as gym, numpy as np
env = gym.make("LunarLander-v3"); rng = np.random.default_rng(0)
env.reset(seed=0); n = 0; t = time.perf_counter()
while time.perf_counter() - t < 3.0:
    for _ in range(1000):
        _, _, te, tr, _ = env.step(int(rng.integers(0, 4))); n += 1
        if te or tr: env.reset()
print(n / (time.perf_counter() - t))
"#;

fn gymnasium_steps_per_second() -> Result<f64, String> {
    common::python_rate("GYM_PYTHON", GYM_LOOP)
}

fn main() {
    // `cargo bench` passes --bench; anything else is ignored.
    let mut gym_lander = Lander::new(LanderConfig::gym());
    let ours = steps_per_second(&mut gym_lander, 0);
    let mut paper_lander = Lander::new(LanderConfig::default());
    let paper = steps_per_second(&mut paper_lander, 0);
    let resets = resets_per_second(&mut paper_lander);
    let mut quad = Quadrotor::new(QuadrotorConfig::default());
    let quad_rate = steps_per_second(&mut quad, 0);

    println!("lander (Gymnasium task), random policy: {ours:>12.0} steps/s");
    println!("lander (paper task), random policy:     {paper:>12.0} steps/s");
    println!("lander resets:                          {resets:>12.0} resets/s");
    println!("quadrotor, random policy:               {quad_rate:>12.0} steps/s");
    match gymnasium_steps_per_second() {
        Ok(gym) => {
            println!("Gymnasium LunarLander-v3, same loop:    {gym:>12.0} steps/s");
            println!(
                "ratio ours / Gymnasium:                 {:>12.1}x (target 20x)",
                ours / gym
            );
        }
        Err(e) => println!("Gymnasium not measured ({e}); run scripts/fidelity.sh to install it"),
    }
}
