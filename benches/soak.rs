//! The long run: a copilot trained with the noisy pilot for `SOAK_EPISODES` episodes
//! (default 10,000, quadrotor, alpha 0.5), printing resident memory every tenth of the run
//! and checking the weights for NaN. Memory should be flat once the replay buffer is full.
//!
//! `cargo bench --bench soak` (`SOAK_EPISODES=2000` for a shorter one; Linux only for the
//! memory figure, read from /proc/self/statm).

use std::time::Instant;

use shared_autonomy::agent::copilot::{Copilot, PilotInput};
use shared_autonomy::agent::dqn::DqnConfig;
use shared_autonomy::episode::{episode_seed, run_episode};
use shared_autonomy::pilots::PilotKind;
use shared_autonomy::sim::{SceneKind, make_env};

fn rss_mib() -> Option<f64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0 / (1024.0 * 1024.0))
}

fn main() {
    let episodes: u32 = std::env::var("SOAK_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000);
    let scene = SceneKind::Quadrotor;
    let mut env = make_env(scene);
    let mut pilot = PilotKind::Noisy.make(scene).expect("noisy pilot");
    let mut copilot = Copilot::new(
        env.obs_dim(),
        env.action_space(),
        PilotInput::OneHot,
        DqnConfig::default(),
        0,
    );
    let start = Instant::now();
    let mut full_at: Option<f64> = None;
    let mut peak_after_full = 0.0f64;
    for ep in 0..episodes {
        run_episode(
            env.as_mut(),
            &mut pilot,
            Some(&mut copilot),
            0.5,
            ep,
            episode_seed(0, ep),
            true,
        );
        let rss = rss_mib().unwrap_or(f64::NAN);
        if full_at.is_none() && copilot.dqn.replay_len() == copilot.dqn.cfg.buffer_size {
            full_at = Some(rss);
        }
        if full_at.is_some() {
            peak_after_full = peak_after_full.max(rss);
        }
        if (ep + 1) % (episodes / 10).max(1) == 0 {
            let finite = copilot.dqn.q.params().iter().all(|p| p.is_finite());
            println!(
                "episode {:>6}: rss {rss:.1} MiB, replay {}, weights finite: {finite}, {:.0} s",
                ep + 1,
                copilot.dqn.replay_len(),
                start.elapsed().as_secs_f64()
            );
            assert!(finite, "NaN weights after episode {}", ep + 1);
        }
    }
    match full_at {
        Some(full) => println!(
            "rss when the replay filled {full:.1} MiB, peak after {peak_after_full:.1} MiB (ratio {:.3})",
            peak_after_full / full
        ),
        None => println!("the replay never filled in {episodes} episodes"),
    }
}
