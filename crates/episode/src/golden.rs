//! Golden hashes: fixed seeds and action scripts, every observation, reward part and outcome
//! hashed bit for bit, and the same for the learner (a double DQN trained on seeded
//! transitions, its Q values hashed), with the committed constants they must equal.
//! `tests/golden.rs` checks them natively and on wasm32 (in Node), so a platform difference
//! in any last bit fails there.
//!
//! If a deliberate change to the simulation or the learner moves a hash, re-mint the
//! constants with `sa golden` and commit them with the change that explains why.

use sa_agent::adam::{Adam, clip_grad_norm};
use sa_agent::dqn::{Dqn, DqnConfig};
use sa_agent::encoder::Recurrence;
use sa_agent::lstm::Lstm;
use sa_agent::replay::Transition;
use sa_sim::hash::{TrajectoryHash, hash_episode, hash_episode_with};
use sa_sim::rng::SimRng;
use sa_sim::{Env, Lander, LanderConfig, Quadrotor, QuadrotorConfig, Throttle, Wind};

/// Plays `episodes` episodes from consecutive seeds with actions from a seeded stream, biased
/// toward the main engine so the lander reaches the ground and rests sometimes.
fn trajectory_hash(env: &mut dyn Env, seed: u64, episodes: u32, max_steps: u32) -> u64 {
    let mut h = TrajectoryHash::default();
    let mut actions = SimRng::new(seed ^ 0xa5a5);
    let n = env.action_space().len() as i64;
    for ep in 0..episodes {
        hash_episode(&mut h, env, seed + ep as u64, max_steps as usize, || {
            actions.int_inclusive(0, n - 1) as usize
        });
    }
    h.finish()
}

pub fn paper_lander() -> u64 {
    trajectory_hash(&mut Lander::new(LanderConfig::default()), 11, 4, 1000)
}

pub fn gym_lander_with_wind() -> u64 {
    let cfg = LanderConfig {
        wind: Some(Wind::default()),
        ..LanderConfig::gym()
    };
    trajectory_hash(&mut Lander::new(cfg), 5, 4, 1000)
}

/// Gymnasium's continuous lander, throttles drawn uniformly (the main one biased up so that
/// episodes last), dead zones and clipping included: three episodes of the paper's task,
/// then three of Gymnasium's under a lighter gravity.
pub fn continuous_landers() -> u64 {
    let mut h = TrajectoryHash::default();
    let mut throttles = continuous_throttles();
    let light = LanderConfig {
        gravity: -6.5,
        ..LanderConfig::gym()
    };
    for (cfg, seed) in [(LanderConfig::default(), 21), (light, 31)] {
        let mut env = Lander::new(cfg);
        for ep in 0..3 {
            hash_episode_with(&mut h, &mut env, seed + ep, 1000, |env| {
                let [main, lateral] = throttles();
                env.step_throttle(Throttle { main, lateral })
            });
        }
    }
    h.finish()
}

/// The throttles [`continuous_landers`] steps, `[main, lateral]`, in order (the Python
/// package replays them through Gymnasium's API).
pub fn continuous_throttles() -> impl FnMut() -> [f32; 2] {
    let mut rng = SimRng::new(21 ^ 0xa5a5);
    move || {
        let main = rng.uniform(-0.7, 1.2);
        [main, rng.uniform(-1.2, 1.2)]
    }
}

pub fn quadrotor() -> u64 {
    trajectory_hash(&mut Quadrotor::new(QuadrotorConfig::default()), 3, 20, 450)
}

/// A double DQN (14-64-64-6) trained 300 minibatch steps on 2,000 seeded transitions, then
/// its Q values on 50 inputs, hashed bit for bit: the network kernels (AVX2 natively,
/// simd128 on wasm32, scalar elsewhere) must agree to the last bit.
pub fn learner() -> u64 {
    let dqn = Dqn::new(
        14,
        6,
        DqnConfig {
            learning_starts: 100,
            ..DqnConfig::paper_hyperparameters()
        },
        3,
    );
    trained_hash(dqn, 11, (7, 3.0), 50, 300)
}

/// A recurrent learner (an LSTM of 8 units over a window of 4 inputs of 14, under a
/// 22-64-64-6 head) trained 200 minibatch steps on 2,000 seeded transitions, then its Q values
/// on 50 inputs, hashed bit for bit: the encoder's gates use its own exponential and its
/// passes the network kernels, so native and wasm32 must agree.
pub fn recurrent_learner() -> u64 {
    let r = Recurrence {
        hidden: 8,
        window: 4,
        stride: 1,
    };
    let dqn = Dqn::new(
        r.input_dim(14),
        6,
        DqnConfig {
            learning_starts: 100,
            recurrent: Some(r),
            ..DqnConfig::default()
        },
        5,
    );
    trained_hash(dqn, 13, (5, 2.0), 40, 200)
}

/// Feeds `dqn` 2,000 transitions of uniform inputs from seed `data` (action `i % 6`, reward
/// `(i % m) - offset` for `rewards = (m, offset)`, an episode end every `episode` steps),
/// runs `updates` minibatch updates and hashes its Q values on 50 further inputs.
fn trained_hash(mut dqn: Dqn, data: u64, rewards: (u32, f32), episode: u32, updates: usize) -> u64 {
    let dim = dqn.input_dim();
    let mut rng = SimRng::new(data);
    let mut input = || {
        (0..dim)
            .map(|_| rng.uniform(-1.0, 1.0))
            .collect::<Vec<f32>>()
    };
    for i in 0..2_000u32 {
        let (a, b) = (input(), input());
        dqn.observe(Transition {
            input: a,
            action: i % 6,
            reward: (i % rewards.0) as f32 - rewards.1,
            next_input: b,
            done: i % episode == episode - 1,
        });
    }
    dqn.train(updates);
    let mut h = TrajectoryHash::default();
    for _ in 0..50 {
        let x = input();
        h.f32s(&dqn.q_values(&x));
    }
    h.finish()
}

/// The page's recurrent copilot (`copilot=recurrent`, [`crate::pilots::decoding::PAGE_RECURRENCE`])
/// assisting the sensor pilot on the paper's lander through the one episode step, learning
/// as the page does (store, then train after each episode), for 12 episodes; the episodes'
/// steps, returns and overrides and its Q values on the last input, hashed bit for bit. The
/// sensor pilot needs no shipped network, so this runs in Node as it does natively.
pub fn page_recurrent_copilot() -> u64 {
    use crate::episode::{Play, run_episode_as};
    use crate::pilots::{PilotCalls, PilotKind};
    use sa_sim::{EnvConfig, Preset, SceneKind};
    let scene = SceneKind::Lander;
    let mut copilot = crate::pilots::decoding::recurrent_copilot(
        scene,
        Preset::Paper,
        crate::pilots::decoding::DecoderKind::Raw,
    )
    .expect("the raw recurrent copilot needs nothing fetched");
    let mut env = EnvConfig::new(scene)
        .preset(Preset::Paper)
        .build()
        .expect("a scene's defaults build");
    let mut pilot = PilotKind::Sensor.make(scene).expect("the sensor pilot");
    let play = Play {
        alpha: 0.5,
        train: true,
        calls: PilotCalls::Once,
    };
    let mut h = TrajectoryHash::default();
    for ep in 0..12 {
        let r = run_episode_as(
            env.as_mut(),
            pilot.as_mut(),
            Some(&mut copilot),
            play,
            ep,
            crate::episode::episode_seed(17, ep),
        );
        h.u32(r.steps);
        h.u32(r.overrides);
        h.f32(r.return_general as f32);
    }
    assert!(
        copilot.updates() > 0,
        "the golden run reaches the learner's first updates"
    );
    h.u32(copilot.updates() as u32);
    let probe: Vec<f32> = (0..copilot.input_dim())
        .map(|i| (i as f32 * 0.13).sin())
        .collect();
    h.f32s(&copilot.q_values(&probe));
    h.finish()
}

/// An LSTM goal decoder (14 inputs, 16 units, 1 output) trained 40 Adam steps by
/// backpropagation through time on 4 seeded 30-step sequences, then its outputs over a fifth
/// sequence, hashed bit for bit: its gates use `libm`, so native and wasm32 must agree.
pub fn goal_decoder() -> u64 {
    let mut rng = SimRng::new(21);
    let mut net = Lstm::new(14, 16, 1, || rng.unit());
    let mut seq = || -> (Vec<f32>, Vec<f32>) {
        let xs = (0..30 * 14).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let ys = (0..30).map(|_| rng.uniform(-0.8, 0.8)).collect();
        (xs, ys)
    };
    let data: Vec<_> = (0..4).map(|_| seq()).collect();
    let (probe, _) = seq();
    let mut adam = Adam::new(net.params().len(), 1e-2);
    let mut grad = vec![0.0; net.params().len()];
    for step in 0..40 {
        grad.iter_mut().for_each(|g| *g = 0.0);
        let (xs, ys) = &data[step % data.len()];
        net.loss_and_grad(xs, ys, &mut grad);
        clip_grad_norm(&mut grad, 1.0);
        adam.step(net.params_mut(), &grad);
    }
    let mut h = TrajectoryHash::default();
    h.f32s(&net.outputs(&probe));
    h.f32s(net.params());
    h.finish()
}

/// A diffusion copilot (two hidden layers of 16, a 12-step schedule) trained 60 updates on
/// 300 seeded demonstration pairs of the lander, then its denoised points at levels 0.5 and
/// 1 over 20 probe observations and its weights, hashed bit for bit: the schedule, the time
/// features and the normal draws use `libm`, so native and wasm32 must agree.
pub fn diffusion() -> u64 {
    use sa_agent::diffusion::{Demonstrations, DiffusionConfig, TrainConfig, encode, train};
    use sa_sim::SceneKind;
    let spec = SceneKind::Lander.spec();
    let mut rng = SimRng::new(41);
    let mut demos = Demonstrations::new(spec.obs_dim, 2);
    let mut obs = || -> Vec<f32> { (0..spec.obs_dim).map(|_| rng.uniform(-1.0, 1.0)).collect() };
    let mut probes = Vec::new();
    for i in 0..320 {
        let o = obs();
        if i < 300 {
            let a = usize::from(o[0] > 0.0) * 3 + usize::from(o[1] > 0.0) * 2;
            demos.push(&o, &encode(spec.actions, a.min(5)));
        } else {
            probes.push(o);
        }
    }
    let model = DiffusionConfig {
        steps: 12,
        hidden: vec![16, 16],
        ..DiffusionConfig::default()
    };
    let cfg = TrainConfig {
        updates: 60,
        batch: 32,
        seed: 5,
        ..TrainConfig::default()
    };
    let (mut p, report) = train(SceneKind::Lander, model, &demos, &cfg, |_, _| {});
    let mut h = TrajectoryHash::default();
    for o in &probes {
        h.f32s(&p.assist(o, &[1.0, -1.0], 0.5));
        h.f32s(&p.assist(o, &[0.0, 1.0], 1.0));
    }
    h.f32s(&report.loss_curve);
    h.f32s(p.params());
    h.finish()
}

pub const LEARNER: u64 = 0x27ca21e3e3670426;
pub const GOAL_DECODER: u64 = 0xc99c88f57797f76e;
pub const RECURRENT_LEARNER: u64 = 0xeee8dff203ed53e5;
pub const PAGE_RECURRENT_COPILOT: u64 = 0xeeb021b7bad5dce0;
pub const DIFFUSION: u64 = 0x0be4ee463684e5f3;

pub const PAPER_LANDER: u64 = 0xcaf82ff57e9605aa;
pub const GYM_LANDER_WIND: u64 = 0x91684b4b2650c62f;
pub const QUADROTOR: u64 = 0xcf68e8a1d4eb5c2a;
pub const CONTINUOUS_LANDERS: u64 = 0x0e79b48d19b5ab09;

/// Every golden hash with its name, its value now and the committed one.
pub fn all() -> [(&'static str, u64, u64); 9] {
    [
        ("PAPER_LANDER", paper_lander(), PAPER_LANDER),
        ("GYM_LANDER_WIND", gym_lander_with_wind(), GYM_LANDER_WIND),
        (
            "CONTINUOUS_LANDERS",
            continuous_landers(),
            CONTINUOUS_LANDERS,
        ),
        ("QUADROTOR", quadrotor(), QUADROTOR),
        ("LEARNER", learner(), LEARNER),
        ("GOAL_DECODER", goal_decoder(), GOAL_DECODER),
        ("RECURRENT_LEARNER", recurrent_learner(), RECURRENT_LEARNER),
        (
            "PAGE_RECURRENT_COPILOT",
            page_recurrent_copilot(),
            PAGE_RECURRENT_COPILOT,
        ),
        ("DIFFUSION", diffusion(), DIFFUSION),
    ]
}
