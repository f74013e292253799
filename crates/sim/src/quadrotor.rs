//! Quadrotor perching: the paper's pretraining simulator, a point mass driven by velocity
//! commands that execute exactly.
//!
//! Contract: 15 ticks per second; each of the 18 actions is a movement in the drone's own
//! frame (left, right, forward, back, descend, hover) at 0.75 m/s combined with a yaw command
//! (clockwise, counter-clockwise, none) at 0.75 rad/s. The drone starts 2 m up with a random
//! yaw; the pad is drawn uniformly in [-1, 1]^2 m and is visible to the copilot (its offset in
//! the drone's frame is in the observation). The goal the copilot cannot see is which of four
//! objects around the room the camera must face on landing. The episode ends when the drone
//! descends to 0.5 m (landed), leaves the room, or after 30 s.

use serde::{Deserialize, Serialize};

use super::action::{ActionDim, ActionSpace};
use super::rng::SimRng;
use super::{Env, Outcome, Reward, SceneKind, SceneSpec, SceneView, Step, wrap_angle};

pub const FPS: u32 = 15;
pub const SPEED: f32 = 0.75;
pub const YAW_RATE: f32 = 0.75;
pub const START_Z: f32 = 2.0;
pub const LAND_Z: f32 = 0.5;
pub const BOUND_XY: f32 = 2.0;
pub const BOUND_Z: f32 = 2.5;
pub const PAD_RADIUS: f32 = 0.3;
/// 0.75 / 15 is not exact in f32: thirty descents from 2 m end a hair above 0.5 m.
const HEIGHT_EPSILON: f32 = 1e-4;

/// The four objects the camera may be asked to face, on the room's walls.
pub const OBJECTS: [(&str, [f32; 2]); 4] = [
    ("red chair", [2.5, 0.0]),
    ("gray chair", [0.0, 2.5]),
    ("white boards", [-2.5, 0.0]),
    ("door", [0.0, -2.5]),
];

static DIMS: [ActionDim; 2] = [
    ActionDim {
        name: "move",
        values: &["left", "right", "forward", "back", "descend", "hover"],
    },
    ActionDim {
        name: "yaw",
        values: &["cw", "ccw", "none"],
    },
];

macro_rules! quad_components {
    ($($m:literal),*) => {
        &[$(&[$m, 0], &[$m, 1], &[$m, 2]),*]
    };
}

/// `move = a / 3`, `yaw = a % 3`; the no-op (hover, no yaw) is action 17.
pub static QUAD_ACTIONS: ActionSpace = ActionSpace {
    dims: &DIMS,
    components: quad_components!(0, 1, 2, 3, 4, 5),
};

pub const NOOP: usize = 17;

/// Ten observations, the bearing to the target object (cos, sin) as the goal.
pub static SPEC: SceneSpec = SceneSpec {
    kind: SceneKind::Quadrotor,
    obs_dim: 10,
    goal_dim: 2,
    actions: &QUAD_ACTIONS,
    noop: NOOP,
    fps: FPS,
    max_steps: 30 * FPS,
    obs_bounds: &OBS_BOUNDS,
};

/// The room (one tick past its walls ends the episode), the commanded speeds, the wrapped
/// yaw, and the pad's offset, at most the room's diagonal plus the pad's range.
static OBS_BOUNDS: [[f32; 2]; 10] = {
    const PI: f32 = core::f32::consts::PI;
    const XY: f32 = BOUND_XY + 0.5;
    [
        [-XY, XY],
        [-XY, XY],
        [0.0, BOUND_Z + 0.5],
        [-1.0, 1.0],
        [-1.0, 1.0],
        [-1.0, 1.0],
        [-PI, PI],
        [-1.0, 1.0],
        [-2.0 * XY, 2.0 * XY],
        [-2.0 * XY, 2.0 * XY],
    ]
};

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QuadrotorConfig {
    /// Facing tolerance on landing, radians either side of the target's bearing.
    pub yaw_tolerance: f32,
    pub max_steps: u32,
}

impl QuadrotorConfig {
    /// Refuses settings the scene cannot run with, naming the field.
    pub fn check(&self) -> Result<(), crate::error::OutOfRange> {
        use crate::error::OutOfRange;
        if !self.yaw_tolerance.is_finite()
            || !(0.0..=core::f32::consts::PI).contains(&self.yaw_tolerance)
        {
            return Err(OutOfRange::new(
                "yaw_tolerance",
                "in [0, pi]",
                self.yaw_tolerance,
            ));
        }
        if !(1..=1_000_000).contains(&self.max_steps) {
            return Err(OutOfRange::new(
                "max_steps",
                "in 1..=1000000",
                self.max_steps,
            ));
        }
        Ok(())
    }
}

impl Default for QuadrotorConfig {
    fn default() -> Self {
        QuadrotorConfig {
            yaw_tolerance: 0.35,
            max_steps: SPEC.max_steps,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct QuadrotorView {
    pub pos: [f32; 3],
    pub yaw: f32,
    pub pad: [f32; 2],
    pub target: usize,
    pub outcome: Option<Outcome>,
    pub steps: u32,
    pub max_steps: u32,
}

pub struct Quadrotor {
    cfg: QuadrotorConfig,
    pos: [f32; 3],
    vel: [f32; 3],
    yaw: f32,
    yaw_rate: f32,
    pad: [f32; 2],
    target: usize,
    steps: u32,
    prev_dist: f32,
    /// |yaw - target bearing| after the last tick, for the goal shaping.
    prev_yaw_err: f32,
    outcome: Option<Outcome>,
}

impl Quadrotor {
    pub fn new(cfg: QuadrotorConfig) -> Self {
        let mut q = Quadrotor {
            cfg,
            pos: [0.0; 3],
            vel: [0.0; 3],
            yaw: 0.0,
            yaw_rate: 0.0,
            pad: [0.0; 2],
            target: 0,
            steps: 0,
            prev_dist: 0.0,
            prev_yaw_err: 0.0,
            outcome: None,
        };
        q.reset(0);
        q
    }

    pub fn target(&self) -> usize {
        self.target
    }

    fn dist_to_pad(&self) -> f32 {
        let dx = self.pad[0] - self.pos[0];
        let dy = self.pad[1] - self.pos[1];
        let dz = LAND_Z - self.pos[2];
        libm::sqrtf(dx * dx + dy * dy + dz * dz)
    }

    /// Bearing (world frame) from the drone to the target object.
    fn yaw_error(&self) -> f32 {
        wrap_angle(self.yaw - self.target_bearing()).abs()
    }

    fn target_bearing(&self) -> f32 {
        let o = OBJECTS[self.target].1;
        libm::atan2f(o[1] - self.pos[1], o[0] - self.pos[0])
    }

    fn obs_array(&self) -> [f32; 10] {
        let dx = self.pad[0] - self.pos[0];
        let dy = self.pad[1] - self.pos[1];
        let (s, c) = (libm::sinf(self.yaw), libm::cosf(self.yaw));
        [
            self.pos[0],
            self.pos[1],
            self.pos[2],
            self.vel[0],
            self.vel[1],
            self.vel[2],
            self.yaw,
            self.yaw_rate,
            c * dx + s * dy,
            -s * dx + c * dy,
        ]
    }
}

impl Env for Quadrotor {
    fn spec(&self) -> &'static SceneSpec {
        &SPEC
    }

    fn reset(&mut self, seed: u64) -> Vec<f32> {
        let mut rng = SimRng::new(seed);
        self.pos = [0.0, 0.0, START_Z];
        self.vel = [0.0; 3];
        self.yaw = rng.uniform(-core::f32::consts::PI, core::f32::consts::PI);
        self.yaw_rate = 0.0;
        self.pad = [rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)];
        self.target = rng.int_inclusive(0, OBJECTS.len() as i64 - 1) as usize;
        self.steps = 0;
        self.outcome = None;
        self.prev_dist = self.dist_to_pad();
        self.prev_yaw_err = self.yaw_error();
        self.observe()
    }

    fn step(&mut self, action: usize) -> Step {
        if let Some(outcome) = self.outcome {
            return Step {
                obs: self.observe(),
                reward: Reward::default(),
                outcome: Some(outcome),
            };
        }
        let action = if action < QUAD_ACTIONS.len() {
            action
        } else {
            NOOP
        };
        let c = QUAD_ACTIONS.components(action);
        // Body-frame velocity command: x forward, y left.
        let (fwd, left, down) = match c[0] {
            0 => (0.0, SPEED, 0.0),
            1 => (0.0, -SPEED, 0.0),
            2 => (SPEED, 0.0, 0.0),
            3 => (-SPEED, 0.0, 0.0),
            4 => (0.0, 0.0, SPEED),
            _ => (0.0, 0.0, 0.0),
        };
        self.yaw_rate = match c[1] {
            0 => -YAW_RATE,
            1 => YAW_RATE,
            _ => 0.0,
        };
        let (s, co) = (libm::sinf(self.yaw), libm::cosf(self.yaw));
        self.vel = [co * fwd - s * left, s * fwd + co * left, -down];
        let dt = 1.0 / FPS as f32;
        for k in 0..3 {
            self.pos[k] += self.vel[k] * dt;
        }
        self.yaw = wrap_angle(self.yaw + self.yaw_rate * dt);
        self.steps += 1;

        let dist = self.dist_to_pad();
        let yaw_err = self.yaw_error();
        let mut reward = Reward {
            general: 10.0 * (self.prev_dist - dist),
            feedback: 0.0,
            // Progress toward facing the target, known only to whoever knows the target.
            goal_shaping: 10.0 * (self.prev_yaw_err - yaw_err),
        };
        self.prev_dist = dist;
        self.prev_yaw_err = yaw_err;

        let out = self.pos[0].abs() >= BOUND_XY
            || self.pos[1].abs() >= BOUND_XY
            || self.pos[2] >= BOUND_Z;
        let outcome = if out {
            Some(Outcome::OutOfBounds)
        } else if self.pos[2] <= LAND_Z + HEIGHT_EPSILON {
            let dx = self.pad[0] - self.pos[0];
            let dy = self.pad[1] - self.pos[1];
            if dx * dx + dy * dy > PAD_RADIUS * PAD_RADIUS {
                Some(Outcome::Crash)
            } else if yaw_err <= self.cfg.yaw_tolerance {
                Some(Outcome::Success)
            } else {
                Some(Outcome::LandedOffTarget)
            }
        } else if self.steps >= self.cfg.max_steps {
            Some(Outcome::Timeout)
        } else {
            None
        };
        reward.feedback = match outcome {
            Some(Outcome::Success) => 100.0,
            Some(Outcome::Crash | Outcome::OutOfBounds) => -100.0,
            _ => 0.0,
        };
        self.outcome = outcome;
        Step {
            obs: self.observe(),
            reward,
            outcome,
        }
    }

    fn observe(&self) -> Vec<f32> {
        self.obs_array().to_vec()
    }

    fn goal(&self) -> Vec<f32> {
        let b = self.target_bearing();
        vec![libm::cosf(b), libm::sinf(b)]
    }

    fn steps(&self) -> u32 {
        self.steps
    }

    fn outcome(&self) -> Option<Outcome> {
        self.outcome
    }

    fn view(&self) -> SceneView {
        SceneView::Quadrotor(QuadrotorView {
            pos: self.pos,
            yaw: self.yaw,
            pad: self.pad,
            target: self.target,
            outcome: self.outcome,
            steps: self.steps,
            max_steps: self.cfg.max_steps,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descending_from_start_height_lands_after_exactly_thirty_ticks_despite_rounding() {
        let mut q = Quadrotor::new(QuadrotorConfig::default());
        q.reset(3);
        q.pad = [0.0, 0.0];
        let descend_no_yaw = QUAD_ACTIONS.find(&[4, 2]).unwrap();
        let mut last = None;
        for _ in 0..100 {
            let s = q.step(descend_no_yaw);
            if s.outcome.is_some() {
                last = s.outcome;
                break;
            }
        }
        assert!(matches!(
            last,
            Some(Outcome::Success | Outcome::LandedOffTarget)
        ));
        // 1.5 m at 0.75 m/s and 15 Hz is 30 ticks.
        assert_eq!(q.steps(), 30);
    }

    #[test]
    fn flying_forward_forever_leaves_the_room() {
        let mut q = Quadrotor::new(QuadrotorConfig::default());
        q.reset(5);
        let forward = QUAD_ACTIONS.find(&[2, 2]).unwrap();
        let mut outcome = None;
        for _ in 0..200 {
            outcome = q.step(forward).outcome;
            if outcome.is_some() {
                break;
            }
        }
        assert_eq!(outcome, Some(Outcome::OutOfBounds));
    }

    #[test]
    fn pad_offset_is_in_the_drones_frame() {
        let mut q = Quadrotor::new(QuadrotorConfig::default());
        q.reset(1);
        q.pos = [0.0, 0.0, 2.0];
        q.pad = [1.0, 0.0];
        q.yaw = core::f32::consts::FRAC_PI_2;
        let o = q.obs_array();
        // Facing +y, a pad at +x is to the right: forward 0, left -1.
        assert!(o[8].abs() < 1e-6 && (o[9] + 1.0).abs() < 1e-6, "{o:?}");
    }
}
