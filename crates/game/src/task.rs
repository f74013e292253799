//! What the pilot is asked to do and, at the end, why the episode ended: the words the page
//! shows over the game. Pure, so the texts are tested natively.
//!
//! Contract: the task names the private goal only where the pilot is meant to know it (the
//! quadrotor's target object, which the paper's participants were told); nothing here is fed
//! to the copilot, which sees observations only.

use sa_sim::quadrotor::OBJECTS;
use sa_sim::{Outcome, SceneView, wrap_angle};

/// The instruction for the episode.
pub fn task_text(view: &SceneView) -> String {
    match view {
        SceneView::Lander(_) => "Land between the flags.".into(),
        SceneView::Quadrotor(v) => format!("Land on the pad facing the {}.", OBJECTS[v.target].0),
    }
}

/// The quadrotor's instruments, as the paper's drone feed showed them over its camera:
/// altitude above the floor and compass heading (0 degrees faces the room's +y wall, counted
/// clockwise). None for the lander, whose whole world is in view.
pub fn instruments_text(view: &SceneView) -> Option<String> {
    match view {
        SceneView::Lander(_) => None,
        SceneView::Quadrotor(v) => {
            let heading = (90.0 - v.yaw.to_degrees()).rem_euclid(360.0).round() as u32 % 360;
            Some(format!(
                "altitude {:.2} m · heading {heading:03}°",
                v.pos[2]
            ))
        }
    }
}

/// The index of the quadrotor's object the drone faces most nearly.
pub fn faced_object(pos: [f32; 3], yaw: f32) -> usize {
    let off = |k: usize| {
        let o = OBJECTS[k].1;
        let bearing = libm::atan2f(o[1] - pos[1], o[0] - pos[0]);
        wrap_angle(yaw - bearing).abs()
    };
    (0..OBJECTS.len())
        .min_by(|&a, &b| off(a).total_cmp(&off(b)))
        .expect("four objects")
}

/// Why the episode ended, once it has.
pub fn outcome_text(view: &SceneView) -> Option<String> {
    Some(match view {
        SceneView::Lander(v) => match v.outcome? {
            Outcome::Success => "Landed between the flags.".into(),
            // Also when it then sits upright between the flags: the hull touched first.
            Outcome::Crash => "Crashed: the hull touched the ground (only the legs may).".into(),
            Outcome::OutOfBounds => "Flew off the screen.".into(),
            Outcome::LandedOffTarget => "Landed, but not between the flags.".into(),
            Outcome::Timeout => "Out of time.".into(),
        },
        SceneView::Quadrotor(v) => {
            let target = OBJECTS[v.target].0;
            match v.outcome? {
                Outcome::Success => format!("Landed on the pad facing the {target}."),
                Outcome::Crash => "Landed off the pad.".into(),
                Outcome::LandedOffTarget => format!(
                    "Landed on the pad, but facing the {} instead of the {target}.",
                    OBJECTS[faced_object(v.pos, v.yaw)].0
                ),
                Outcome::OutOfBounds => "Flew out of the room.".into(),
                Outcome::Timeout => "Out of time.".into(),
            }
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::{Env, Quadrotor, QuadrotorConfig};

    /// "Crashed." showed while the lander sat upright between the flags (its hull had
    /// touched), with no word of why.
    #[test]
    fn a_crash_says_why() {
        let mut lander = sa_sim::Lander::new(sa_sim::LanderConfig::default());
        lander.reset(0);
        let SceneView::Lander(mut v) = lander.view() else {
            unreachable!("a lander's view")
        };
        v.outcome = Some(Outcome::Crash);
        let t = outcome_text(&SceneView::Lander(v)).unwrap();
        assert!(t.contains("hull touched the ground"), "{t}");
    }

    #[test]
    fn the_quadrotor_shows_altitude_and_heading_and_the_lander_shows_none() {
        let mut env = Quadrotor::new(QuadrotorConfig::default());
        env.reset(3);
        let SceneView::Quadrotor(mut v) = env.view() else {
            unreachable!("a quadrotor's view")
        };
        v.pos[2] = 1.234;
        for (yaw, heading) in [
            (0.0f32, "090"),
            (std::f32::consts::FRAC_PI_2, "000"),
            (std::f32::consts::PI, "270"),
            (-std::f32::consts::FRAC_PI_2, "180"),
        ] {
            v.yaw = yaw;
            let t = instruments_text(&SceneView::Quadrotor(v.clone())).unwrap();
            assert_eq!(t, format!("altitude 1.23 m · heading {heading}°"));
        }
        let mut lander = sa_sim::Lander::new(sa_sim::LanderConfig::default());
        lander.reset(0);
        assert_eq!(instruments_text(&lander.view()), None);
    }

    #[test]
    fn the_quadrotor_task_names_the_episodes_target_and_the_end_says_why() {
        let mut q = Quadrotor::new(QuadrotorConfig::default());
        let mut seen = std::collections::HashSet::new();
        for seed in 0..40 {
            q.reset(seed);
            let SceneView::Quadrotor(v) = q.view() else {
                unreachable!()
            };
            let text = task_text(&q.view());
            assert!(text.contains(OBJECTS[v.target].0), "{text}");
            seen.insert(v.target);
            assert_eq!(
                outcome_text(&q.view()),
                None,
                "nothing to say while it runs"
            );
            // Descend at once: the drone lands where it started, facing wherever it faced.
            let end = loop {
                if let Some(o) = q.step(12 + 2).outcome {
                    break o;
                }
            };
            let why = outcome_text(&q.view()).unwrap();
            match end {
                Outcome::LandedOffTarget => {
                    assert!(why.contains("instead of the") && why.contains(OBJECTS[v.target].0));
                    assert_ne!(faced_object(v.pos, q_yaw(&q)), v.target);
                }
                Outcome::Crash => assert_eq!(why, "Landed off the pad."),
                Outcome::Success => assert!(why.contains(OBJECTS[v.target].0)),
                other => panic!("descending ends on the floor, not {other:?}"),
            }
        }
        assert_eq!(seen.len(), 4, "every object is a target for some seed");
    }

    fn q_yaw(q: &Quadrotor) -> f32 {
        let SceneView::Quadrotor(v) = q.view() else {
            unreachable!()
        };
        v.yaw
    }

    #[test]
    fn the_faced_object_is_the_one_straight_ahead() {
        for (k, (_, at)) in OBJECTS.iter().enumerate() {
            let yaw = libm::atan2f(at[1], at[0]);
            assert_eq!(faced_object([0.0, 0.0, 1.0], yaw), k);
        }
    }
}
