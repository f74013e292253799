//! The JSON-lines driver: Python and other tools drive a scene over stdin/stdout (`sa drive`),
//! one request per line.
//!
//! Contract: one request object per line in, one response object per line out, in order.
//! Every response has `"ok"`; a failed request answers `{"ok": false, "error": "..."}` naming
//! what was wrong and leaves the driver exactly as it was. Requests:
//!
//! - `{"cmd": "make", "scene": "lander", "config": {...}}` picks the scene and its config
//!   (the fields of `LanderConfig` / `QuadrotorConfig`; omitted ones keep their defaults).
//! - `{"cmd": "reset", "seed": 0}`; the lander also takes `"push": [fx, fy]` and
//!   `"pad_chunk": k` to pin what the seed would draw.
//! - `{"cmd": "step", "action": 2}`
//! - `{"cmd": "info"}`: scene, observation size, action names.
//! - `{"cmd": "view"}`: the scene's drawable state (lander hull and leg poses, terrain, pad).
//!
//! Reset and step answer `obs`, `reward` (`general`, `feedback`, `goal_shaping`), `outcome`
//! (null while running), `goal` (the private information) and `steps`.

use serde::Deserialize;
use serde_json::{Value, json};

use crate::lander::{Pose2, ResetOptions};
use crate::{Env, Lander, LanderConfig, Quadrotor, QuadrotorConfig, Reward, SceneKind, SceneView};

#[derive(Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case", deny_unknown_fields)]
enum Request {
    Make {
        scene: String,
        #[serde(default)]
        config: Option<Value>,
    },
    Reset {
        seed: u64,
        #[serde(default)]
        push: Option<[f32; 2]>,
        #[serde(default)]
        pad_chunk: Option<u32>,
    },
    Step {
        action: i64,
    },
    Info,
    View,
}

enum Scene {
    Lander(Box<Lander>),
    Quadrotor(Quadrotor),
}

impl Scene {
    fn env(&self) -> &dyn Env {
        match self {
            Scene::Lander(l) => l.as_ref(),
            Scene::Quadrotor(q) => q,
        }
    }
    fn env_mut(&mut self) -> &mut dyn Env {
        match self {
            Scene::Lander(l) => l.as_mut(),
            Scene::Quadrotor(q) => q,
        }
    }
}

/// One protocol session: the scene being driven and whether it has been reset.
pub struct Driver {
    scene: Scene,
    started: bool,
}

impl Default for Driver {
    fn default() -> Self {
        Driver {
            scene: Scene::Lander(Box::new(Lander::new(LanderConfig::default()))),
            started: false,
        }
    }
}

fn reward_json(r: &Reward) -> Value {
    json!({"general": r.general, "feedback": r.feedback, "goal_shaping": r.goal_shaping})
}

fn pose_json(p: &Pose2) -> Value {
    json!({"x": p.x, "y": p.y, "angle": p.angle})
}

fn view_json(view: &SceneView) -> Value {
    match view {
        SceneView::Lander(v) => json!({
            "ok": true, "scene": "lander", "hull": pose_json(&v.hull),
            "legs": [pose_json(&v.legs[0]), pose_json(&v.legs[1])],
            "leg_contact": v.leg_contact, "pad_x": v.pad_x, "pad_y": v.pad_y,
            "terrain": v.terrain, "steps": v.steps,
        }),
        SceneView::Quadrotor(v) => json!({
            "ok": true, "scene": "quadrotor", "pos": v.pos, "yaw": v.yaw, "pad": v.pad,
            "target": v.target, "steps": v.steps,
        }),
    }
}

/// The largest reset push accepted, in newtons (Gymnasium's random one is at most 1000).
const MAX_PUSH: f32 = 100_000.0;
/// Error messages quote the bad input; they are cut to this many characters.
const MAX_ERROR_CHARS: usize = 300;

fn error(msg: impl Into<String>) -> Value {
    let msg: String = msg.into();
    let msg = match msg.char_indices().nth(MAX_ERROR_CHARS) {
        Some((cut, _)) => format!("{}… (cut)", &msg[..cut]),
        None => msg,
    };
    json!({"ok": false, "error": msg})
}

/// Why a request was refused: the reply's `error` text, which is this protocol's whole
/// error channel (a client reads it as it reads any other field).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
struct Refused(String);

impl From<String> for Refused {
    fn from(s: String) -> Self {
        Refused(s)
    }
}

impl From<&str> for Refused {
    fn from(s: &str) -> Self {
        Refused(s.to_string())
    }
}

impl Driver {
    /// Handles one request line as raw bytes: a line that is not UTF-8 is answered with an
    /// error and the driver goes on.
    pub fn handle_bytes(&mut self, line: &[u8]) -> String {
        match std::str::from_utf8(line) {
            Ok(text) => self.handle(text),
            Err(e) => error(format!("the line is not UTF-8 ({e})")).to_string(),
        }
    }

    /// Handles one request line and returns the response line (without the newline).
    pub fn handle(&mut self, line: &str) -> String {
        let response = match serde_json::from_str::<Request>(line) {
            Err(e) => error(format!("malformed request: {e}")),
            Ok(req) => self.dispatch(req).unwrap_or_else(|Refused(why)| error(why)),
        };
        response.to_string()
    }

    /// The reply to a request, or the refusal the reply's `error` carries.
    fn dispatch(&mut self, req: Request) -> Result<Value, Refused> {
        match req {
            Request::Make { scene, config } => {
                let kind: SceneKind = scene
                    .parse()
                    .map_err(|e: super::UnknownScene| e.to_string())?;
                let config = config.unwrap_or_else(|| json!({}));
                self.scene = match kind {
                    SceneKind::Lander => {
                        let cfg: LanderConfig = serde_json::from_value(config)
                            .map_err(|e| format!("bad lander config: {e}"))?;
                        cfg.check().map_err(|e| format!("bad lander config: {e}"))?;
                        Scene::Lander(Box::new(Lander::new(cfg)))
                    }
                    SceneKind::Quadrotor => {
                        let cfg: QuadrotorConfig = serde_json::from_value(config)
                            .map_err(|e| format!("bad quadrotor config: {e}"))?;
                        cfg.check()
                            .map_err(|e| format!("bad quadrotor config: {e}"))?;
                        Scene::Quadrotor(Quadrotor::new(cfg))
                    }
                };
                self.started = false;
                Ok(self.info())
            }
            Request::Reset {
                seed,
                push,
                pad_chunk,
            } => {
                let obs = match &mut self.scene {
                    Scene::Lander(l) => {
                        if let Some(k) = pad_chunk
                            && !(1..=9).contains(&k)
                        {
                            return Err(format!("pad_chunk must be in 1..=9, got {k}").into());
                        }
                        // An f64 beyond f32's range arrives here as infinity.
                        if let Some(p) = push
                            && p.iter().any(|v| !v.is_finite() || v.abs() > MAX_PUSH)
                        {
                            return Err(format!(
                                "push must be finite and within {MAX_PUSH} N, got {p:?}"
                            )
                            .into());
                        }
                        l.reset_with(seed, ResetOptions { push, pad_chunk })
                    }
                    Scene::Quadrotor(q) => {
                        if push.is_some() || pad_chunk.is_some() {
                            return Err("push and pad_chunk apply to the lander only".into());
                        }
                        q.reset(seed)
                    }
                };
                self.started = true;
                let env = self.scene.env();
                Ok(json!({
                    "ok": true, "obs": obs, "reward": reward_json(&Reward::default()),
                    "outcome": null, "goal": env.goal(), "steps": env.steps(),
                }))
            }
            Request::Step { action } => {
                if !self.started {
                    return Err(
                        "step before reset: send {\"cmd\":\"reset\",\"seed\":N} first".into(),
                    );
                }
                let n = self.scene.env().action_space().len();
                if action < 0 || action as usize >= n {
                    return Err(format!("action {action} out of range 0..{n}").into());
                }
                let env = self.scene.env_mut();
                let step = env.step(action as usize);
                Ok(json!({
                    "ok": true, "obs": step.obs, "reward": reward_json(&step.reward),
                    "outcome": step.outcome.map(|o| o.name()), "goal": env.goal(),
                    "steps": env.steps(),
                }))
            }
            Request::Info => Ok(self.info()),
            Request::View => Ok(view_json(&self.scene.env().view())),
        }
    }

    fn info(&self) -> Value {
        let env = self.scene.env();
        let space = env.action_space();
        let actions: Vec<String> = (0..space.len()).map(|a| space.describe(a)).collect();
        json!({
            "ok": true, "scene": env.kind().name(), "obs_dim": env.obs_dim(),
            "goal_dim": env.goal_dim(), "actions": actions, "noop": env.noop_action(),
            "fps": env.fps(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ok(v: &str) -> Value {
        let v: Value = serde_json::from_str(v).unwrap();
        assert_eq!(v["ok"], true, "{v}");
        v
    }

    fn err(v: &str) -> String {
        let v: Value = serde_json::from_str(v).unwrap();
        assert_eq!(v["ok"], false, "{v}");
        v["error"].as_str().unwrap().to_string()
    }

    #[test]
    fn reset_then_step_returns_reward_parts() {
        let mut s = Driver::default();
        let r = ok(&s.handle(r#"{"cmd":"reset","seed":3}"#));
        assert_eq!(r["obs"].as_array().unwrap().len(), 8);
        let r = ok(&s.handle(r#"{"cmd":"step","action":4}"#));
        assert!(r["reward"]["general"].is_number());
        assert!(r["outcome"].is_null());
        assert_eq!(r["steps"], 1);
    }

    #[test]
    fn bad_requests_name_what_was_wrong_and_change_nothing() {
        let mut s = Driver::default();
        assert!(err(&s.handle("not json")).contains("malformed"));
        assert!(err(&s.handle(r#"{"cmd":"step","action":1}"#)).contains("before reset"));
        ok(&s.handle(r#"{"cmd":"reset","seed":1}"#));
        let before = ok(&s.handle(r#"{"cmd":"info"}"#));
        assert!(err(&s.handle(r#"{"cmd":"step","action":6}"#)).contains("out of range"));
        assert!(err(&s.handle(r#"{"cmd":"step","action":-1}"#)).contains("out of range"));
        assert!(err(&s.handle(r#"{"cmd":"fly"}"#)).contains("malformed"));
        assert!(err(&s.handle(r#"{"cmd":"make","scene":"moon"}"#)).contains("unknown scene"));
        assert!(
            err(&s.handle(r#"{"cmd":"make","scene":"lander","config":{"gravity":3}}"#))
                .contains("bad lander config")
        );
        assert!(err(&s.handle(r#"{"cmd":"reset","seed":1,"pad_chunk":12}"#)).contains("1..=9"));
        assert_eq!(ok(&s.handle(r#"{"cmd":"info"}"#)), before);
        // The episode survived the bad lines.
        let r = ok(&s.handle(r#"{"cmd":"step","action":1}"#));
        assert_eq!(r["steps"], 1);
    }

    #[test]
    fn make_switches_scene() {
        let mut s = Driver::default();
        let info = ok(&s.handle(r#"{"cmd":"make","scene":"quadrotor"}"#));
        assert_eq!(info["actions"].as_array().unwrap().len(), 18);
        let info = ok(&s.handle(r#"{"cmd":"make","scene":"lander","config":{"task":"gym"}}"#));
        assert_eq!(info["actions"].as_array().unwrap().len(), 4);
    }

    /// A non-UTF-8 line once ended the session, a solver count of u32::MAX hung it, an f32
    /// overflow in the push froze the lander, and a long bad name was echoed whole.
    #[test]
    fn hostile_lines_are_answered_and_the_driver_goes_on() {
        let mut d = Driver::default();
        assert!(err(&d.handle_bytes(b"{\"cmd\": \"info\"}\xff")).contains("UTF-8"));
        let e = err(&d.handle(
            r#"{"cmd":"make","scene":"lander","config":{"solver_iterations":4294967295}}"#,
        ));
        assert!(e.contains("solver_iterations"), "{e}");
        ok(&d.handle(r#"{"cmd":"make","scene":"lander"}"#));
        let e = err(&d.handle(r#"{"cmd":"reset","seed":1,"push":[1e39,0]}"#));
        assert!(e.contains("push"), "{e}");
        let long = format!(r#"{{"cmd":"make","scene":"{}"}}"#, "x".repeat(1_000_000));
        let e = err(&d.handle(&long));
        assert!(e.chars().count() < 400, "{} characters", e.len());
        let e = err(&d.handle(r#"{"cmd":"make","scene":"quadrotor","config":{"max_steps":0}}"#));
        assert!(e.contains("max_steps"), "{e}");
        ok(&d.handle(r#"{"cmd":"reset","seed":1}"#));
        ok(&d.handle(r#"{"cmd":"step","action":1}"#));
    }
}
