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
use serde::{Deserialize, Serialize};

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

/// The paper's task: eight observations, the pad's x as the goal, six actions.
pub static PAPER_SPEC: SceneSpec = SceneSpec {
    kind: SceneKind::Lander,
    obs_dim: 8,
    goal_dim: 1,
    actions: &PAPER_ACTIONS,
    noop: 1,
    fps: FPS,
};

/// Gymnasium's task on the same physics: its four actions, action 0 the no-op.
pub static GYM_SPEC: SceneSpec = SceneSpec {
    actions: &GYM_ACTIONS,
    noop: 0,
    ..PAPER_SPEC
};

/// Which task runs on the shared physics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum LanderTask {
    /// The paper's: random pad, six actions, goal-free general reward, +-100 feedback.
    #[default]
    Paper,
    /// Gymnasium LunarLander-v3: centre pad, four actions, Gymnasium's reward.
    Gym,
}

/// Gymnasium's optional wind and turbulence.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Wind {
    pub power: f32,
    pub turbulence: f32,
}

impl Default for Wind {
    fn default() -> Self {
        Wind {
            power: 15.0,
            turbulence: 1.5,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LanderConfig {
    pub task: LanderTask,
    /// Human play: a hull touch is forgiven when both legs are already down and the hull is
    /// slower than 1.5 m/s, because the paper made the legs more resistant to crashing for
    /// its participants.
    pub forgiving_legs: bool,
    pub wind: Option<Wind>,
    /// Engine dispersion on (Gymnasium) or off (for trajectory comparisons).
    pub dispersion: bool,
    pub max_steps: u32,
    /// Solver substeps per tick; see the module notes on Box2D's iterations.
    pub solver_iterations: u32,
    /// Gauss-Seidel iterations per substep.
    pub pgs_iterations: u32,
}

impl Default for LanderConfig {
    fn default() -> Self {
        LanderConfig {
            task: LanderTask::Paper,
            forgiving_legs: false,
            wind: None,
            dispersion: true,
            max_steps: 1000,
            solver_iterations: 1,
            pgs_iterations: 20,
        }
    }
}

impl LanderConfig {
    pub fn gym() -> Self {
        LanderConfig {
            task: LanderTask::Gym,
            ..Default::default()
        }
    }
}

/// Options for one reset beyond the seed, for comparisons with other simulators.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ResetOptions {
    /// Replace the random initial push (newtons, applied for one tick).
    pub push: Option<[f32; 2]>,
    /// Replace the random pad chunk (1..=9) in the paper's task.
    pub pad_chunk: Option<u32>,
}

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
    /// Engines fired on the last tick: main power (0 or 1) and side direction (-1, 0, +1).
    pub main_power: f32,
    pub side_dir: i8,
    pub outcome: Option<Outcome>,
    pub steps: u32,
    pub max_steps: u32,
}

struct Physics {
    world: PhysicsWorld,
    hull: RigidBodyHandle,
    legs: [RigidBodyHandle; 2],
    hull_collider: ColliderHandle,
    leg_colliders: [ColliderHandle; 2],
    ground: ColliderHandle,
    /// The impulse joints of the first tick; `None` once articulated.
    snap_joints: Option<[ImpulseJointHandle; 2]>,
    multibody: Option<MultibodyJointHandle>,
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

    pub fn config(&self) -> &LanderConfig {
        &self.cfg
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
        self.outcome = None;
        self.angle = 0.0;
        self.rest_ticks = 0;
        self.flight = None;

        // Gymnasium applies the push as a force for the first tick, which is a no-op step
        // whose observation reset returns; that tick does not count toward the time limit.
        self.phys.world.bodies[self.phys.hull].add_force(Vector::new(push[0], push[1]), true);
        let noop = self.noop_action();
        self.tick(noop);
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

    /// One physics tick with the given action; updates observation, shaping and outcome.
    fn tick(&mut self, action: usize) -> Reward {
        let space = self.action_space();
        let comp = if action < space.len() {
            space.components(action)
        } else {
            space.components(self.noop_action())
        };
        let side_dir: i8 = comp[0] as i8 - 1;
        let main_on = comp[1] == 1;

        let legs_touching = self.obs[6] > 0.5 || self.obs[7] > 0.5;
        // Everything pushing the lander this tick, collected first and applied to whichever
        // model carries it (rapier, or the rigid free flight).
        let mut pushes: [(Vector, Vector); 2] = [(Vector::ZERO, Vector::ZERO); 2];
        let mut n_pushes = 0;
        let mut wind_force = Vector::ZERO;
        let mut wind_torque = 0.0;
        if let Some(wind) = self.cfg.wind
            && !legs_touching
        {
            let wave = |k: i64| {
                let k = k as f32;
                libm::tanhf(libm::sinf(0.02 * k) + libm::sinf(core::f32::consts::PI * 0.01 * k))
            };
            wind_force = Vector::new(wave(self.wind_idx) * wind.power, 0.0);
            wind_torque = wave(self.torque_idx) * wind.turbulence;
            self.wind_idx += 1;
            self.torque_idx += 1;
        }

        // Two dispersion draws every tick, whatever the action, as in Gymnasium.
        let (d0, d1) = if self.cfg.dispersion {
            (
                self.rng.uniform(-1.0, 1.0) / SCALE,
                self.rng.uniform(-1.0, 1.0) / SCALE,
            )
        } else {
            (0.0, 0.0)
        };
        let angle = self.angle;
        let tip = [libm::sinf(angle), libm::cosf(angle)];
        let side = [-tip[1], tip[0]];
        let pos = self.hull_origin();

        let mut m_power = 0.0;
        if main_on {
            m_power = 1.0;
            let k = 4.0 / SCALE + 2.0 * d0;
            let ox = tip[0] * k + side[0] * d1;
            let oy = -tip[1] * k - side[1] * d1;
            let impulse = Vector::new(
                -ox * MAIN_ENGINE_POWER * m_power,
                -oy * MAIN_ENGINE_POWER * m_power,
            );
            pushes[n_pushes] = (impulse, Vector::new(pos.x + ox, pos.y + oy));
            n_pushes += 1;
        }
        let mut s_power = 0.0;
        if side_dir != 0 {
            s_power = 1.0;
            let k = 3.0 * d1 + side_dir as f32 * SIDE_ENGINE_AWAY / SCALE;
            let ox = tip[0] * d0 + side[0] * k;
            let oy = -tip[1] * d0 - side[1] * k;
            let at = Vector::new(
                pos.x + ox - tip[0] * 17.0 / SCALE,
                pos.y + oy + tip[1] * SIDE_ENGINE_HEIGHT / SCALE,
            );
            let impulse = Vector::new(
                -ox * SIDE_ENGINE_POWER * s_power,
                -oy * SIDE_ENGINE_POWER * s_power,
            );
            pushes[n_pushes] = (impulse, at);
            n_pushes += 1;
        }
        let pushes = &pushes[..n_pushes];
        self.last_main = m_power;
        self.last_side = side_dir;

        // Which model carries this tick. Near the ground: rapier with multibody legs and the
        // full Gauss-Seidel count. Just after reset: rapier with impulse joints while the legs
        // settle onto their limits. In between: the lander is one rigid body in free fall.
        let (vel_now, _) = self.velocity();
        let reach = NEAR_GROUND + 2.0 * vel_now.y.abs() / FPS as f32;
        let near_ground = pos.y - self.terrain_top_near(pos.x) < reach;
        if near_ground {
            if let Some(flight) = self.flight.take() {
                flight.restore(&mut self.phys);
            }
        } else if self.flight.is_none() && self.steps > 0 && self.phys.multibody.is_none() {
            self.flight = Some(FreeFlight::capture(&self.phys));
        }

        let (hull_contact, leg_contact) = if let Some(flight) = &mut self.flight {
            flight.advance(pushes, wind_force, wind_torque);
            (false, [false, false])
        } else {
            let p = &mut self.phys;
            if near_ground {
                p.articulate();
            }
            p.world.integration_parameters.num_internal_pgs_iterations = if near_ground {
                self.cfg.pgs_iterations.max(1) as usize
            } else {
                FLIGHT_PGS_ITERATIONS
            };
            // Box2D applies engine impulses to the velocities before its step. rapier's
            // multibody links take their velocities from the articulation, not from impulses,
            // so each impulse is applied as a force over the one-substep tick: the velocity
            // change and the position update that follow are Box2D's.
            let inv_dt = FPS as f32;
            let hull = &mut p.world.bodies[p.hull];
            for &(impulse, at) in pushes {
                hull.add_force_at_point(impulse * inv_dt, at, true);
            }
            hull.add_force(wind_force, true);
            hull.add_torque(wind_torque, true);
            p.world.step();
            // Box2D clears applied forces after every step; rapier keeps them until told.
            let hull = &mut p.world.bodies[p.hull];
            hull.reset_forces(false);
            hull.reset_torques(false);
            (
                touching(&p.world, p.hull_collider, p.ground),
                [
                    touching(&p.world, p.leg_colliders[0], p.ground),
                    touching(&p.world, p.leg_colliders[1], p.ground),
                ],
            )
        };
        self.steps += 1;

        let pos = self.hull_origin();
        let (vel, omega) = self.velocity();
        let speed = libm::sqrtf(vel.x * vel.x + vel.y * vel.y);
        match &self.flight {
            // The free flight integrates the angle itself, unwrapped like Box2D's.
            Some(f) => self.angle = f.angle,
            None => {
                let wrapped = self.phys.world.bodies[self.phys.hull].rotation().angle();
                let turn = wrap_angle(wrapped - self.angle);
                self.angle += turn;
            }
        }
        // Box2D's sleep test: below 0.01 m/s and 2 deg/s for half a second.
        let still = speed < 0.01 && omega.abs() < 2.0f32.to_radians();
        self.rest_ticks = if still { self.rest_ticks + 1 } else { 0 };
        let asleep = self.rest_ticks >= FPS / 2;
        self.obs = [
            (pos.x - W / 2.0) / (W / 2.0),
            (pos.y - (HELIPAD_Y + LEG_DOWN / SCALE)) / (H / 2.0),
            vel.x * (W / 2.0) / FPS as f32,
            vel.y * (H / 2.0) / FPS as f32,
            self.angle,
            20.0 * omega / FPS as f32,
            if leg_contact[0] { 1.0 } else { 0.0 },
            if leg_contact[1] { 1.0 } else { 0.0 },
        ];
        let s = &self.obs;
        let shaping = -100.0 * libm::sqrtf(s[2] * s[2] + s[3] * s[3]) - 100.0 * s[4].abs()
            + 10.0 * s[6]
            + 10.0 * s[7];
        let pad_dx = match self.cfg.task {
            LanderTask::Gym => s[0],
            // The paper's pad moves; distance shaping is measured to it.
            LanderTask::Paper => s[0] - self.pad_center_norm,
        };
        let goal_shaping = -100.0 * libm::sqrtf(pad_dx * pad_dx + s[1] * s[1]);
        let mut reward = Reward {
            general: self.prev_shaping.map_or(0.0, |prev| shaping - prev)
                - 0.30 * m_power
                - 0.03 * s_power,
            feedback: 0.0,
            goal_shaping: self
                .prev_goal_shaping
                .map_or(0.0, |prev| goal_shaping - prev),
        };
        self.prev_shaping = Some(shaping);
        self.prev_goal_shaping = Some(goal_shaping);

        self.legs_down_streak = if leg_contact[0] && leg_contact[1] {
            self.legs_down_streak + 1
        } else {
            0
        };
        let between_flags = pos.x >= self.pad_x[0] && pos.x <= self.pad_x[1];
        let forgiven = self.cfg.forgiving_legs && leg_contact[0] && leg_contact[1] && speed < 1.5;
        let landed = asleep
            || (self.cfg.task == LanderTask::Paper && self.legs_down_streak >= LEGS_DOWN_TICKS);

        let outcome = if hull_contact && !forgiven {
            Some(Outcome::Crash)
        } else if s[0].abs() >= 1.0 {
            Some(Outcome::OutOfBounds)
        } else if landed {
            Some(if between_flags {
                Outcome::Success
            } else {
                Outcome::LandedOffTarget
            })
        } else if self.steps >= self.cfg.max_steps {
            Some(Outcome::Timeout)
        } else {
            None
        };
        // Like Gymnasium, a terminal tick's reward is replaced by the terminal value.
        let terminal = match (outcome, self.cfg.task) {
            (Some(Outcome::Crash | Outcome::OutOfBounds), _) => Some(-100.0),
            (Some(Outcome::Success), _) => Some(100.0),
            // Gymnasium rewards coming to rest anywhere; the paper only at the site.
            (Some(Outcome::LandedOffTarget), LanderTask::Gym) => Some(100.0),
            (Some(Outcome::LandedOffTarget), LanderTask::Paper) => Some(0.0),
            _ => None,
        };
        if let Some(v) = terminal {
            reward = Reward {
                general: 0.0,
                feedback: v,
                goal_shaping: 0.0,
            };
        }
        self.outcome = outcome;
        reward
    }
}

fn flat_terrain() -> Vec<[f32; 2]> {
    (0..CHUNKS)
        .map(|i| [W / (CHUNKS - 1) as f32 * i as f32, HELIPAD_Y])
        .collect()
}

const GROUND_GROUP: Group = Group::GROUP_1;
const HULL_GROUP: Group = Group::GROUP_2;
const LEG_GROUP: Group = Group::GROUP_3;

fn build_physics(terrain: &[[f32; 2]], cfg: &LanderConfig) -> Physics {
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, -10.0);
    let ip = &mut world.integration_parameters;
    ip.dt = 1.0 / FPS as f32;
    ip.num_solver_iterations = cfg.solver_iterations.max(1) as usize;
    ip.num_internal_pgs_iterations = cfg.pgs_iterations.max(1) as usize;
    // Contacts must exist by the time shapes are within Box2D's skin distance.
    ip.normalized_prediction_distance = 2.0 * TOUCH_DISTANCE;
    // Recycled contacts may carry distances up to 5 cm stale; leg flags need fresh ones.
    ip.contact_recycling = false;

    let friction = CoefficientCombineRule::GeometricMean;
    let groups = |member: Group, filter: Group| {
        InteractionGroups::new(member, filter, InteractionTestMode::And)
    };

    // Ground: the surface polyline and the flat bottom edge, on one fixed body.
    let ground_body = world.insert_body(RigidBodyBuilder::fixed());
    let mut verts = vec![Vector::new(0.0, 0.0), Vector::new(W, 0.0)];
    let mut idx = vec![[0u32, 1u32]];
    for (i, p) in terrain.iter().enumerate() {
        verts.push(Vector::new(p[0], p[1]));
        if i + 1 < terrain.len() {
            idx.push([2 + i as u32, 3 + i as u32]);
        }
    }
    let ground = world.insert_collider(
        ColliderBuilder::polyline(verts, Some(idx))
            .friction(0.1)
            .friction_combine_rule(friction)
            .restitution(0.0)
            .collision_groups(groups(GROUND_GROUP, Group::ALL)),
        Some(ground_body),
    );

    let init = Vector::new(W / 2.0, H);
    let hull_body = RigidBodyBuilder::dynamic()
        .translation(init)
        .can_sleep(false)
        .build();
    let hull = world.insert_body(hull_body);
    let hull_pts: Vec<Vector> = HULL_POLY
        .iter()
        .map(|p| Vector::new(p[0] / SCALE, p[1] / SCALE))
        .collect();
    let hull_collider = world.insert_collider(
        ColliderBuilder::convex_polyline(hull_pts)
            .expect("the hull outline is convex")
            .density(5.0)
            .friction(0.1)
            .friction_combine_rule(friction)
            .restitution(0.0)
            .collision_groups(groups(HULL_GROUP, GROUND_GROUP)),
        Some(hull),
    );

    let mut legs = [hull; 2];
    let mut snap_joints = [ImpulseJointHandle::invalid(); 2];
    let mut leg_colliders = [hull_collider; 2];
    for (n, i) in [-1.0f32, 1.0].into_iter().enumerate() {
        // Gymnasium's start: beside the hull, off its joint by LEG_DOWN; the joint pulls the
        // leg into place on the first tick, and the hull takes the reaction.
        let angle = 0.05 * i;
        let leg = world.insert_body(
            RigidBodyBuilder::dynamic()
                .can_sleep(false)
                .translation(Vector::new(init.x - i * LEG_AWAY / SCALE, init.y))
                .rotation(angle)
                .build(),
        );
        leg_colliders[n] = world.insert_collider(
            ColliderBuilder::cuboid(LEG_HALF[0], LEG_HALF[1])
                .density(1.0)
                .friction(0.2)
                .friction_combine_rule(friction)
                .restitution(0.0)
                .collision_groups(groups(LEG_GROUP, GROUND_GROUP)),
            Some(leg),
        );
        snap_joints[n] = world.insert_impulse_joint(hull, leg, leg_joint(i));
        legs[n] = leg;
    }
    Physics {
        world,
        hull,
        legs,
        hull_collider,
        leg_colliders,
        ground,
        snap_joints: Some(snap_joints),
        multibody: None,
    }
}

/// The hull-leg revolute joint: pinned at the hull's origin, limited, with Box2D's motor (a
/// velocity target of 0.3 rad/s toward the folded limit, capped at LEG_SPRING_TORQUE).
fn leg_joint(i: f32) -> RevoluteJointBuilder {
    let limits = if i < 0.0 { [0.4, 0.9] } else { [-0.9, -0.4] };
    RevoluteJointBuilder::new()
        .local_anchor1(Vector::new(0.0, 0.0))
        .local_anchor2(Vector::new(i * LEG_AWAY / SCALE, LEG_DOWN / SCALE))
        .contacts_enabled(false)
        .limits(limits)
        // Force-based with a large damping is a velocity constraint capped at the max torque,
        // like Box2D's; rapier's acceleration-based default barely pushes.
        .motor_model(MotorModel::ForceBased)
        .motor_velocity(0.3 * i, 1.0e4)
        .motor_max_force(LEG_SPRING_TORQUE)
}

impl Physics {
    /// The hull's centre-of-mass velocity and angular velocity.
    fn hull_velocity(&self) -> (Vector, f32) {
        if let Some(h) = self.multibody
            && let Some((mb, _)) = self.world.multibody_joints.get(h)
        {
            let gv = mb.generalized_velocity();
            return (Vector::new(gv[0], gv[1]), gv[2]);
        }
        let hull = &self.world.bodies[self.hull];
        (hull.linvel(), hull.angvel())
    }

    /// After the first tick, replace the impulse joints by multibody (reduced-coordinate)
    /// joints. The legs weigh 1.5% of the hull each; with impulse joints rapier's solver
    /// cannot carry the hull's weight through them to the ground at any iteration count we
    /// can afford (the legs splay until the hull touches down), while Box2D needs its 180
    /// velocity iterations for the same. The first tick keeps impulse joints so that the legs
    /// snap into place from Gymnasium's start pose, with the reaction on the hull that
    /// Gymnasium's first observation shows.
    fn articulate(&mut self) {
        let Some(snap) = self.snap_joints.take() else {
            return;
        };
        let hull = &self.world.bodies[self.hull];
        let (v, w) = (hull.linvel(), hull.angvel());
        let mut handle = None;
        for (n, i) in [-1.0f32, 1.0].into_iter().enumerate() {
            self.world.remove_impulse_joint(snap[n]);
            handle = self
                .world
                .insert_multibody_joint(self.hull, self.legs[n], leg_joint(i));
        }
        // A new multibody starts at rest; carry the hull's velocity over to the root's three
        // degrees of freedom.
        let handle = handle.expect("hull and legs form a tree");
        self.multibody = Some(handle);
        if let Some((mb, _)) = self.world.multibody_joints.get_mut(handle) {
            // rapier 0.36 sets a new free root's pose but not its angle coordinate, which the
            // next integration turns back into the pose (the hull snapped to angle ~0); set the
            // coordinate to the hull's angle.
            let angle = self.world.bodies[self.hull].rotation().angle();
            mb.forward_kinematics(&self.world.bodies, true);
            let mut disp = vec![0.0; mb.ndofs()];
            disp[2] = angle - mb.root().joint().coords()[2];
            // The same holds for the legs' joint angles.
            for link in mb.links().skip(1) {
                let leg = &self.world.bodies[link.rigid_body_handle()];
                let rel = leg.rotation().angle() - angle;
                let rel = wrap_angle(rel);
                disp[link.assembly_id()] = rel - link.joint().coords()[2];
            }
            mb.apply_displacements(&disp);
            mb.forward_kinematics(&self.world.bodies, false);
            mb.update_rigid_bodies(&mut self.world.bodies, false);
            let mut gv = mb.generalized_velocity_mut();
            gv[0] = v.x;
            gv[1] = v.y;
            gv[2] = w;
            // The snap leaves the legs spinning from the position correction; in Box2D the
            // legs come out of it nearly at rest relative to the hull.
            gv[3] = 0.0;
            gv[4] = 0.0;
        }
    }
}

fn rotate(v: Vector, angle: f32) -> Vector {
    let (s, c) = (libm::sinf(angle), libm::cosf(angle));
    Vector::new(c * v.x - s * v.y, s * v.x + c * v.y)
}

/// The velocity of a point at offset `r` from a centre moving at `v` and turning at `w`.
fn point_velocity(v: Vector, w: f32, r: Vector) -> Vector {
    Vector::new(v.x - w * r.y, v.y + w * r.x)
}

/// The lander in free flight, as one rigid body: hull and legs with the legs resting on
/// their limits, which is what the motors hold them to whenever nothing touches the ground
/// (the inertial torques of flight are two orders of magnitude below the motors' cap). It is
/// integrated exactly as Box2D integrates each body: impulses, then forces and gravity into
/// the velocity, then the velocity into the pose. Handing the rigid system to rapier's
/// solver every tick would cost a dozen microseconds for nothing; rapier takes over again
/// (`restore`) before anything can touch the ground.
#[derive(Clone, Debug)]
struct FreeFlight {
    /// Hull, left leg, right leg: masses and inertias about their own centres.
    masses: [f32; 3],
    own_inertia: [f32; 3],
    mass: f32,
    inertia: f32,
    /// The system's centre of mass (world) and its velocity.
    com: Vector,
    vel: Vector,
    omega: f32,
    /// The hull's angle, unwrapped.
    angle: f32,
    /// In the hull's frame, relative to its origin: the system's centre of mass, the hull's
    /// centre of mass, and each leg's origin and angle.
    com_in_hull: Vector,
    hull_com_in_hull: Vector,
    legs_in_hull: [(Vector, f32); 2],
}

impl FreeFlight {
    /// Takes the lander over from rapier.
    fn capture(p: &Physics) -> Self {
        let w = &p.world;
        let hull = &w.bodies[p.hull];
        let angle = hull.rotation().angle();
        let origin = hull.translation();
        let legs_in_hull = p.legs.map(|h| {
            let leg = &w.bodies[h];
            let rel = leg.rotation().angle() - angle;
            let rel = wrap_angle(rel);
            (rotate(leg.translation() - origin, -angle), rel)
        });
        let bodies = [p.hull, p.legs[0], p.legs[1]].map(|h| &w.bodies[h]);
        let mass: f32 = bodies.iter().map(|b| b.mass()).sum();
        let com = bodies
            .iter()
            .fold(Vector::ZERO, |acc, b| acc + b.center_of_mass() * b.mass())
            / mass;
        let vel = bodies
            .iter()
            .fold(Vector::ZERO, |acc, b| acc + b.linvel() * b.mass())
            / mass;
        let mut inertia = 0.0;
        let mut momentum = 0.0;
        for b in bodies {
            let own = 1.0 / b.mass_properties().effective_world_inv_inertia;
            let r = b.center_of_mass() - com;
            inertia += own + b.mass() * r.length_squared();
            momentum += own * b.angvel() + b.mass() * r.perp_dot(b.linvel() - vel);
        }
        let own_inertia = bodies.map(|b| 1.0 / b.mass_properties().effective_world_inv_inertia);
        FreeFlight {
            masses: bodies.map(|b| b.mass()),
            own_inertia,
            mass,
            inertia,
            com,
            vel,
            omega: momentum / inertia,
            angle,
            com_in_hull: rotate(com - origin, -angle),
            hull_com_in_hull: hull.local_center_of_mass(),
            legs_in_hull,
        }
    }

    fn hull_origin(&self) -> Vector {
        self.com - rotate(self.com_in_hull, self.angle)
    }

    fn hull_com_velocity(&self) -> Vector {
        let r = rotate(self.hull_com_in_hull - self.com_in_hull, self.angle);
        point_velocity(self.vel, self.omega, r)
    }

    fn advance(&mut self, impulses: &[(Vector, Vector)], force: Vector, torque: f32) {
        let dt = 1.0 / FPS as f32;
        for &(j, at) in impulses {
            self.vel += j / self.mass;
            self.omega += (at - self.com).perp_dot(j) / self.inertia;
        }
        // Wind acts at the hull's centre of mass, turbulence as a torque.
        let r = rotate(self.hull_com_in_hull - self.com_in_hull, self.angle);
        self.vel += (force / self.mass + Vector::new(0.0, -10.0)) * dt;
        self.omega += (r.perp_dot(force) + torque) / self.inertia * dt;
        self.com += self.vel * dt;
        self.angle += self.omega * dt;
        self.settle_legs(dt);
    }

    /// Just after reset the legs are still folding onto their limits, driven by the motors at
    /// 0.3 rad/s. They fold symmetrically, so they exert no net torque on the hull; what moves
    /// is the system's mass distribution: the centre of mass stays put (the hull shifts
    /// against the legs) and the angular momentum is kept.
    fn settle_legs(&mut self, dt: f32) {
        let mut moved = false;
        for (n, (i, limit)) in [(-1.0f32, 0.4f32), (1.0, -0.4)].into_iter().enumerate() {
            let (at, rel) = self.legs_in_hull[n];
            // The motor turns the leg at 0.3 rad/s toward its limit and stops there.
            let target = if i < 0.0 && rel > limit {
                (rel - 0.3 * dt).max(limit)
            } else if i > 0.0 && rel < limit {
                (rel + 0.3 * dt).min(limit)
            } else {
                rel
            };
            if target == rel {
                continue;
            }
            // The leg turns about its pin at the hull's origin.
            self.legs_in_hull[n] = (rotate(at, target - rel), target);
            moved = true;
        }
        if !moved {
            return;
        }
        let momentum = self.inertia * self.omega;
        let local = [
            self.hull_com_in_hull,
            self.legs_in_hull[0].0,
            self.legs_in_hull[1].0,
        ];
        let com_local = local
            .iter()
            .zip(self.masses)
            .fold(Vector::ZERO, |acc, (r, m)| acc + *r * m)
            / self.mass;
        self.inertia = local
            .iter()
            .zip(self.masses)
            .zip(self.own_inertia)
            .map(|((r, m), own)| own + m * (*r - com_local).length_squared())
            .sum();
        self.omega = momentum / self.inertia;
        // The system's centre of mass stays where it was; the hull's origin moves instead.
        self.com_in_hull = com_local;
    }

    fn poses(&self) -> (Pose2, [Pose2; 2]) {
        let o = self.hull_origin();
        let leg = |n: usize| {
            let (at, rel) = self.legs_in_hull[n];
            let p = o + rotate(at, self.angle);
            Pose2 {
                x: p.x,
                y: p.y,
                angle: self.angle + rel,
            }
        };
        (
            Pose2 {
                x: o.x,
                y: o.y,
                angle: self.angle,
            },
            [leg(0), leg(1)],
        )
    }

    /// Hands the lander back to rapier at this pose and velocity.
    fn restore(&self, p: &mut Physics) {
        let (hull_pose, legs) = self.poses();
        let set = |b: &mut RigidBody, pose: Pose2, com: Vector| {
            b.set_translation(Vector::new(pose.x, pose.y), true);
            b.set_rotation(Rotation::new(pose.angle), true);
            b.set_linvel(point_velocity(self.vel, self.omega, com - self.com), true);
            b.set_angvel(self.omega, true);
        };
        let hull_com = self.hull_origin() + rotate(self.hull_com_in_hull, self.angle);
        set(&mut p.world.bodies[p.hull], hull_pose, hull_com);
        for (n, pose) in legs.into_iter().enumerate() {
            set(
                &mut p.world.bodies[p.legs[n]],
                pose,
                Vector::new(pose.x, pose.y),
            );
        }
    }
}

/// Whether two colliders are within Box2D's touching distance.
fn touching(world: &PhysicsWorld, a: ColliderHandle, b: ColliderHandle) -> bool {
    world
        .narrow_phase
        .contact_pair(a, b)
        .and_then(|pair| pair.find_deepest_contact())
        .is_some_and(|(_, c)| c.dist <= TOUCH_DISTANCE)
}

fn pose_of(body: &RigidBody) -> Pose2 {
    let t = body.translation();
    Pose2 {
        x: t.x,
        y: t.y,
        angle: body.rotation().angle(),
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
        if let Some(outcome) = self.outcome {
            return Step {
                obs: self.obs.to_vec(),
                reward: Reward::default(),
                outcome: Some(outcome),
            };
        }
        let reward = self.tick(action);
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
