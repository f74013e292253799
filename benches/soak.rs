//! The long run that can fail: copilots trained on the lander with the noisy (alpha 0.5) and
//! the laggy (alpha 0.8) pilots for `SOAK_EPISODES` episodes each (default 3,000), seeds
//! `SOAK_SEEDS` (default 0,7), under `SOAK_PRESET` (default paper), the runs in parallel.
//!
//! It fails (exit code 1, naming the run and the figure) on:
//! - a non-finite weight or Q value;
//! - a Q value above the largest return any state of the run allows, plus a margin: the
//!   general reward is a difference of the potential phi(s) = -100 |v| - 100 |tilt| + 10 per
//!   leg down (the paper preset; no leg term under the authors'), so over any episode its
//!   discounted sum is at most max(phi) - phi(s) = 20 - phi(s), and the terminal feedback at
//!   most +100; fuel only subtracts. That per-state ceiling is computed on every state the
//!   copilot acts in, for every action, and the largest excess over it is printed with the
//!   state where it happened. A run fails when more than `Q_OVER_SHARE` of the states it acts
//!   in have a value above their own ceiling by more than the margin: divergence lifts values
//!   everywhere (the paper's hyperparameters: see `SOAK_PAPER_HYPERPARAMETERS`), while a
//!   network fitting values that span thousands can miss by a hundred or so in a few states
//!   it rarely sees (measured before the learning rate decayed: +133 in a lander shooting
//!   upward, laggy seed 7, in 0.35% of its states). Below there is no such bound (a tumbling lander's potential falls without
//!   limit: table runs have episodes returning -5,900), so a Q value fails when it is more
//!   than a margin below the lowest return-to-go any state of the run has actually had;
//! - the crash rate of the last 500 episodes more than 0.15 above the best 500-episode
//!   window of the run;
//! - resident memory growing more than 10% after every run's replay is full.
//!
//! `cargo bench --bench soak` (about 7 minutes on two cores; `SOAK_EPISODES=1000` for a
//! shorter one, `SOAK_PILOTS=laggy` for one pilot, `SOAK_PAPER_HYPERPARAMETERS=1` for the
//! paper's learner, which fails; `SOAK_LR_END`, `SOAK_TOTAL_STEPS`, `SOAK_TARGET_UPDATE` and
//! `SOAK_HUBER` change one knob of the learner). Memory is read from /proc/self/statm (Linux
//! only; skipped elsewhere).

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use sa_agent::copilot::{Copilot, PilotInput};
use sa_agent::dqn::DqnConfig;
use sa_episode::episode::{Assist, Episode, episode_seed};
use sa_episode::pilots::{PilotCalls, PilotKind};
use sa_sim::{EnvConfig, Preset, SceneKind};

const WINDOW: usize = 500;
const CRASH_RISE: f64 = 0.15;
const Q_MARGIN: f32 = 50.0;
/// The share of decision states allowed a value above their own ceiling by `Q_MARGIN`.
const Q_OVER_SHARE: f64 = 0.001;
/// How far below the lowest return-to-go seen a value may go (discounting makes a state's
/// true value at least its undiscounted losses; the margin absorbs the states not visited).
const Q_FLOOR_MARGIN: f32 = 100.0;
const RSS_GROWTH: f64 = 1.10;

fn rss_mib() -> Option<f64> {
    let statm = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: f64 = statm.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096.0 / (1024.0 * 1024.0))
}

/// The preset's learner, or with `SOAK_PAPER_HYPERPARAMETERS=1` the paper's (lr 1e-3, Huber
/// 1), which diverge: the run that shows the soak can fail.
fn learner(preset: Preset) -> DqnConfig {
    match std::env::var("SOAK_PAPER_HYPERPARAMETERS").as_deref() {
        Ok("1") => DqnConfig {
            target_period: DqnConfig::for_preset(preset).target_period,
            ..DqnConfig::paper_hyperparameters()
        },
        _ => DqnConfig::for_preset(preset),
    }
    .with_env_overrides()
}

/// Learner knobs for trying a fix without a rebuild: `SOAK_LR_END` (the learning rate reached
/// linearly at `total_steps`), `SOAK_TOTAL_STEPS`, `SOAK_TARGET_UPDATE`, `SOAK_HUBER`.
trait EnvOverrides {
    fn with_env_overrides(self) -> Self;
}

impl EnvOverrides for DqnConfig {
    fn with_env_overrides(mut self) -> Self {
        fn var<T: std::str::FromStr>(name: &str) -> Option<T> {
            let v = std::env::var(name).ok()?;
            Some(
                v.parse()
                    .unwrap_or_else(|_| panic!("{name}: not a number: {v}")),
            )
        }
        if let Some(v) = var("SOAK_LR_END") {
            self.lr_end = Some(v);
        }
        if let Some(v) = var("SOAK_TOTAL_STEPS") {
            self.total_steps = v;
        }
        if let Some(v) = var("SOAK_TARGET_UPDATE") {
            self.target_update = v;
        }
        if let Some(v) = var("SOAK_HUBER") {
            self.huber_delta = v;
        }
        self
    }
}

/// The largest return the lander allows from a state (see the module notes).
fn q_ceiling(obs: &[f32], preset: Preset) -> f32 {
    let legs = match preset {
        Preset::Paper => 10.0 * (obs[6] + obs[7]),
        Preset::Authors => 0.0,
    };
    let phi = -100.0 * (obs[2] * obs[2] + obs[3] * obs[3]).sqrt() - 100.0 * obs[4].abs() + legs;
    let phi_max = match preset {
        Preset::Paper => 20.0,
        Preset::Authors => 0.0,
    };
    phi_max - phi + 100.0
}

struct Report {
    name: String,
    failures: Vec<String>,
    lines: Vec<String>,
}

fn soak(
    pilot_kind: PilotKind,
    alpha: f32,
    seed: u64,
    preset: Preset,
    episodes: u32,
    full: &AtomicUsize,
) -> Report {
    let scene = SceneKind::Lander;
    let name = format!("{pilot_kind} alpha {alpha} seed {seed} ({preset})");
    let mut env = EnvConfig::new(scene)
        .preset(preset)
        .build()
        .expect("a scene's defaults build");
    let mut pilot = pilot_kind.make_for(scene, preset).expect("lander pilot");
    let spec = scene.spec();
    let mut copilot = Copilot::new(
        spec.obs_dim,
        spec.actions,
        PilotInput::OneHot,
        learner(preset),
        seed,
    )
    .with_preset_sharing(preset);
    let twice = PilotCalls::of(preset) == PilotCalls::TwicePerAssistedStep;
    let mut failures = Vec::new();
    let mut lines = Vec::new();
    let mut crashes: Vec<bool> = Vec::with_capacity(episodes as usize);
    let (mut worst_excess, mut lowest_q) = (f32::NEG_INFINITY, f32::INFINITY);
    let (mut highest_q, mut highest_ceiling) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
    let (mut states, mut states_over) = (0u64, 0u64);
    // Where the largest excess was seen, so a failure can be read (episode, step, state, Q).
    let mut worst_at = String::new();
    let mut lowest_to_go = f32::INFINITY;
    let mut rewards: Vec<f32> = Vec::with_capacity(1000);
    let mut ceilings: Vec<f32> = Vec::with_capacity(1000);
    // The ceiling checked against what happened: no discounted return-to-go the run has had
    // may exceed its state's ceiling, or the bound itself is wrong.
    let mut realised_excess = f32::NEG_INFINITY;
    let mut reported_full = false;
    let start = Instant::now();
    for ep in 0..episodes {
        let s = episode_seed(seed, ep);
        let mut e = Episode::begin(env.as_mut(), ep, s);
        pilot.reset(s);
        rewards.clear();
        ceilings.clear();
        while e.outcome().is_none() {
            let goal = env.goal();
            let shown = twice.then(|| pilot.act(e.obs(), &goal, spec.actions));
            let p = pilot.act(e.obs(), &goal, spec.actions);
            let input = copilot.input(e.obs(), shown.unwrap_or(p), &goal);
            let q = copilot.q_values(&input);
            let ceiling = q_ceiling(e.obs(), preset);
            highest_ceiling = highest_ceiling.max(ceiling);
            ceilings.push(ceiling);
            states += 1;
            states_over += u64::from(q.iter().any(|&v| v - ceiling > Q_MARGIN));
            for &v in &q {
                if !v.is_finite() {
                    failures.push(format!("episode {ep}: non-finite Q value {v}"));
                }
                if v - ceiling > worst_excess {
                    worst_excess = v - ceiling;
                    worst_at = format!(
                        "episode {ep} step {}: obs {:?}, pilot input {}, Q {:?}, ceiling {ceiling:.1}",
                        env.steps(),
                        e.obs(),
                        shown.unwrap_or(p),
                        q.iter()
                            .map(|x| (x * 10.0).round() / 10.0)
                            .collect::<Vec<_>>()
                    );
                }
                lowest_q = lowest_q.min(v);
                highest_q = highest_q.max(v);
            }
            let tick = e.step(
                env.as_mut(),
                p,
                Some(Assist {
                    copilot: &mut copilot,
                    alpha,
                    learn: true,
                    shown,
                }),
            );
            rewards.push(tick.step.reward.general + tick.step.reward.feedback);
            if failures.len() > 3 {
                break;
            }
        }
        let (mut to_go, mut discounted) = (0.0f32, 0.0f32);
        let gamma = copilot.config().gamma;
        for (r, c) in rewards.iter().zip(&ceilings).rev() {
            to_go += r;
            discounted = r + gamma * discounted;
            lowest_to_go = lowest_to_go.min(to_go);
            realised_excess = realised_excess.max(discounted - c);
        }
        copilot.train_after_episode(env.steps() as usize);
        crashes.push(e.outcome().is_some_and(|o| o.is_crash()));
        if !reported_full && copilot.replay_len() == copilot.config().buffer_size {
            reported_full = true;
            full.fetch_add(1, Ordering::SeqCst);
        }
        if copilot.q_params().iter().any(|p| !p.is_finite()) {
            failures.push(format!("episode {ep}: non-finite weights"));
        }
        if !failures.is_empty() {
            break;
        }
        if (ep + 1) % (episodes / 6).max(1) == 0 {
            let tail = &crashes[crashes.len().saturating_sub(WINDOW)..];
            lines.push(format!(
                "{name}: episode {:>5}, crash over the last {} {:.3}, Q above its ceiling by at most {worst_excess:.1}, lowest Q {lowest_q:.1} (lowest return-to-go {lowest_to_go:.1}), process RSS {:.1} MiB, {:.0} s",
                ep + 1,
                tail.len(),
                rate(tail),
                rss_mib().unwrap_or(f64::NAN),
                start.elapsed().as_secs_f64()
            ));
        }
    }
    lines.push(format!(
        "{name}: Q at most {highest_q:.1}, the largest return a state of the run allows {highest_ceiling:.1}; largest excess over a state's own ceiling {worst_excess:.1}, at {worst_at}"
    ));
    lines.push(format!(
        "{name}: realised discounted returns-to-go are at most {realised_excess:.2} from their state's ceiling (must be <= 0)"
    ));
    if realised_excess > 1e-2 {
        failures.push(format!(
            "a realised return exceeded its state's ceiling by {realised_excess:.3}: the bound is wrong"
        ));
    }
    let over_share = states_over as f64 / states.max(1) as f64;
    lines.push(format!(
        "{name}: {states_over} of {states} states ({over_share:.5}) valued above their own ceiling by more than {Q_MARGIN} (allowed share {Q_OVER_SHARE})"
    ));
    if over_share > Q_OVER_SHARE {
        failures.push(format!(
            "{over_share:.5} of the states acted in were valued above their own ceiling by more than {Q_MARGIN} (allowed {Q_OVER_SHARE})"
        ));
    }
    if highest_q > highest_ceiling + Q_MARGIN {
        failures.push(format!(
            "a Q value of {highest_q:.1} exceeded the largest return any state of the run allows ({highest_ceiling:.1}) by more than {Q_MARGIN}"
        ));
    }
    if lowest_q < lowest_to_go - Q_FLOOR_MARGIN {
        failures.push(format!(
            "a Q value fell to {lowest_q:.1}, more than {Q_FLOOR_MARGIN} below the lowest return-to-go the run had ({lowest_to_go:.1})"
        ));
    }
    if crashes.len() >= 2 * WINDOW {
        let windows: Vec<f64> = crashes.windows(WINDOW).map(rate).collect();
        let best = windows.iter().copied().fold(f64::INFINITY, f64::min);
        let last = *windows.last().expect("at least one window");
        lines.push(format!(
            "{name}: last-{WINDOW} crash {last:.3}, best {WINDOW}-episode window {best:.3} (allowed rise {CRASH_RISE})"
        ));
        if last > best + CRASH_RISE {
            failures.push(format!(
                "the last {WINDOW} episodes crash {last:.3}, more than {CRASH_RISE} above the best window's {best:.3}"
            ));
        }
    }
    Report {
        name,
        failures,
        lines,
    }
}

fn rate(xs: &[bool]) -> f64 {
    xs.iter().filter(|&&c| c).count() as f64 / xs.len().max(1) as f64
}

fn main() {
    let episodes: u32 = std::env::var("SOAK_EPISODES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3000);
    let seeds: Vec<u64> = std::env::var("SOAK_SEEDS")
        .unwrap_or_else(|_| "0,7".into())
        .split(',')
        .map(|s| {
            s.trim()
                .parse()
                .expect("SOAK_SEEDS: comma-separated integers")
        })
        .collect();
    let preset: Preset = std::env::var("SOAK_PRESET")
        .unwrap_or_else(|_| "paper".into())
        .parse()
        .expect("SOAK_PRESET: paper or authors");
    let pilots = std::env::var("SOAK_PILOTS").unwrap_or_else(|_| "noisy,laggy".into());
    let runs: Vec<(PilotKind, f32, u64)> = seeds
        .iter()
        .flat_map(|&s| [(PilotKind::Noisy, 0.5, s), (PilotKind::Laggy, 0.8, s)])
        .filter(|(p, _, _)| pilots.split(',').any(|n| n.trim() == p.to_string()))
        .collect();
    let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!(
        "soak: {} runs of {episodes} episodes ({preset} preset) on {threads} threads",
        runs.len()
    );
    let full = AtomicUsize::new(0);
    let next = AtomicUsize::new(0);
    let reports = Mutex::new(Vec::new());
    let rss = Mutex::new((None::<f64>, 0.0f64));
    let done = AtomicUsize::new(0);
    let start = Instant::now();
    std::thread::scope(|scope| {
        for _ in 0..threads {
            scope.spawn(|| {
                loop {
                    let i = next.fetch_add(1, Ordering::SeqCst);
                    let Some(&(p, a, s)) = runs.get(i) else { break };
                    let r = soak(p, a, s, preset, episodes, &full);
                    for l in &r.lines {
                        println!("{l}");
                    }
                    reports.lock().unwrap().push(r);
                    done.fetch_add(1, Ordering::SeqCst);
                }
            });
        }
        // Memory: from the moment every run's replay is full, the peak.
        scope.spawn(|| {
            while done.load(Ordering::SeqCst) < runs.len() {
                if let Some(now) = rss_mib() {
                    let mut g = rss.lock().unwrap();
                    if full.load(Ordering::SeqCst) == runs.len() {
                        let at_full = *g.0.get_or_insert(now);
                        g.1 = g.1.max(now.max(at_full));
                    }
                }
                std::thread::sleep(std::time::Duration::from_millis(500));
            }
        });
    });
    let mut failed = false;
    for r in reports.into_inner().unwrap() {
        for f in &r.failures {
            println!("FAIL {}: {f}", r.name);
            failed = true;
        }
    }
    match rss.into_inner().unwrap() {
        (Some(at_full), peak) => {
            println!(
                "rss when every replay was full {at_full:.1} MiB, peak after {peak:.1} MiB (ratio {:.3}, allowed {RSS_GROWTH})",
                peak / at_full
            );
            if peak / at_full > RSS_GROWTH {
                println!("FAIL memory grew after the replays were full");
                failed = true;
            }
        }
        (None, _) => println!("memory not measured (replays never all full, or not Linux)"),
    }
    println!("soak finished in {:.0} s", start.elapsed().as_secs_f64());
    if failed {
        std::process::exit(1);
    }
    println!("soak passed");
}
