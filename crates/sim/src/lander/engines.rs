//! The lander's engines and wind: what pushes the hull on a tick, from the action, the
//! engines' per-tick dispersion (two draws every tick, whatever the action, as in Gymnasium)
//! and the optional wind, at Gymnasium's application points.

use rapier2d::prelude::*;

use super::{
    Lander, MAIN_ENGINE_POWER, SCALE, SIDE_ENGINE_AWAY, SIDE_ENGINE_HEIGHT, SIDE_ENGINE_POWER,
};
use crate::Env;

/// Everything pushing the lander this tick, collected first and applied to whichever model
/// carries it (rapier, or the rigid free flight).
pub(super) struct Push {
    impulses: [(Vector, Vector); 2],
    n: usize,
    pub wind_force: Vector,
    pub wind_torque: f32,
    /// Engine powers fired (0 when off; the preset's power when on), for the fuel cost.
    pub main_power: f32,
    pub side_power: f32,
}

impl Push {
    /// The engine impulses and the points they act at.
    pub fn impulses(&self) -> &[(Vector, Vector)] {
        &self.impulses[..self.n]
    }
}

/// An engine command as Gymnasium's continuous lander takes it: main and lateral throttle,
/// each clipped to [-1, 1]. The main engine fires above 0, at half to full power as the
/// throttle goes from 0 to 1; a side engine fires beyond +-0.5, at half to full power as
/// the throttle's size goes from 0.5 to 1. A discrete action is a corner of that square
/// (main 0 or 1, lateral -1, 0 or 1), which fires its engines at full power, so the
/// discrete lander is the continuous one at its corners, bit for bit.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Throttle {
    pub main: f32,
    pub lateral: f32,
}

impl Throttle {
    /// The corner a discrete action stands for.
    pub fn of_components(components: &[u8]) -> Throttle {
        Throttle {
            main: f32::from(components[1]),
            lateral: f32::from(components[0]) - 1.0,
        }
    }

    /// The share of its power each engine fires at (0 when off), and the side engine's
    /// direction (-1 left, +1 right).
    fn shares(self) -> (f32, i8, f32) {
        let main = self.main.clamp(-1.0, 1.0);
        let lateral = self.lateral.clamp(-1.0, 1.0);
        let main_share = if main > 0.0 { (main + 1.0) * 0.5 } else { 0.0 };
        let (dir, side_share) = if lateral.abs() > 0.5 {
            (if lateral > 0.0 { 1 } else { -1 }, lateral.abs())
        } else {
            (0, 0.0)
        };
        (main_share, dir, side_share)
    }
}

impl Lander {
    /// The corner of a discrete action (the no-op for an index outside the space).
    pub(super) fn throttle_of(&self, action: usize) -> Throttle {
        let space = self.action_space();
        let a = if action < space.len() {
            action
        } else {
            self.noop_action()
        };
        Throttle::of_components(space.components(a))
    }

    pub(super) fn engines(&mut self, throttle: Throttle) -> Push {
        let (main_share, side_dir, side_share) = throttle.shares();
        let main_on = main_share > 0.0;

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

        let (main_power, side_power) = self.cfg.preset.engine_powers();
        let mut m_power = 0.0;
        if main_on {
            m_power = main_power * main_share;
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
            s_power = side_power * side_share;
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
        self.last_main = m_power;
        self.last_side = side_dir;
        Push {
            impulses: pushes,
            n: n_pushes,
            wind_force,
            wind_torque,
            main_power: m_power,
            side_power: s_power,
        }
    }
}
