//! Golden trajectory hashes: fixed seeds and action scripts, every observation, reward part and
//! outcome hashed bit for bit, compared to committed constants; and the same for the learner
//! (a double DQN trained on seeded transitions, its Q values hashed). The same file runs natively
//! (`cargo test`) and on wasm32 in Node (`scripts/test.sh` runs it with wasm-bindgen-test), so
//! a platform difference in any last bit fails here.
//!
//! If a deliberate change to the simulation moves a hash, re-mint the constants with
//! `cargo test --test golden -- --nocapture print_golden_hashes` and commit them with the change
//! that explains why.

use shared_autonomy::sim::hash::TrajectoryHash;
use shared_autonomy::sim::rng::SimRng;
use shared_autonomy::sim::{Env, Lander, LanderConfig, Quadrotor, QuadrotorConfig, Wind};

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::wasm_bindgen_test as test;

/// Plays `episodes` episodes from consecutive seeds with actions from a seeded stream, biased
/// toward the main engine so the lander reaches the ground and rests sometimes.
fn trajectory_hash(env: &mut dyn Env, seed: u64, episodes: u32, max_steps: u32) -> u64 {
    let mut h = TrajectoryHash::default();
    let mut actions = SimRng::new(seed ^ 0xa5a5);
    let n = env.action_space().len() as i64;
    for ep in 0..episodes {
        h.f32s(&env.reset(seed + ep as u64));
        h.f32s(&env.goal());
        for _ in 0..max_steps {
            let a = actions.int_inclusive(0, n - 1) as usize;
            let step = env.step(a);
            h.step(&step);
            if step.outcome.is_some() {
                break;
            }
        }
        h.u32(env.steps());
    }
    h.finish()
}

fn paper_lander() -> u64 {
    trajectory_hash(&mut Lander::new(LanderConfig::default()), 11, 4, 1000)
}

fn gym_lander_with_wind() -> u64 {
    let cfg = LanderConfig {
        wind: Some(Wind::default()),
        ..LanderConfig::gym()
    };
    trajectory_hash(&mut Lander::new(cfg), 5, 4, 1000)
}

fn quadrotor() -> u64 {
    trajectory_hash(&mut Quadrotor::new(QuadrotorConfig::default()), 3, 20, 450)
}

/// A double DQN (14-64-64-6) trained 300 minibatch steps on 2,000 seeded transitions, then
/// its Q values on 50 inputs, hashed bit for bit: the network kernels (AVX2 natively,
/// simd128 on wasm32, scalar elsewhere) must agree to the last bit.
fn learner() -> u64 {
    use shared_autonomy::agent::dqn::{Dqn, DqnConfig};
    use shared_autonomy::agent::replay::Transition;
    let mut dqn = Dqn::new(
        14,
        6,
        DqnConfig {
            learning_starts: 100,
            ..DqnConfig::default()
        },
        3,
    );
    let mut rng = SimRng::new(11);
    let mut input = || {
        (0..14)
            .map(|_| rng.uniform(-1.0, 1.0))
            .collect::<Vec<f32>>()
    };
    for i in 0..2_000u32 {
        let (a, b) = (input(), input());
        dqn.observe(Transition {
            input: a,
            action: i % 6,
            reward: (i % 7) as f32 - 3.0,
            next_input: b,
            done: i % 50 == 49,
        });
    }
    dqn.train(300);
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for _ in 0..50 {
        let x = input();
        for q in dqn.q_values(&x) {
            for b in q.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
    }
    h
}

const LEARNER: u64 = 0x27ca21e3e3670426;

const PAPER_LANDER: u64 = 0xcaf82ff57e9605aa;
const GYM_LANDER_WIND: u64 = 0x91684b4b2650c62f;
const QUADROTOR: u64 = 0xcf68e8a1d4eb5c2a;

fn check(name: &str, got: u64, want: u64) {
    assert_eq!(
        got, want,
        "golden hash for {name} changed: got {got:#018x}, committed {want:#018x}. If the \
         simulation changed on purpose, re-mint with `cargo test --test golden -- --nocapture \
         print_golden_hashes`; if not, determinism broke."
    );
}

#[test]
fn golden_paper_lander() {
    check("paper lander", paper_lander(), PAPER_LANDER);
}

#[test]
fn golden_gym_lander_with_wind() {
    check(
        "gym lander with wind",
        gym_lander_with_wind(),
        GYM_LANDER_WIND,
    );
}

#[test]
fn golden_quadrotor() {
    check("quadrotor", quadrotor(), QUADROTOR);
}

#[test]
fn golden_learner() {
    check("learner", learner(), LEARNER);
}

#[test]
fn same_seed_same_trajectory_twice_in_one_process() {
    assert_eq!(paper_lander(), paper_lander());
}

#[cfg(not(target_arch = "wasm32"))]
#[test]
fn print_golden_hashes() {
    println!("const PAPER_LANDER: u64 = {:#018x};", paper_lander());
    println!(
        "const GYM_LANDER_WIND: u64 = {:#018x};",
        gym_lander_with_wind()
    );
    println!("const QUADROTOR: u64 = {:#018x};", quadrotor());
    println!("const LEARNER: u64 = {:#018x};", learner());
}
