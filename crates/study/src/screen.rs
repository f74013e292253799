//! Screening sessions for signs that a program flew them, not a person: the checks `sa
//! analyze` runs before the statistics, and the reasons the approvals table gives.
//!
//! Contract: a session is *suspect* when it shows at least one [`Sign`]; each sign is read
//! from the record and, for a receiver's log, from the arrival stamps the receiver wrote
//! (a client cannot choose them). No sign is proof: the analysis leaves suspect sessions
//! out unless told to count them, and names every one with its reasons. What a person's
//! session looks like, and why each threshold sits where it does, is said beside it; the
//! signs a patient bot can avoid are listed in the researcher's guide's threat model.
//!
//! The signs:
//! - its pieces came faster than they could be played ([`super::log::paced`], at
//!   [`PACE`] of real time), or its own clock is more than a day from the receiver's;
//! - an episode's key presses are the same, tick for tick, as an episode of another
//!   session (copies of one flight under other ids; two people never press alike for
//!   [`SAME_MIN_STEPS`] ticks);
//! - keys held for less time than a hand holds a key ([`SHORT_PRESS_MS`]), in many of its
//!   keyboard presses: the simulator's pilots change their action at any tick;
//! - a page clock that advanced by the same amount at every step: a display's frames
//!   jitter, and several steps share one frame's time;
//! - no browser described, or one that cannot exist, or a headless one.

use std::collections::HashMap;
use std::hash::{Hash, Hasher};

use serde::Serialize;

use super::fields::Device;
use super::log::{Arrival, TooFast, paced};
use super::record::Session;

/// The share of real time a log's pieces must have taken (the receiver's default `--pace`).
pub const PACE: f64 = 0.8;
/// Episodes shorter than this, or with fewer than [`SAME_MIN_CHANGES`] key changes, are not
/// compared across sessions: two people can both hold nothing, or one key, briefly.
pub const SAME_MIN_STEPS: usize = 50;
pub const SAME_MIN_CHANGES: usize = 4;
/// A key press shorter than this is a hand's fastest: people's key-press (dwell) times sit
/// around 80-150 ms and rarely fall below 50 ms; the page sees a press in each frame it
/// spans, so a person's 50 ms press shows as two or three 20 ms steps.
pub const SHORT_PRESS_MS: f64 = 35.0;
/// At least this many keyboard presses, and this share of them short, make the sign.
pub const SHORT_MIN_PRESSES: usize = 20;
pub const SHORT_SHARE: f64 = 0.25;
/// Steps of page time looked at before a steady clock is a sign.
pub const STEADY_MIN_STEPS: usize = 100;
/// A session's own start more than this from its first piece's arrival (ms).
pub const CLOCK_SLACK_MS: f64 = 86_400_000.0;

/// One reason a session looks flown by a program.
#[derive(Clone, Debug, PartialEq, Serialize, thiserror::Error)]
#[serde(into = "String")]
pub enum Sign {
    #[error(transparent)]
    TooFast(#[from] TooFast),
    #[error(
        "its clock says it started at {started_at}, {days:.1} days from when its first piece arrived"
    )]
    ClockAway { started_at: String, days: f64 },
    #[error(
        "{episodes} of its episodes have key presses identical, tick for tick, to session {other}'s"
    )]
    SameInputs { other: String, episodes: usize },
    #[error(
        "{short} of its {presses} key presses were held under {SHORT_PRESS_MS} ms, shorter than a hand holds a key"
    )]
    ShortPresses { short: usize, presses: usize },
    #[error(
        "its page clock advanced by exactly {step_ms} ms at each of its {steps} steps, as no display's frames do"
    )]
    SteadyClock { step_ms: f64, steps: usize },
    #[error("it describes no browser although it flew episodes")]
    NoEnvironment,
    #[error("its browser cannot exist: {0}")]
    ImpossibleEnvironment(String),
    #[error("its browser names itself headless ({0})")]
    Headless(String),
}

impl From<Sign> for String {
    fn from(s: Sign) -> String {
        s.to_string()
    }
}

/// A session with what the receiver saw of it: the arrivals of its log's lines (empty for
/// an export, which carries none).
pub struct Received<'a> {
    pub session: &'a Session,
    pub arrivals: &'a [Arrival],
}

/// A session that shows signs.
#[derive(Clone, Debug, Serialize)]
pub struct Suspect {
    pub session_id: String,
    pub study: String,
    pub participant: String,
    pub signs: Vec<Sign>,
}

/// The suspect sessions among `sessions` (one copy of each: after
/// [`super::sessions::dedupe`]), in their order.
pub fn screen(sessions: &[Received]) -> Vec<Suspect> {
    let same = same_inputs(sessions);
    sessions
        .iter()
        .enumerate()
        .filter_map(|(i, r)| {
            let s = r.session;
            let mut signs = arrival_signs(r);
            signs.extend(same[i].iter().map(|(other, n)| Sign::SameInputs {
                other: other.clone(),
                episodes: *n,
            }));
            signs.extend(short_presses(s));
            signs.extend(steady_clock(s));
            signs.extend(environment(s));
            (!signs.is_empty()).then(|| Suspect {
                session_id: s.session_id.clone(),
                study: s.study.id.clone(),
                participant: s.participant.clone(),
                signs,
            })
        })
        .collect()
}

fn arrival_signs(r: &Received) -> Vec<Sign> {
    let s = r.session;
    let mut out = Vec::new();
    if let Err(e) = paced(r.arrivals, s.study.scene.spec().fps, PACE) {
        out.push(e.into());
    }
    let first = r.arrivals.iter().find_map(|a| a.received_ms);
    let started = humantime::parse_rfc3339_weak(&s.started_at)
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok());
    if let (Some(first), Some(started)) = (first, started) {
        let away = (first as f64 - started.as_millis() as f64).abs();
        if away > CLOCK_SLACK_MS {
            out.push(Sign::ClockAway {
                started_at: s.started_at.clone(),
                days: away / CLOCK_SLACK_MS,
            });
        }
    }
    out
}

/// For each session, the other sessions it shares episodes' key presses with, and how many.
fn same_inputs(sessions: &[Received]) -> Vec<Vec<(String, usize)>> {
    // The first session and episode seen with each run of keys, by a hash of it (compared
    // whole on a match).
    let mut first: HashMap<u64, (usize, &[u8])> = HashMap::new();
    let mut shared: Vec<HashMap<usize, usize>> = vec![HashMap::new(); sessions.len()];
    for (i, r) in sessions.iter().enumerate() {
        for e in &r.session.episodes {
            let keys = &e.trajectory.keys[..];
            let changes = keys.windows(2).filter(|w| w[0] != w[1]).count();
            if keys.len() < SAME_MIN_STEPS || changes < SAME_MIN_CHANGES {
                continue;
            }
            let mut h = std::collections::hash_map::DefaultHasher::new();
            keys.hash(&mut h);
            match first.get(&h.finish()) {
                Some(&(j, seen)) if j != i && seen == keys => {
                    *shared[i].entry(j).or_default() += 1;
                    *shared[j].entry(i).or_default() += 1;
                }
                Some(_) => {}
                None => {
                    first.insert(h.finish(), (i, keys));
                }
            }
        }
    }
    shared
        .into_iter()
        .map(|m| {
            let mut v: Vec<(String, usize)> = m
                .into_iter()
                .map(|(j, n)| (sessions[j].session.session_id.clone(), n))
                .collect();
            v.sort();
            v
        })
        .collect()
}

/// Presses (runs of a key's bit held) in episodes flown with the keyboard alone: a
/// gamepad's stick can flicker across its threshold for a step, a hand on keys cannot.
fn short_presses(s: &Session) -> Option<Sign> {
    let ms_per_step = 1e3 / f64::from(s.study.scene.spec().fps.max(1));
    let (mut presses, mut short) = (0usize, 0usize);
    for e in s
        .episodes
        .iter()
        .filter(|e| e.devices == [Device::Keyboard])
    {
        let keys = &e.trajectory.keys;
        for bit in 0..8 {
            let mut run = 0usize;
            // A press still held when the episode ends is not timed.
            for k in keys {
                if k & (1 << bit) != 0 {
                    run += 1;
                } else if run > 0 {
                    presses += 1;
                    short += usize::from((run as f64) * ms_per_step < SHORT_PRESS_MS);
                    run = 0;
                }
            }
        }
    }
    (presses >= SHORT_MIN_PRESSES && short as f64 >= SHORT_SHARE * presses as f64)
        .then_some(Sign::ShortPresses { short, presses })
}

fn steady_clock(s: &Session) -> Option<Sign> {
    let mut step: Option<f64> = None;
    let mut steps = 0usize;
    for e in &s.episodes {
        for w in e.trajectory.t_ms.windows(2) {
            let d = w[1] - w[0];
            match step {
                None => step = Some(d),
                Some(x) if (x - d).abs() > 1e-6 => return None,
                Some(_) => {}
            }
            steps += 1;
        }
    }
    (steps >= STEADY_MIN_STEPS).then(|| Sign::SteadyClock {
        step_ms: step.unwrap_or(0.0),
        steps,
    })
}

fn environment(s: &Session) -> Option<Sign> {
    let Some(env) = &s.environment else {
        return (!s.episodes.is_empty()).then_some(Sign::NoEnvironment);
    };
    let impossible = |m: String| Some(Sign::ImpossibleEnvironment(m));
    if env.user_agent.trim().is_empty() || env.user_agent.len() > 1000 {
        return impossible(format!("a user agent of {} bytes", env.user_agent.len()));
    }
    if !(1..=20_000).contains(&env.window_width) || !(1..=20_000).contains(&env.window_height) {
        return impossible(format!(
            "a {} x {} window",
            env.window_width, env.window_height
        ));
    }
    if !(env.device_pixel_ratio > 0.0 && env.device_pixel_ratio <= 10.0) {
        return impossible(format!(
            "a device pixel ratio of {}",
            env.device_pixel_ratio
        ));
    }
    // The page measures its frame rate, not the display's: a busy laptop draws 8 or 15
    // frames a second (seen beside other browser tests), so only a rate no page can have
    // is a sign.
    if !(env.refresh_hz > 0.0 && env.refresh_hz <= 1000.0) {
        return impossible(format!("a display refreshing at {} Hz", env.refresh_hz));
    }
    if !["WebGPU", "WebGL2", "BrowserWebGpu", "Gl"].contains(&env.backend.as_str()) {
        return impossible(format!("a graphics backend named {:?}", env.backend));
    }
    let ua = &env.user_agent;
    ["Headless", "PhantomJS"]
        .iter()
        .find(|h| ua.contains(**h))
        .map(|h| Sign::Headless((*h).to_string()))
}

/// The report's section on suspect sessions; `counted` says whether they were analysed
/// (`--include-suspect`) or left out. Ids and signs are Markdown-escaped.
pub fn section(suspects: &[Suspect], counted: bool) -> String {
    use std::fmt::Write;
    let md = super::markdown::md;
    let mut out = String::from("\n## Sessions that look flown by a program\n\n");
    if suspects.is_empty() {
        out.push_str("No session shows a sign of a program (see the researcher's guide's threat model for what is checked).\n");
        return out;
    }
    let _ = writeln!(
        out,
        "{} sessions show signs of a program; {}.\n",
        suspects.len(),
        if counted {
            "they are analysed with the rest (--include-suspect)"
        } else {
            "they are left out of everything above (pass --include-suspect to count them)"
        }
    );
    for x in suspects {
        let signs: Vec<String> = x.signs.iter().map(|s| md(&s.to_string())).collect();
        let _ = writeln!(out, "- {}: {}", md(&x.session_id), signs.join("; "));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fixtures::session_with;
    use crate::record::Environment;

    /// A session as a person's page records it: a described browser, a page clock that
    /// moves in display frames (several steps share a frame's time, frames jitter), and
    /// key presses held for a hand's time.
    fn person(id: &str, number: u64) -> Session {
        let mut s = session_with(id, number, 3, |_, _| false);
        s.environment = Some(Environment {
            user_agent: "Mozilla/5.0 (X11; Linux x86_64) Chrome/131.0 Safari/537.36".into(),
            window_width: 1280,
            window_height: 720,
            device_pixel_ratio: 1.0,
            refresh_hz: 60.0,
            backend: "WebGPU".into(),
            fullscreen: false,
        });
        let mut seed = number.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
        let mut jitter = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed % 1000) as f64 / 1000.0
        };
        for e in &mut s.episodes {
            let t = &mut e.trajectory;
            // 60 Hz frames with up to 1 ms of jitter; each step runs in the frame where the
            // 20 ms accumulator passes it.
            t.t_ms = (0..t.len())
                .map(|i| {
                    let frame = ((i as f64 + 1.0) * 20.0 / (1000.0 / 60.0)).ceil();
                    frame * 1000.0 / 60.0 + jitter()
                })
                .collect();
            // Presses of 6 to 9 steps (120-180 ms) with gaps between.
            let mut k = 0;
            t.keys = (0..t.len())
                .map(|i| {
                    let on = (i / 6 + number as usize).is_multiple_of(3);
                    k = u8::from(on) << (i / 40 % 3);
                    k
                })
                .collect();
            e.devices = vec![Device::Keyboard];
        }
        s
    }

    fn signs(sessions: &[Session], arrivals: &[&[Arrival]]) -> Vec<Vec<Sign>> {
        let received: Vec<Received> = sessions
            .iter()
            .enumerate()
            .map(|(i, s)| Received {
                session: s,
                arrivals: arrivals.get(i).copied().unwrap_or(&[]),
            })
            .collect();
        let suspects = screen(&received);
        sessions
            .iter()
            .map(|s| {
                suspects
                    .iter()
                    .find(|x| x.session_id == s.session_id)
                    .map_or_else(Vec::new, |x| x.signs.clone())
            })
            .collect()
    }

    #[test]
    fn a_persons_sessions_show_no_sign() {
        let people = [person("A1", 1), person("A2", 2), person("A3", 3)];
        assert_eq!(signs(&people, &[]), vec![Vec::<Sign>::new(); 3]);
    }

    /// `sa analyze` counted 5 identical copies of a bot's session under other ids, with a
    /// `realtime` of exactly 1.0 and no environment, as five participants.
    #[test]
    fn copies_under_other_ids_a_steady_clock_and_no_browser_are_signs() {
        let a = person("B1", 1);
        let mut copy = a.clone();
        copy.participant = "B2".into();
        copy.session_id = Session::id_for(&copy.study.id, "B2");
        let got = signs(&[a.clone(), copy.clone(), person("B3", 3)], &[]);
        let same = |g: &[Sign], other: &str| {
            g.iter()
                .any(|s| matches!(s, Sign::SameInputs { other: o, .. } if o == other))
        };
        assert!(same(&got[0], &copy.session_id), "{:?}", got[0]);
        assert!(same(&got[1], &a.session_id), "{:?}", got[1]);
        assert!(got[2].is_empty(), "{:?}", got[2]);
        // The simulator's own clock: every step 20 ms.
        let mut bot = person("B4", 4);
        for e in &mut bot.episodes {
            e.trajectory.t_ms = (0..e.trajectory.len()).map(|i| i as f64 * 20.0).collect();
        }
        bot.environment = None;
        let g = &signs(&[bot], &[])[0];
        assert!(
            g.iter()
                .any(|s| matches!(s, Sign::SteadyClock { step_ms, .. } if *step_ms == 20.0)),
            "{g:?}"
        );
        assert!(g.contains(&Sign::NoEnvironment), "{g:?}");
        assert!(g[0].to_string().contains("exactly 20 ms"), "{}", g[0]);
    }

    #[test]
    fn a_simulated_pilots_key_changes_and_impossible_browsers_are_signs() {
        let mut bot = person("C1", 1);
        for e in &mut bot.episodes {
            // A noisy pilot: its action (and so its keys) can change at every step.
            e.trajectory.keys = (0..e.trajectory.len())
                .map(|i| [0u8, 1, 4, 0, 2][i * 7 % 5])
                .collect();
        }
        let g = &signs(&[bot], &[])[0];
        assert!(
            g.iter().any(|s| matches!(s, Sign::ShortPresses { .. })),
            "{g:?}"
        );
        // A gamepad's episodes are not timed by presses.
        let mut pad = person("C2", 2);
        for e in &mut pad.episodes {
            e.trajectory.keys = (0..e.trajectory.len()).map(|i| (i % 2) as u8).collect();
            e.devices = vec![Device::Gamepad];
        }
        assert!(signs(&[pad], &[])[0].is_empty());
        // A busy laptop's page drew 8.6 and 15 frames a second and was called impossible.
        let mut busy = person("C4", 4);
        busy.environment.as_mut().unwrap().refresh_hz = 8.576;
        assert!(signs(&[busy], &[])[0].is_empty(), "a slow page is no sign");
        for (change, word) in [
            (
                (|e: &mut Environment| e.window_width = 0) as fn(&mut Environment),
                "0 x 720",
            ),
            (|e| e.refresh_hz = f64::NAN, "NaN Hz"),
            (|e| e.backend = "Vulkan".into(), "Vulkan"),
            (
                |e| e.user_agent = "Mozilla/5.0 HeadlessChrome/131".into(),
                "headless",
            ),
        ] {
            let mut s = person("C3", 3);
            change(s.environment.as_mut().unwrap());
            let g = &signs(&[s], &[])[0];
            assert_eq!(g.len(), 1, "{g:?}");
            assert!(g[0].to_string().contains(word), "{}", g[0]);
        }
    }

    /// A bot's 2000-01-01 times passed; so did pieces sent as fast as they were made.
    #[test]
    fn pieces_ahead_of_play_and_a_clock_far_from_the_receivers_are_signs() {
        let mut s = person("D1", 1);
        let ticks: Vec<u64> = s.episodes.iter().map(|e| u64::from(e.length)).collect();
        let start_ms = 1_797_000_000_000u64; // 2026-12-11, near the session's own start
        s.started_at = "2026-12-11T08:00:00Z".into();
        let at = |gap_ms: u64| -> Vec<Arrival> {
            std::iter::once(Arrival {
                received_ms: Some(start_ms),
                ticks: 0,
            })
            .chain(ticks.iter().enumerate().map(|(i, &t)| Arrival {
                received_ms: Some(start_ms + (i as u64 + 1) * gap_ms),
                ticks: t,
            }))
            .collect()
        };
        let slow = at(60_000);
        assert!(signs(std::slice::from_ref(&s), &[&slow])[0].is_empty());
        let fast = at(100);
        let g = &signs(std::slice::from_ref(&s), &[&fast])[0];
        assert!(matches!(g[..], [Sign::TooFast(_)]), "{g:?}");
        s.started_at = "2000-01-01T00:00:00Z".into();
        let g = &signs(&[s], &[&slow])[0];
        assert!(matches!(g[..], [Sign::ClockAway { .. }]), "{g:?}");
    }
}
