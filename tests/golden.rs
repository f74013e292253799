//! The golden hashes of `sa_episode::golden` against their committed constants, run
//! natively (`cargo test`) and on wasm32 in Node (`scripts/test.sh` runs this file with
//! wasm-bindgen-test). If a deliberate change moves a hash, `sa golden` prints the new
//! constants for `crates/episode/src/golden.rs`.

use sa_episode::golden::{
    self, CONTINUOUS_LANDERS, DIFFUSION, GOAL_DECODER, GYM_LANDER_WIND, LEARNER,
    PAGE_RECURRENT_COPILOT, PAPER_LANDER, QUADROTOR, RECURRENT_LEARNER,
};

#[cfg(target_arch = "wasm32")]
use wasm_bindgen_test::wasm_bindgen_test as test;

fn check(name: &str, got: u64, want: u64) {
    assert_eq!(
        got, want,
        "golden hash for {name} changed: got {got:#018x}, committed {want:#018x}. If the \
         simulation changed on purpose, re-mint with `sa golden` \
         (it prints the constants for crates/episode/src/golden.rs); if not, determinism broke."
    );
}

#[test]
fn golden_paper_lander() {
    check("paper lander", golden::paper_lander(), PAPER_LANDER);
}

#[test]
fn golden_gym_lander_with_wind() {
    check(
        "gym lander with wind",
        golden::gym_lander_with_wind(),
        GYM_LANDER_WIND,
    );
}

/// Gymnasium's continuous lander on both tasks, the second under a lighter gravity.
#[test]
fn golden_continuous_landers() {
    check(
        "continuous landers",
        golden::continuous_landers(),
        CONTINUOUS_LANDERS,
    );
}

#[test]
fn golden_quadrotor() {
    check("quadrotor", golden::quadrotor(), QUADROTOR);
}

#[test]
fn golden_learner() {
    check("learner", golden::learner(), LEARNER);
}

/// The diffusion copilot's training and denoising (`golden::diffusion`).
#[test]
fn golden_diffusion() {
    check("diffusion copilot", golden::diffusion(), DIFFUSION);
}

#[test]
fn golden_goal_decoder() {
    check("goal decoder", golden::goal_decoder(), GOAL_DECODER);
}

#[test]
fn golden_recurrent_learner() {
    check(
        "recurrent learner",
        golden::recurrent_learner(),
        RECURRENT_LEARNER,
    );
}

/// The page's recurrent copilot flying and learning through the one episode step.
#[test]
fn golden_page_recurrent_copilot() {
    check(
        "page recurrent copilot",
        golden::page_recurrent_copilot(),
        PAGE_RECURRENT_COPILOT,
    );
}

#[test]
fn same_seed_same_trajectory_twice_in_one_process() {
    assert_eq!(golden::paper_lander(), golden::paper_lander());
}
