//! The task on the lander's physics: the observation (Gymnasium's normalisation), the
//! reward split into general shaping, fuel and terminal feedback (with the goal's distance
//! shaping apart), and the outcome (the paper's landing rule, the authors' or Gymnasium's).
//!
//! Under the authors' rules (their preset on the paper's task): height divided by W/2; no
//! leg-contact term in the general shaping (it moves to the shaping only the optimal pilot
//! trains on, beside the pad's distance); the episode ends asleep or at the time limit and
//! succeeds with the hull between the flags; every terminal tick's reward is replaced by
//! the terminal value (+100, -100 or 0).

use super::engines::Push;
use super::physics::Contacts;
use super::*;

impl Lander {
    /// The goal's shaping potential at observation `s` for a pad centred at `pad` (the goal
    /// slot's normalised x): minus 100 times the distance to the pad, plus, under the
    /// authors' rules, the leg-contact term the general shaping leaves out.
    pub(super) fn goal_potential_at(&self, s: &[f32], pad: f32) -> f32 {
        // `s[0] - 0.0` is `s[0]` bit for bit, so Gymnasium's task keeps its figures.
        let pad_dx = s[0] - pad;
        let distance = -100.0 * libm::sqrtf(pad_dx * pad_dx + s[1] * s[1]);
        if self.cfg.authors_rules() {
            distance + (10.0 * s[6] + 10.0 * s[7])
        } else {
            distance
        }
    }

    pub(super) fn score(&mut self, contacts: Contacts, push: &Push) -> Reward {
        let (hull_contact, leg_contact) = (contacts.hull, contacts.legs);
        let (m_power, s_power) = (push.main_power, push.side_power);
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
        let authors = self.cfg.authors_rules();
        let height_scale = if authors { W / 2.0 } else { H / 2.0 };
        self.obs = [
            (pos.x - W / 2.0) / (W / 2.0),
            (pos.y - (HELIPAD_Y + LEG_DOWN / SCALE)) / height_scale,
            vel.x * (W / 2.0) / FPS as f32,
            vel.y * (H / 2.0) / FPS as f32,
            self.angle,
            20.0 * omega / FPS as f32,
            if leg_contact[0] { 1.0 } else { 0.0 },
            if leg_contact[1] { 1.0 } else { 0.0 },
        ];
        let s = &self.obs;
        // Summed in this order so the paper's trajectories stay bit for bit what they were.
        let motion = -100.0 * libm::sqrtf(s[2] * s[2] + s[3] * s[3]) - 100.0 * s[4].abs();
        let shaping = if authors {
            motion
        } else {
            motion + 10.0 * s[6] + 10.0 * s[7]
        };
        let pad = match self.cfg.task {
            LanderTask::Gym => 0.0,
            // The paper's pad moves; distance shaping is measured to it.
            LanderTask::Paper => self.pad_center_norm,
        };
        let goal_shaping = self.goal_potential_at(s, pad);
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
        let on_ground = leg_contact[0] || leg_contact[1];
        if between_flags && on_ground {
            self.ground_streak += 1;
            self.ground_both_legs |= leg_contact[0] && leg_contact[1];
        } else {
            self.ground_streak = 0;
            self.ground_both_legs = false;
        }
        let human = self.cfg.task == LanderTask::Paper && self.cfg.landing == LandingRule::Human;
        let landed = if human {
            self.ground_streak >= LEGS_DOWN_TICKS && self.ground_both_legs
        } else {
            asleep
                || (self.cfg.task == LanderTask::Paper
                    && !authors
                    && self.legs_down_streak >= LEGS_DOWN_TICKS)
        };
        let out_of_time = self.steps >= self.cfg.max_steps;

        let outcome = if hull_contact && !forgiven {
            Some(Outcome::Crash)
        } else if s[0].abs() >= 1.0 {
            Some(Outcome::OutOfBounds)
        } else if landed || (authors && out_of_time && between_flags) {
            // The authors' bots succeed by ending between the flags, asleep or not.
            Some(if between_flags {
                Outcome::Success
            } else {
                Outcome::LandedOffTarget
            })
        } else if out_of_time {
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
            (Some(Outcome::Timeout), _) if authors => Some(0.0),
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
