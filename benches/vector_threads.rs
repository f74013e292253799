//! The vector environment on one thread and on two, measured in the same run (rounds
//! interleaved), with the other core idle and then kept busy by a spinning thread of this
//! process.
//!
//! `cargo bench --bench vector_threads` prints steps per second of 64 Gymnasium-task landers
//! stepped by `gym::vector::VectorEnv` with random actions, and the ratio of two threads to
//! one. The target: two threads never slower than one beyond the tuner's probing (see
//! `gym::tuner`). It lives here, not in a test: the machine is shared and noisy.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use sa_gym::vector::VectorEnv;
use sa_gym::{Bare, GymEnv, SceneId, SceneOptions};
use sa_sim::rng::SimRng;

const ENVS: usize = 64;
const WARM: usize = 1_000;
const CALLS: usize = 20_000;
const ROUNDS: usize = 3;

fn rate(threads: usize, actions: &[Vec<i64>]) -> f64 {
    let envs: Vec<Box<dyn GymEnv>> = (0..ENVS)
        .map(|_| {
            let bare = Bare::new(SceneId::GymLander, &SceneOptions::default()).expect("builds");
            Box::new(bare) as Box<dyn GymEnv>
        })
        .collect();
    let mut v = VectorEnv::new(envs, threads).expect("builds");
    v.reset(Some(1)).expect("seeded");
    for a in &actions[..WARM] {
        v.step(a).expect("valid actions");
    }
    let start = Instant::now();
    for a in &actions[WARM..] {
        v.step(a).expect("valid actions");
    }
    ((actions.len() - WARM) * ENVS) as f64 / start.elapsed().as_secs_f64()
}

fn compare(label: &str, actions: &[Vec<i64>]) {
    let (mut one, mut two) = (0.0f64, 0.0f64);
    for round in 0..ROUNDS {
        let (a, b) = (rate(1, actions), rate(2, actions));
        println!("  {label}, round {round}: 1 thread {a:.0}, 2 threads {b:.0}");
        one = one.max(a);
        two = two.max(b);
    }
    println!(
        "{label}: 1 thread {one:.0} steps/s, 2 threads {two:.0} steps/s, ratio {:.2}",
        two / one
    );
}

fn main() {
    let mut rng = SimRng::new(3);
    let actions: Vec<Vec<i64>> = (0..WARM + CALLS)
        .map(|_| (0..ENVS).map(|_| rng.int_inclusive(0, 3)).collect())
        .collect();
    compare("idle", &actions);
    let stop = Arc::new(AtomicBool::new(false));
    let spinner = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            let mut x = 0u64;
            while !stop.load(Ordering::Relaxed) {
                x = std::hint::black_box(x.wrapping_add(1));
            }
        })
    };
    compare("the other core busy", &actions);
    stop.store(true, Ordering::Relaxed);
    spinner.join().expect("the spinner stops");
}
