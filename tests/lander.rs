//! Behaviour of the lander scene: faithful to Gymnasium where it should be, the paper's task
//! where it differs, and the interface's promises (reward split, private goal, finished
//! episodes).

use sa_episode::episode::run_episode;
use sa_episode::pilots::HeuristicLander;
use sa_sim::lander::{ResetOptions, W};
use sa_sim::{Env, Lander, LanderConfig, Outcome, SceneView, Step, Throttle};

fn no_dispersion_gym() -> Lander {
    Lander::new(LanderConfig {
        dispersion: false,
        ..LanderConfig::gym()
    })
}

/// Reference values from Gymnasium 1.4.0 LunarLander-v3 (Box2D 2.3.10) with the initial push
/// pinned to (600, -400) N and dispersion zeroed, exactly as `scripts/fidelity.py` drives it:
/// the first observation, and the one after 30 main-engine ticks.
const GYM_FIRST_OBS: [f32; 6] = [0.00479, 1.40548, 0.48514, -0.24177, -0.00554, -0.10989];
const GYM_AFTER_30_MAIN: [f32; 6] = [0.16736, 1.45043, 0.66057, 0.34986, -0.16779, -0.10783];

fn assert_close(got: &[f32], want: &[f32], tol: &[f32], what: &str) {
    for i in 0..want.len() {
        assert!(
            (got[i] - want[i]).abs() <= tol[i],
            "{what}: component {i} is {} but Gymnasium gives {} (tolerance {})",
            got[i],
            want[i],
            tol[i]
        );
    }
}

#[test]
fn matches_gymnasium_in_flight_from_the_same_push() {
    let mut env = no_dispersion_gym();
    let obs = env.reset_with(
        0,
        ResetOptions {
            push: Some([600.0, -400.0]),
            pad_chunk: None,
        },
    );
    // Position to a few mm, velocity to 1%, angle and spin loosely: the first tick's leg snap is
    // solved differently by the two engines (see docs/fidelity.md).
    let tol = [2e-4, 6e-4, 5e-3, 5e-3, 6e-3, 2e-2];
    assert_close(&obs, &GYM_FIRST_OBS, &tol, "first observation");
    let mut last = obs;
    for _ in 0..30 {
        last = env.step(2).obs;
    }
    assert_close(
        &last,
        &GYM_AFTER_30_MAIN,
        // After 0.6 s of thrust: positions to 2.5 cm, velocities and angle to about 3%.
        &[2.5e-3, 1e-3, 2e-2, 1e-2, 1e-2, 1e-2],
        "after 30 ticks",
    );
}

#[test]
fn free_fall_crashes_and_is_penalised() {
    let mut env = Lander::new(LanderConfig::default());
    env.reset(4);
    let noop = env.noop_action();
    let last = loop {
        let s = env.step(noop);
        if s.outcome.is_some() {
            break s;
        }
    };
    assert_eq!(last.outcome, Some(Outcome::Crash));
    assert_eq!(last.reward.feedback, -100.0);
    assert!(env.steps() < 200, "a free fall from 13 m takes under 4 s");
}

#[test]
fn a_finished_episode_stays_finished_with_zero_reward() {
    let mut env = Lander::new(LanderConfig::default());
    env.reset(4);
    while env.step(1).outcome.is_none() {}
    let steps = env.steps();
    let again = env.step(4);
    assert_eq!(again.outcome, Some(Outcome::Crash));
    assert_eq!(again.reward.total(), 0.0);
    assert_eq!(env.steps(), steps);
}

#[test]
fn time_limit_ends_in_timeout() {
    let mut env = Lander::new(LanderConfig {
        max_steps: 20,
        ..LanderConfig::default()
    });
    env.reset(0);
    let mut outcome = None;
    for _ in 0..20 {
        outcome = env.step(4).outcome;
    }
    assert_eq!(outcome, Some(Outcome::Timeout));
    assert_eq!(env.steps(), 20);
}

#[test]
fn leaving_the_screen_is_out_of_bounds() {
    let mut env = Lander::new(LanderConfig::default());
    env.reset_with(
        2,
        ResetOptions {
            push: Some([1000.0, 1000.0]),
            pad_chunk: Some(5),
        },
    );
    // Steer right under full thrust: the lander tips over to the right and flies off.
    let right_main = 5;
    let mut outcome = None;
    for _ in 0..1000 {
        outcome = env.step(right_main).outcome;
        if outcome.is_some() {
            break;
        }
    }
    assert!(
        matches!(outcome, Some(Outcome::OutOfBounds | Outcome::Crash)),
        "{outcome:?}"
    );
    let x = env.observe()[0];
    if outcome == Some(Outcome::OutOfBounds) {
        assert!(x.abs() >= 1.0);
    }
}

#[test]
fn pad_takes_nine_places_and_its_terrain_is_flat() {
    let mut env = Lander::new(LanderConfig::default());
    let mut seen = std::collections::BTreeSet::new();
    for seed in 0..200 {
        env.reset(seed);
        let pad = env.goal()[0];
        seen.insert((pad * 10.0).round() as i32);
        let SceneView::Lander(v) = env.view() else {
            unreachable!()
        };
        assert!((v.pad_x[1] - v.pad_x[0] - 4.0).abs() < 1e-5);
        assert!(((v.pad_x[0] + v.pad_x[1]) / 2.0 - (pad + 1.0) * W / 2.0).abs() < 1e-4);
        for p in &v.terrain {
            if p[0] >= v.pad_x[0] - 1e-4 && p[0] <= v.pad_x[1] + 1e-4 {
                assert!((p[1] - v.pad_y).abs() < 1e-5, "pad not flat at {p:?}");
            }
        }
    }
    assert_eq!(
        seen.into_iter().collect::<Vec<_>>(),
        vec![-8, -6, -4, -2, 0, 2, 4, 6, 8]
    );
}

#[test]
fn general_reward_does_not_depend_on_the_pad() {
    // Same seed, same push, pads at opposite ends: in flight, the copilot's reward is the same
    // and only the goal shaping (which needs the pad) differs.
    let run = |chunk| {
        let mut env = no_dispersion_gym_paper();
        env.reset_with(
            3,
            ResetOptions {
                push: Some([100.0, 0.0]),
                pad_chunk: Some(chunk),
            },
        );
        (0..40)
            .map(|t| env.step([4, 1, 3][t % 3]).reward)
            .collect::<Vec<_>>()
    };
    let (a, b) = (run(1), run(9));
    for (ra, rb) in a.iter().zip(&b) {
        assert_eq!(ra.general, rb.general);
    }
    assert!(
        a.iter()
            .zip(&b)
            .any(|(ra, rb)| ra.goal_shaping != rb.goal_shaping)
    );
}

fn no_dispersion_gym_paper() -> Lander {
    Lander::new(LanderConfig {
        dispersion: false,
        ..LanderConfig::default()
    })
}

#[test]
fn observation_never_contains_the_pad() {
    let mut env = Lander::new(LanderConfig::default());
    let a = env.reset_with(
        8,
        ResetOptions {
            push: None,
            pad_chunk: Some(2),
        },
    );
    let b = env.reset_with(
        8,
        ResetOptions {
            push: None,
            pad_chunk: Some(8),
        },
    );
    assert_eq!(a.len(), env.obs_dim());
    // The terrain differs, the lander does not: the first observation is identical.
    assert_eq!(a, b);
}

#[test]
fn the_heuristic_pilot_lands_most_episodes_on_the_pad() {
    let mut env = Lander::new(LanderConfig::default());
    let success = (0..30)
        .filter(|&seed| {
            run_episode(&mut env, &mut HeuristicLander, None, 0.0, 0, seed, false).success
        })
        .count();
    assert!(success >= 24, "{success}/30 landings");
}

#[test]
fn gym_task_comes_to_rest_like_box2d() {
    let mut env = Lander::new(LanderConfig::gym());
    let mut at_rest = 0;
    for seed in 0..10 {
        let r = run_episode(&mut env, &mut HeuristicLander, None, 0.0, 0, seed, false);
        // Gymnasium ends an episode at rest with +100 wherever it rests.
        if matches!(r.outcome, Outcome::Success | Outcome::LandedOffTarget) {
            assert_eq!(r.return_feedback, 100.0);
            at_rest += 1;
        }
    }
    assert!(at_rest >= 6, "{at_rest}/10 came to rest");
}

/// A vertical descent over pad chunk `pad_chunk` from a still start: steered upright, the
/// main engine fired while the normalised vertical speed is below `fire_below` (always, for
/// a hover, with `f32::INFINITY`). `each` sees every observation. Returns the outcome and
/// the steps taken.
fn upright_descent(
    cfg: LanderConfig,
    seed: u64,
    pad_chunk: u32,
    fire_below: f32,
    mut each: impl FnMut(&[f32]),
) -> (Outcome, u32) {
    let mut env = Lander::new(cfg);
    let mut o = env.reset_with(
        seed,
        ResetOptions {
            push: Some([0.0, 0.0]),
            pad_chunk: Some(pad_chunk),
        },
    );
    loop {
        each(&o);
        let turn = -o[4] * 0.5 - o[5];
        let steer = if turn > 0.05 {
            0
        } else if turn < -0.05 {
            2
        } else {
            1
        };
        let main = usize::from(o[3] < fire_below);
        let s = env.step(main * 3 + steer);
        o = s.obs;
        if let Some(outcome) = s.outcome {
            return (outcome, env.steps());
        }
    }
}

#[test]
fn forgiving_legs_only_change_episodes_that_touched_the_hull() {
    // A hard vertical descent at about 2 m/s: the legs give and the hull touches down.
    // Up to that touch the two configurations run the same trajectory; only an episode the
    // strict rules ended as a crash may end differently with forgiving legs.
    let play = |forgiving_legs: bool, seed: u64| {
        let cfg = LanderConfig {
            forgiving_legs,
            ..LanderConfig::default()
        };
        upright_descent(cfg, seed, 5, -0.3, |_| {})
    };
    let (mut strict_crashes, mut forgiving_crashes) = (0, 0);
    for seed in 0..20 {
        let strict = play(false, seed);
        let forgiving = play(true, seed);
        strict_crashes += u32::from(strict.0 == Outcome::Crash);
        forgiving_crashes += u32::from(forgiving.0 == Outcome::Crash);
        if strict.0 != Outcome::Crash {
            assert_eq!(strict, forgiving, "seed {seed}");
        } else {
            assert!(forgiving.1 >= strict.1, "seed {seed}");
        }
    }
    assert!(
        strict_crashes >= 10 && forgiving_crashes + 10 <= strict_crashes,
        "strict {strict_crashes} crashes, forgiving {forgiving_crashes}"
    );
}

/// The paper made the legs more resistant to crashing for its participants: a descent at
/// about 1 m/s whose hull touches with both legs down is a crash under the strict rules and
/// forgiven with forgiving legs (seed 6, the pad below, the main engine held below -0.1 of
/// normalised vertical speed; it comes down on its legs at 0.85 m/s).
#[test]
fn a_hull_touch_at_about_1_m_per_s_with_both_legs_down_is_forgiven() {
    use sa_sim::lander::H;
    let play = |forgiving_legs: bool| {
        let cfg = LanderConfig {
            forgiving_legs,
            ..LanderConfig::default()
        };
        let mut touchdown: Option<f32> = None;
        let (outcome, _) = upright_descent(cfg, 6, 5, -0.1, |o| {
            if o[6] > 0.5 || o[7] > 0.5 {
                // The fastest descent on its legs, back from the observation's scaling to
                // metres per second.
                let v = -o[3] * 50.0 / (H / 2.0);
                touchdown = Some(touchdown.map_or(v, |t| t.max(v)));
            }
        });
        (outcome, touchdown.expect("the legs touched down"))
    };
    let (strict, forgiving) = (play(false), play(true));
    assert!(
        (0.7..1.3).contains(&strict.1),
        "touchdown at {} m/s",
        strict.1
    );
    assert_eq!(strict.0, Outcome::Crash, "{strict:?}");
    assert_ne!(forgiving.0, Outcome::Crash, "{forgiving:?}");
}

/// The authors' human game's rule: a success after 50 ticks between the flags on the ground
/// with both legs down once; a timeout is a failure; a landing off the pad never succeeds.
#[test]
fn the_human_landing_rule_succeeds_on_the_pad_and_fails_a_timeout() {
    use sa_sim::LandingRule;
    let play = |landing: LandingRule, max_steps: u32, pad_chunk: u32, hover: bool| {
        let cfg = LanderConfig {
            landing,
            max_steps,
            ..LanderConfig::default()
        };
        // A gentle descent (or a hover that never lands).
        let fire_below = if hover { f32::INFINITY } else { -0.2 };
        upright_descent(cfg, 0, pad_chunk, fire_below, |_| {})
    };
    let (human, paper) = (
        play(LandingRule::Human, 1000, 5, false),
        play(LandingRule::Paper, 1000, 5, false),
    );
    assert_eq!(human.0, Outcome::Success, "{human:?} paper {paper:?}");
    assert_eq!(paper.0, Outcome::Success, "{paper:?}");
    let timeout = play(LandingRule::Human, 120, 5, true);
    assert_eq!(timeout, (Outcome::Timeout, 120));
    assert!(timeout.0 != Outcome::Success, "a timeout is a failure");
    // The pad far to a side: the lander comes down beside it and never succeeds.
    let off = play(LandingRule::Human, 400, 1, false);
    assert_ne!(off.0, Outcome::Success, "{off:?}");
}

/// The authors' preset on the paper's task, from a still start over the centre pad.
fn still_over_the_centre_pad(preset: sa_sim::Preset, max_steps: u32) -> Lander {
    let mut l = Lander::new(LanderConfig {
        dispersion: false,
        max_steps,
        ..LanderConfig::for_preset(preset)
    });
    l.reset_with(
        3,
        ResetOptions {
            push: Some([0.0, 0.0]),
            pad_chunk: Some(5),
        },
    );
    l
}

#[test]
fn authors_engines_fire_at_throttle_three_quarters() {
    use sa_sim::Preset;
    // How much one main-engine tick adds to the vertical speed beyond a no-op tick.
    let kick = |preset| {
        let dv = |action| {
            let mut l = still_over_the_centre_pad(preset, 1000);
            let before = l.observe()[3];
            l.step(action).obs[3] - before
        };
        dv(4) - dv(1)
    };
    let ratio = kick(Preset::Authors) / kick(Preset::Paper);
    assert!((ratio - 0.875).abs() < 0.01, "main engine ratio {ratio}");
    let mut l = still_over_the_centre_pad(Preset::Authors, 1000);
    l.step(4);
    match l.view() {
        SceneView::Lander(v) => assert_eq!(v.main_power, 0.875),
        _ => unreachable!(),
    }
}

#[test]
fn authors_rules_count_hovering_between_the_flags_until_the_limit_as_success() {
    use sa_sim::Preset;
    let run = |preset| {
        let mut l = still_over_the_centre_pad(preset, 5);
        let mut last = None;
        while l.outcome().is_none() {
            last = Some(l.step(1));
        }
        let s = last.unwrap();
        (s.outcome.unwrap(), s.reward.feedback, s.reward.general)
    };
    assert_eq!(run(Preset::Paper).0, Outcome::Timeout);
    // The terminal value replaces the step's reward.
    assert_eq!(run(Preset::Authors), (Outcome::Success, 100.0, 0.0));
}

#[test]
fn authors_rules_divide_height_by_half_the_width() {
    use sa_sim::Preset;
    let paper = still_over_the_centre_pad(Preset::Paper, 1000).observe();
    let authors = still_over_the_centre_pad(Preset::Authors, 1000).observe();
    let h = sa_sim::lander::H;
    assert!((authors[1] - paper[1] * h / W).abs() < 1e-5);
    assert_eq!(authors[0], paper[0]);
}

/// A spinning lander's legs once looked drawn far from the hull, one near its top corner.
/// They are where the joints hold them: upside down they point up, as Gymnasium's do. Over
/// 300 seeds of spinning flights (four patterns of side and main engines, near the ground
/// too), no leg's centre ever moves more than 0.12 m farther from the hull's centre than at
/// the reset (the most seen: 0.096 m, a leg turning on its joint's limits).
#[test]
fn a_spinning_landers_legs_stay_on_their_joints() {
    let mut worst = (0.0f32, 0u64, 0u32);
    let mut flipped = 0;
    for seed in 0..300u64 {
        let mut env = Lander::new(LanderConfig::default());
        env.reset(seed);
        let reach = |env: &Lander| {
            let SceneView::Lander(v) = env.view() else {
                unreachable!()
            };
            v.legs
                .iter()
                .map(|l| ((l.x - v.hull.x).powi(2) + (l.y - v.hull.y).powi(2)).sqrt())
                .fold(0.0f32, f32::max)
        };
        let at_reset = reach(&env);
        for t in 0..600u32 {
            let i = t as usize;
            let a = match seed % 4 {
                0 => [4, 0][i % 2],
                1 => [5, 2, 2][i % 3],
                2 => [0, 2, 3, 5][(i / 5) % 4],
                _ if t < 40 => 3,
                _ => [1, 0, 4, 1][(i / 2) % 4],
            };
            let done = env.step(a).outcome.is_some();
            let excess = reach(&env) - at_reset;
            if let SceneView::Lander(v) = env.view()
                && v.hull.angle.abs() > 2.5
                && t > 0
            {
                flipped += 1;
            }
            if excess > worst.0 {
                worst = (excess, seed, t);
            }
            if done {
                break;
            }
        }
    }
    assert!(
        flipped > 1000,
        "the flights spin upside down ({flipped} ticks)"
    );
    assert!(
        worst.0 < 0.12,
        "a leg moved {} m off at seed {} tick {}",
        worst.0,
        worst.1,
        worst.2
    );
}

/// Gymnasium 1.4.0 LunarLander-v3 with `continuous=True`, driven as in
/// `matches_gymnasium_in_flight_from_the_same_push` (push (600, -400) N, dispersion zeroed):
/// 30 ticks of throttle [0.5, 0.8] (main at 75%, the right-hand engine at 80%), under
/// Gymnasium's gravity and under -6.5.
const GYM_CONTINUOUS_AFTER_30: [(f32, [f32; 6]); 2] = [
    (
        -10.0,
        [0.22063, 1.31338, 1.18154, -0.13080, -0.91524, -1.09454],
    ),
    (
        -6.5,
        [0.22063, 1.41754, 1.18154, 0.15853, -0.91523, -1.09454],
    ),
];

#[test]
fn the_continuous_lander_and_gravity_match_gymnasium_in_flight() {
    for (gravity, want) in GYM_CONTINUOUS_AFTER_30 {
        let mut env = Lander::new(LanderConfig {
            dispersion: false,
            gravity,
            ..LanderConfig::gym()
        });
        let push = ResetOptions {
            push: Some([600.0, -400.0]),
            pad_chunk: None,
        };
        env.reset_with(0, push);
        let mut last = Vec::new();
        for _ in 0..30 {
            last = env
                .step_throttle(Throttle {
                    main: 0.5,
                    lateral: 0.8,
                })
                .obs;
        }
        assert_close(
            &last,
            &want,
            &[2.5e-3, 1e-3, 2e-2, 1e-2, 2e-2, 3e-2],
            &format!("continuous, gravity {gravity}, after 30 ticks"),
        );
    }
}

/// Plays seeds 0..3 with a seeded action stream, stepping each action as `step` would.
fn bits_of(env: &mut Lander, mut step: impl FnMut(&mut Lander, usize) -> Step) -> Vec<u32> {
    let mut actions = sa_sim::rng::SimRng::new(8);
    let n = env.action_space().len() as i64;
    let mut out = Vec::new();
    for seed in 0..3 {
        out.extend(env.reset(seed).iter().map(|v| v.to_bits()));
        loop {
            let s = step(env, actions.int_inclusive(0, n - 1) as usize);
            out.extend(s.obs.iter().map(|v| v.to_bits()));
            out.push(s.reward.total().to_bits());
            if s.outcome.is_some() {
                break;
            }
        }
    }
    out
}

#[test]
fn a_discrete_action_is_its_throttle_corner_bit_for_bit() {
    for cfg in [LanderConfig::default(), LanderConfig::gym()] {
        let discrete = bits_of(&mut Lander::new(cfg), |e, a| e.step(a));
        let corners = bits_of(&mut Lander::new(cfg), |e, a| {
            let t = Throttle::of_components(e.action_space().components(a));
            e.step_throttle(t)
        });
        assert_eq!(discrete, corners, "{:?}", cfg.task);
    }
}

#[test]
fn throttles_in_the_dead_zones_fire_nothing_and_outside_the_square_are_clipped() {
    let cfg = LanderConfig::gym();
    let noop = bits_of(&mut Lander::new(cfg), |e, _| e.step(0));
    let dead = bits_of(&mut Lander::new(cfg), |e, a| {
        // Main at or below 0, lateral within +-0.5: no engine, whatever the value.
        let main = -(a as f32) / 3.0;
        let lateral = (a as f32 - 1.5) / 3.0;
        e.step_throttle(Throttle { main, lateral })
    });
    assert_eq!(noop, dead);
    let full = bits_of(&mut Lander::new(cfg), |e, _| {
        e.step_throttle(Throttle {
            main: 1.0,
            lateral: -1.0,
        })
    });
    let beyond = bits_of(&mut Lander::new(cfg), |e, _| {
        e.step_throttle(Throttle {
            main: 7.0,
            lateral: -1e9,
        })
    });
    assert_eq!(full, beyond);
}

#[test]
fn a_throttle_fires_its_engines_at_gymnasiums_share_of_power() {
    let mut env = no_dispersion_gym();
    env.reset(4);
    env.step_throttle(Throttle {
        main: 0.5,
        lateral: -0.6,
    });
    let SceneView::Lander(v) = env.view() else {
        unreachable!()
    };
    // Main: (0.5 + 1) / 2 of full power; sides: the throttle's size, left of -0.5.
    assert_eq!((v.main_power, v.side_dir), (0.75, -1));
}

#[test]
fn gravity_outside_gymnasiums_range_is_refused_by_name() {
    for g in [0.0, 1.0, -12.0, f32::NAN] {
        let cfg = LanderConfig {
            gravity: g,
            ..LanderConfig::gym()
        };
        let e = cfg.check().unwrap_err();
        assert_eq!(e.field, "gravity", "{g}");
    }
}
