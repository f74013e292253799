//! Hand-written controllers that know the goal. They are not the paper's optimal pilot (a
//! trained DQN); they exist so the simulator can be exercised and sanity-checked without any
//! learning: a competent controller should land most episodes.

use sa_sim::ActionSpace;
use sa_sim::lander::{GYM_ACTIONS, PAPER_ACTIONS};
use sa_sim::quadrotor::{FPS as QUAD_FPS, QUAD_ACTIONS, YAW_RATE};

/// A proportional-derivative lander controller aiming for the pad.
#[derive(Clone, Copy, Debug, Default)]
pub struct HeuristicLander;

impl HeuristicLander {
    /// `obs` is the lander's 8 values, `pad_x` the normalised pad centre (the goal).
    /// Returns the action in `space` (the paper's six or Gymnasium's four).
    pub fn act(&self, obs: &[f32], pad_x: f32, space: &ActionSpace) -> usize {
        let (x, y, vx, vy, angle, omega) = (obs[0], obs[1], obs[2], obs[3], obs[4], obs[5]);
        let dx = pad_x - x;
        let legs_down = obs[6] > 0.5 || obs[7] > 0.5;
        // Lean toward the pad (a negative angle pushes right), braking against drift.
        let lean = (-0.5 * dx + 1.0 * vx).clamp(-0.4, 0.4);
        let mut turn = (lean - angle) * 0.5 - omega * 1.0;
        // Descend while far, hover lower as we close in; brake the fall.
        let height_goal = 0.5 * dx.abs();
        let mut lift = (height_goal - y) * 0.5 - vy * 0.5;
        if legs_down {
            turn = 0.0;
            lift = -vy * 0.5;
        }
        let steer = if turn > 0.05 {
            0 // left engine side: counter-clockwise torque
        } else if turn < -0.05 {
            2
        } else {
            1
        };
        let main = u8::from(lift > 0.05);
        if let Some(a) = space.find(&[steer, main]) {
            return a;
        }
        // Gymnasium's four actions fire one engine at a time: the more urgent one.
        let only_main = space.find(&[1, main]).unwrap_or(0);
        let only_steer = space.find(&[steer, 0]).unwrap_or(0);
        if main == 1 && lift >= turn.abs() {
            only_main
        } else {
            only_steer
        }
    }

    pub fn paper_space() -> &'static ActionSpace {
        &PAPER_ACTIONS
    }

    pub fn gym_space() -> &'static ActionSpace {
        &GYM_ACTIONS
    }
}

/// Flies over the pad, turns to face the target, then descends.
#[derive(Clone, Copy, Debug, Default)]
pub struct HeuristicQuadrotor;

impl HeuristicQuadrotor {
    /// `obs` is the quadrotor's 10 values, `goal` the `[cos, sin]` of the target's bearing.
    pub fn act(&self, obs: &[f32], goal: &[f32]) -> usize {
        let yaw = obs[6];
        let (fwd, left) = (obs[8], obs[9]);
        let bearing = libm::atan2f(goal[1], goal[0]);
        let err = sa_sim::wrap_angle(bearing - yaw);
        let yaw_step = YAW_RATE / QUAD_FPS as f32;
        let yaw_cmd = if err > yaw_step / 2.0 {
            1
        } else if err < -yaw_step / 2.0 {
            0
        } else {
            2
        };
        let step = 0.75 / QUAD_FPS as f32;
        let mv = if fwd.abs() > step && fwd.abs() >= left.abs() {
            if fwd > 0.0 { 2 } else { 3 }
        } else if left.abs() > step {
            if left > 0.0 { 0 } else { 1 }
        } else if yaw_cmd == 2 {
            4
        } else {
            5
        };
        QUAD_ACTIONS
            .find(&[mv, yaw_cmd])
            .unwrap_or(sa_sim::quadrotor::NOOP)
    }
}

impl super::Pilot for HeuristicLander {
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize {
        HeuristicLander::act(self, obs, goal[0], space)
    }
    fn name(&self) -> String {
        "heuristic".into()
    }
}

impl super::Pilot for HeuristicQuadrotor {
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &[f32], goal: &[f32], _space: &ActionSpace) -> usize {
        HeuristicQuadrotor::act(self, obs, goal)
    }
    fn name(&self) -> String {
        "heuristic".into()
    }
}

/// The quadrotor's goal-signalling pilot: hovers and only yaws toward the target, so its
/// actions carry the goal and nothing else; flying to the pad is left to the copilot.
#[derive(Clone, Copy, Debug, Default)]
pub struct GoalSignalQuadrotor;

impl super::Pilot for GoalSignalQuadrotor {
    fn reset(&mut self, _seed: u64) {}
    fn act(&mut self, obs: &[f32], goal: &[f32], space: &ActionSpace) -> usize {
        let full = HeuristicQuadrotor.act(obs, goal);
        let yaw = space.components(full)[1];
        // Move component 5 is hover.
        space.find(&[5, yaw]).unwrap_or(sa_sim::quadrotor::NOOP)
    }
    fn name(&self) -> String {
        "goal-signal".into()
    }
}
