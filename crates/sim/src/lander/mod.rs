//! Lunar Lander on rapier2d: Gymnasium LunarLander-v3's physics, and the paper's task on top.
//!
//! Contract: the body shapes, masses, joints, engine impulses (with their per-step dispersion
//! and their application points), reset push, observation normalisation and shaping follow
//! Gymnasium's Box2D version. The paper's task adds a pad drawn from nine places, six actions
//! (steering x main engine) and a reward split into a general part the copilot may see (speed,
//! tilt, legs, fuel) and a terminal feedback part. `LanderTask::Gym` keeps Gymnasium's fixed
//! centre pad and four actions so the physics can be compared with Gymnasium itself.
//!
//! How it is carried, and what differs from Box2D (measured in `docs/fidelity.md`):
//! - Reset: hull and legs start where Gymnasium starts them, the legs 0.6 m off their joints;
//!   the first tick runs rapier with impulse joints, which pull the legs in with a reaction on
//!   the hull like Box2D's.
//! - Free flight: the lander is one rigid body integrated like Box2D integrates a body
//!   ([`FreeFlight`]), the legs folding onto their limits kinematically.
//! - Near the ground: rapier, with the legs on multibody joints (impulse joints cannot carry
//!   the hull through legs 1.5% of its mass), one substep (Box2D's integrator) and 20
//!   Gauss-Seidel iterations. Velocities come from the multibody's generalized coordinates.
//! - Box2D polygons and edges carry a 0.01 m skin each; rapier shapes have none. We count a
//!   contact as touching within the same 0.02 m, so leg flags and crashes switch at the same
//!   geometric distance, but the lander rests about 1.5 cm lower.
//! - Sleep: Box2D's island test (below 0.01 m/s and 2 deg/s for 0.5 s) is applied to the hull
//!   here; rapier's own sleeping is off.

use rapier2d::prelude::*;

mod config;
mod engines;
mod physics;
mod task;

pub use config::{LanderConfig, LanderTask, LandingRule, ResetOptions, Wind};
pub use engines::Throttle;

use physics::{FreeFlight, Physics, build_physics, flat_terrain, pose_of};

use super::action::{ActionDim, ActionSpace};
use super::rng::SimRng;
use super::{Env, Outcome, Reward, SceneKind, SceneSpec, SceneView, Step, wrap_angle};

pub const FPS: u32 = 50;
pub const SCALE: f32 = 30.0;
pub const VIEWPORT_W: f32 = 600.0;
pub const VIEWPORT_H: f32 = 400.0;
/// World width and height in metres.
pub const W: f32 = VIEWPORT_W / SCALE;
pub const H: f32 = VIEWPORT_H / SCALE;
pub const HELIPAD_Y: f32 = H / 4.0;
pub const CHUNKS: usize = 11;

const MAIN_ENGINE_POWER: f32 = 13.0;
const SIDE_ENGINE_POWER: f32 = 0.6;
const INITIAL_RANDOM: f32 = 1000.0;
const LEG_AWAY: f32 = 20.0;
const LEG_DOWN: f32 = 18.0;
const LEG_W: f32 = 2.0;
const LEG_H: f32 = 8.0;
const LEG_SPRING_TORQUE: f32 = 40.0;
const SIDE_ENGINE_HEIGHT: f32 = 14.0;
const SIDE_ENGINE_AWAY: f32 = 12.0;
/// Box2D's skin on polygons and edges, 0.01 m each: shapes closer than this touch.
const TOUCH_DISTANCE: f32 = 0.02;
/// Gauss-Seidel iterations while rapier carries the lander away from the ground (see `tick`).
const FLIGHT_PGS_ITERATIONS: usize = 2;
/// Height of the hull's origin above the terrain below which rapier takes over from the rigid
/// free flight (the legs reach 0.55 m below the origin); two ticks of fall are added.
const NEAR_GROUND: f32 = 0.8;
/// The authors' human rule: both legs down this many ticks in a row counts as landed.
const LEGS_DOWN_TICKS: u32 = 50;

/// Hull outline in pixels (divide by SCALE for metres), counter-clockwise.
pub const HULL_POLY: [[f32; 2]; 6] = [
    [-14.0, 17.0],
    [-17.0, 0.0],
    [-17.0, -10.0],
    [17.0, -10.0],
    [17.0, 0.0],
    [14.0, 17.0],
];
/// Leg half-extents in metres.
pub const LEG_HALF: [f32; 2] = [LEG_W / SCALE, LEG_H / SCALE];

static STEER: ActionDim = ActionDim {
    name: "steer",
    values: &["left", "none", "right"],
};
static MAIN: ActionDim = ActionDim {
    name: "main",
    values: &["off", "on"],
};
static DIMS: [ActionDim; 2] = [
    ActionDim {
        name: STEER.name,
        values: STEER.values,
    },
    ActionDim {
        name: MAIN.name,
        values: MAIN.values,
    },
];

/// The paper's six actions, in the authors' order: `main = a / 3`, `steer = a % 3`,
/// so action 1 is the no-op.
pub static PAPER_ACTIONS: ActionSpace = ActionSpace {
    dims: &DIMS,
    components: &[&[0, 0], &[1, 0], &[2, 0], &[0, 1], &[1, 1], &[2, 1]],
};

/// Gymnasium's four: no-op, left engine, main engine, right engine.
pub static GYM_ACTIONS: ActionSpace = ActionSpace {
    dims: &DIMS,
    components: &[&[1, 0], &[0, 0], &[1, 1], &[2, 0]],
};

/// Gymnasium's time limit for LunarLander-v3, the same on both tasks (20 s at 50 fps).
pub const MAX_STEPS: u32 = 1000;

/// The paper's task: eight observations, the pad's x as the goal, six actions.
pub static PAPER_SPEC: SceneSpec = SceneSpec {
    kind: SceneKind::Lander,
    obs_dim: 8,
    goal_dim: 1,
    actions: &PAPER_ACTIONS,
    noop: 1,
    fps: FPS,
    max_steps: MAX_STEPS,
    obs_bounds: &OBS_BOUNDS,
};

/// Gymnasium's bounds for LunarLander-v3 (position, velocity, angle, angular velocity, legs),
/// kept as they are for the Gymnasium task. Leaving the screen ends the episode at |x| = 1
/// and the speeds stay far below 10, but the angle is never wrapped (a lander spinning before
/// it crashes passes 2 pi) and nothing stops a lander that holds its main engine from rising
/// past 2.5, in Gymnasium as here.
static GYM_OBS_BOUNDS: [[f32; 2]; 8] = {
    const TAU: f32 = 2.0 * core::f32::consts::PI;
    [
        [-2.5, 2.5],
        [-2.5, 2.5],
        [-10.0, 10.0],
        [-10.0, 10.0],
        [-TAU, TAU],
        [-10.0, 10.0],
        [0.0, 1.0],
        [0.0, 1.0],
    ]
};

/// The paper's task: Gymnasium's bounds with the height and the angle unbounded (see above).
static OBS_BOUNDS: [[f32; 2]; 8] = {
    let mut b = GYM_OBS_BOUNDS;
    b[1][1] = f32::INFINITY;
    b[4] = [f32::NEG_INFINITY, f32::INFINITY];
    b
};

/// Gymnasium's task on the same physics: its four actions, action 0 the no-op.
pub static GYM_SPEC: SceneSpec = SceneSpec {
    actions: &GYM_ACTIONS,
    noop: 0,
    obs_bounds: &GYM_OBS_BOUNDS,
    ..PAPER_SPEC
};

/// A body's pose for drawing.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Pose2 {
    pub x: f32,
    pub y: f32,
    pub angle: f32,
}

/// What the renderer needs, copied out so drawing never touches the physics.
#[derive(Clone, Debug, PartialEq)]
pub struct LanderView {
    /// Terrain surface points, left to right (metres).
    pub terrain: Vec<[f32; 2]>,
    pub pad_x: [f32; 2],
    pub pad_y: f32,
    pub hull: Pose2,
    pub legs: [Pose2; 2],
    pub leg_contact: [bool; 2],
    /// Engines fired on the last tick: main power (0 when off; the preset's power times the
    /// throttle's share) and side direction (-1, 0, +1).
    pub main_power: f32,
    pub side_dir: i8,
    pub outcome: Option<Outcome>,
    pub steps: u32,
    pub max_steps: u32,
}

pub struct Lander {
    cfg: LanderConfig,
    rng: SimRng,
    phys: Physics,
    terrain: Vec<[f32; 2]>,
    pad_x: [f32; 2],
    pad_y: f32,
    pad_center_norm: f32,
    obs: [f32; 8],
    prev_shaping: Option<f32>,
    prev_goal_shaping: Option<f32>,
    steps: u32,
    legs_down_streak: u32,
    /// The human landing rule's count: ticks in a row between the flags at ground level, and
    /// whether both legs touched in them.
    ground_streak: u32,
    ground_both_legs: bool,
    wind_idx: i64,
    torque_idx: i64,
    outcome: Option<Outcome>,
    last_main: f32,
    last_side: i8,
    /// Box2D's angle is continuous; rapier's wraps at pi, so we unwrap it.
    angle: f32,
    rest_ticks: u32,
    /// Set while the lander flies as one rigid body (see [`FreeFlight`]).
    flight: Option<FreeFlight>,
}

impl Lander {
    pub fn new(cfg: LanderConfig) -> Self {
        let mut l = Lander {
            cfg,
            rng: SimRng::new(0),
            phys: build_physics(&flat_terrain(), &cfg),
            terrain: Vec::new(),
            pad_x: [8.0, 12.0],
            pad_y: HELIPAD_Y,
            pad_center_norm: 0.0,
            obs: [0.0; 8],
            prev_shaping: None,
            prev_goal_shaping: None,
            steps: 0,
            legs_down_streak: 0,
            ground_streak: 0,
            ground_both_legs: false,
            wind_idx: 0,
            torque_idx: 0,
            outcome: None,
            last_main: 0.0,
            last_side: 0,
            angle: 0.0,
            rest_ticks: 0,
            flight: None,
        };
        l.reset(0);
        l
    }

    /// Reset with overrides (see [`ResetOptions`]); `reset(seed)` is this with none.
    pub fn reset_with(&mut self, seed: u64, opts: ResetOptions) -> Vec<f32> {
        let mut rng = SimRng::new(seed);

        // Terrain: 12 random heights, the pad's neighbourhood flattened, then smoothed.
        let mut height = [0.0f32; CHUNKS + 1];
        for h in height.iter_mut() {
            *h = rng.uniform(0.0, H / 2.0);
        }
        let chunk = match self.cfg.task {
            LanderTask::Gym => (CHUNKS / 2) as i64,
            LanderTask::Paper => match opts.pad_chunk {
                Some(k) => k.clamp(1, 9) as i64,
                None => rng.int_inclusive(1, 9),
            },
        };
        for i in (chunk - 2)..=(chunk + 2) {
            if (0..=CHUNKS as i64).contains(&i) {
                height[i as usize] = HELIPAD_Y;
            }
        }
        // Gymnasium's smoothing wraps index -1 to the last height; when the pad touches the
        // left wall, flatten that one too so the pad is level.
        if chunk - 2 < 0 {
            height[CHUNKS] = HELIPAD_Y;
        }
        let chunk_x = |i: usize| W / (CHUNKS - 1) as f32 * i as f32;
        let mut terrain = Vec::with_capacity(CHUNKS);
        for i in 0..CHUNKS {
            let prev = if i == 0 {
                height[CHUNKS]
            } else {
                height[i - 1]
            };
            let y = 0.33 * (prev + height[i] + height[i + 1]);
            terrain.push([chunk_x(i), y]);
        }
        let k = chunk as usize;
        self.pad_x = [chunk_x(k - 1), chunk_x(k + 1)];
        self.pad_y = terrain[k][1];
        self.pad_center_norm = (chunk_x(k) - W / 2.0) / (W / 2.0);
        self.terrain = terrain;

        self.phys = build_physics(&self.terrain, &self.cfg);

        let push = match opts.push {
            Some(p) => p,
            None => [
                rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM),
                rng.uniform(-INITIAL_RANDOM, INITIAL_RANDOM),
            ],
        };
        if self.cfg.wind.is_some() {
            self.wind_idx = rng.int_inclusive(-9999, 9999);
            self.torque_idx = rng.int_inclusive(-9999, 9999);
        }
        self.rng = rng;
        self.prev_shaping = None;
        self.prev_goal_shaping = None;
        self.steps = 0;
        self.legs_down_streak = 0;
        self.ground_streak = 0;
        self.ground_both_legs = false;
        self.outcome = None;
        self.angle = 0.0;
        self.rest_ticks = 0;
        self.flight = None;

        // Gymnasium applies the push as a force for the first tick, which is a no-op step
        // whose observation reset returns; that tick does not count toward the time limit.
        self.phys.world.bodies[self.phys.hull].add_force(Vector::new(push[0], push[1]), true);
        self.tick(Throttle::default());
        self.steps = 0;
        self.outcome = None;
        self.obs.to_vec()
    }

    fn hull_origin(&self) -> Vector {
        match &self.flight {
            Some(f) => f.hull_origin(),
            None => self.phys.world.bodies[self.phys.hull].translation(),
        }
    }

    /// The hull's centre-of-mass velocity and its angular velocity.
    fn velocity(&self) -> (Vector, f32) {
        match &self.flight {
            Some(f) => (f.hull_com_velocity(), f.omega),
            None => self.phys.hull_velocity(),
        }
    }

    /// The highest terrain under a lander at `x` (its legs span about 1.1 m either side).
    fn terrain_top_near(&self, x: f32) -> f32 {
        let spacing = W / (CHUNKS - 1) as f32;
        self.terrain
            .iter()
            .filter(|p| (p[0] - x).abs() <= 1.2 + spacing)
            .map(|p| p[1])
            .fold(0.0, f32::max)
    }

    fn poses(&self) -> (Pose2, [Pose2; 2]) {
        match &self.flight {
            Some(f) => f.poses(),
            None => {
                let w = &self.phys.world;
                (
                    pose_of(&w.bodies[self.phys.hull]),
                    [
                        pose_of(&w.bodies[self.phys.legs[0]]),
                        pose_of(&w.bodies[self.phys.legs[1]]),
                    ],
                )
            }
        }
    }

    /// One physics tick with the given action: the engines' pushes, the physics, then the
    /// task's observation, reward and outcome.
    fn tick(&mut self, throttle: Throttle) -> Reward {
        let push = self.engines(throttle);
        let contacts = self.advance(&push);
        self.steps += 1;
        self.score(contacts, &push)
    }
}

impl Env for Lander {
    fn spec(&self) -> &'static SceneSpec {
        match self.cfg.task {
            LanderTask::Paper => &PAPER_SPEC,
            LanderTask::Gym => &GYM_SPEC,
        }
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        self.reset_with(seed, ResetOptions::default())
    }

    fn step(&mut self, action: usize) -> Step {
        let throttle = self.throttle_of(action);
        self.step_throttle(throttle)
    }

    fn steps_throttle(&self) -> bool {
        true
    }

    fn step_throttle(&mut self, throttle: Throttle) -> Step {
        if let Some(outcome) = self.outcome {
            return Step {
                obs: self.obs.to_vec(),
                reward: Reward::default(),
                outcome: Some(outcome),
            };
        }
        let reward = self.tick(throttle);
        Step {
            obs: self.obs.to_vec(),
            reward,
            outcome: self.outcome,
        }
    }

    fn observe(&self) -> Vec<f32> {
        self.obs.to_vec()
    }

    fn goal(&self) -> Vec<f32> {
        vec![self.pad_center_norm]
    }

    fn goal_potential(&self, obs: &[f32], goal: &[f32]) -> Option<f32> {
        match (obs.len(), goal) {
            (8, &[pad]) => Some(self.goal_potential_at(obs, pad)),
            _ => None,
        }
    }

    fn steps(&self) -> u32 {
        self.steps
    }

    fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }

    fn view(&self) -> SceneView {
        let (hull, legs) = self.poses();
        SceneView::Lander(LanderView {
            terrain: self.terrain.clone(),
            pad_x: self.pad_x,
            pad_y: self.pad_y,
            hull,
            legs,
            leg_contact: [self.obs[6] > 0.5, self.obs[7] > 0.5],
            main_power: self.last_main,
            side_dir: self.last_side,
            outcome: self.outcome,
            steps: self.steps,
            max_steps: self.cfg.max_steps,
        })
    }
}
