//! The one controls table: which key does what in each scene, the held keys as the game
//! reads them, and the paper's rule turning them into the human pilot's action and alpha.
//!
//! Contract: the page's key handler ([`key_for`]), the pilot's action ([`human_action`]) and
//! every help text ([`help_text`]) read [`controls`], so a key cannot do one thing and be
//! described as another.

use serde::Serialize;

use sa_sim::SceneKind;

/// A control the person can hold.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Key {
    Left,
    Right,
    Up,
    Down,
    /// "Keep doing what you do": shares control at the configured alpha without steering.
    Noop,
    YawLeft,
    YawRight,
}

/// A gamepad input in the Gamepad API's standard mapping.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pad {
    /// `buttons[i].pressed`.
    Button(usize),
    /// `axes[i]` past -0.5 (left, or up on a stick).
    AxisNeg(usize),
    /// `axes[i]` past +0.5 (right, or down on a stick).
    AxisPos(usize),
}

/// How far a stick must be pushed to count as held.
pub const STICK_THRESHOLD: f64 = 0.5;

/// One row of the controls table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Control {
    /// `KeyboardEvent.code`.
    pub code: &'static str,
    /// What the help text shows for the key.
    pub label: &'static str,
    pub key: Key,
    /// What it does, in the participant's words (also the on-screen button's `aria-label`).
    pub does: &'static str,
    /// The gamepad inputs that hold it.
    pub pad: &'static [Pad],
}

const fn c(
    code: &'static str,
    label: &'static str,
    key: Key,
    does: &'static str,
    pad: &'static [Pad],
) -> Control {
    Control {
        code,
        label,
        key,
        does,
        pad,
    }
}

/// What the explicit no-op key does, in both scenes.
const KEEP_GOING: &str = "“keep doing what you do” (shares control without steering)";

// Gamepads (standard mapping): the left stick or the d-pad's left and right (14, 15) steer,
// d-pad up (12) or A (0) fires the main engine, d-pad down (13) is the explicit no-op.
const LANDER: [Control; 4] = [
    c(
        "ArrowLeft",
        "←",
        Key::Left,
        "steer left",
        &[Pad::Button(14), Pad::AxisNeg(0)],
    ),
    c(
        "ArrowRight",
        "→",
        Key::Right,
        "steer right",
        &[Pad::Button(15), Pad::AxisPos(0)],
    ),
    c(
        "ArrowUp",
        "↑",
        Key::Up,
        "main engine",
        &[Pad::Button(12), Pad::Button(0)],
    ),
    c("ArrowDown", "↓", Key::Noop, KEEP_GOING, &[Pad::Button(13)]),
];

// The quadrotor: the left stick or the d-pad moves (up: forward), the bumpers (4, 5) turn,
// B (1) descends, A (0) is the explicit no-op.
const QUADROTOR: [Control; 7] = [
    c(
        "ArrowLeft",
        "←",
        Key::Left,
        "move left",
        &[Pad::Button(14), Pad::AxisNeg(0)],
    ),
    c(
        "ArrowRight",
        "→",
        Key::Right,
        "move right",
        &[Pad::Button(15), Pad::AxisPos(0)],
    ),
    c(
        "ArrowUp",
        "↑",
        Key::Up,
        "move forward",
        &[Pad::Button(12), Pad::AxisNeg(1)],
    ),
    c(
        "ArrowDown",
        "↓",
        Key::Down,
        "descend",
        &[Pad::Button(13), Pad::Button(1)],
    ),
    c("KeyQ", "Q", Key::YawLeft, "turn left", &[Pad::Button(4)]),
    c("KeyE", "E", Key::YawRight, "turn right", &[Pad::Button(5)]),
    c("Space", "Space", Key::Noop, KEEP_GOING, &[Pad::Button(0)]),
];

/// The scene's controls, in the order the help text lists them.
pub fn controls(scene: SceneKind) -> &'static [Control] {
    match scene {
        SceneKind::Lander => &LANDER,
        SceneKind::Quadrotor => &QUADROTOR,
    }
}

/// The keys a gamepad holds in this scene, from its `axes` and its buttons' `pressed`
/// (standard mapping), through the same table as the keyboard.
pub fn pad_keys(scene: SceneKind, axes: &[f64], pressed: &[bool]) -> Keys {
    let mut keys = Keys::default();
    for control in controls(scene) {
        let held = control.pad.iter().any(|p| match *p {
            Pad::Button(i) => pressed.get(i).copied().unwrap_or(false),
            Pad::AxisNeg(i) => axes.get(i).is_some_and(|a| *a < -STICK_THRESHOLD),
            Pad::AxisPos(i) => axes.get(i).is_some_and(|a| *a > STICK_THRESHOLD),
        });
        if held {
            keys.set(control.key, true);
        }
    }
    keys
}

/// The key a `KeyboardEvent.code` is in this scene, if any.
pub fn key_for(scene: SceneKind, code: &str) -> Option<Key> {
    controls(scene)
        .iter()
        .find(|c| c.code == code)
        .map(|c| c.key)
}

/// "← steer left · → steer right · ...": the help text of the page and the study cards.
pub fn help_text(scene: SceneKind) -> String {
    controls(scene)
        .iter()
        .map(|c| format!("{} {}", c.label, c.does))
        .collect::<Vec<_>>()
        .join(" · ")
}

/// The controls line where the copilot is called `copilot` (a study's name for it), or
/// where there is none (a block flown alone): there the explicit no-op key, which only
/// speaks to a copilot, is left out.
pub fn help_text_with(scene: SceneKind, copilot: Option<&str>) -> String {
    controls(scene)
        .iter()
        .filter_map(|c| match (c.key, copilot) {
            (Key::Noop, None) => None,
            (Key::Noop, Some(name)) => Some(format!(
                "{} “keep doing what you do” (the {name} goes on without your steering)",
                c.label
            )),
            _ => Some(format!("{} {}", c.label, c.does)),
        })
        .collect::<Vec<_>>()
        .join(" · ")
}

/// Keys held this frame, already mapped to the scene's controls.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Keys {
    pub left: bool,
    pub right: bool,
    pub up: bool,
    pub down: bool,
    /// The explicit no-op key.
    pub noop: bool,
    /// Quadrotor yaw keys.
    pub yaw_left: bool,
    pub yaw_right: bool,
}

impl Keys {
    pub fn set(&mut self, key: Key, down: bool) {
        *match key {
            Key::Left => &mut self.left,
            Key::Right => &mut self.right,
            Key::Up => &mut self.up,
            Key::Down => &mut self.down,
            Key::Noop => &mut self.noop,
            Key::YawLeft => &mut self.yaw_left,
            Key::YawRight => &mut self.yaw_right,
        } = down;
    }

    /// The keys as the bits a study record stores: 1 left, 2 right, 4 up, 8 down,
    /// 16 explicit no-op, 32 yaw left, 64 yaw right.
    pub fn bits(self) -> u8 {
        u8::from(self.left)
            | u8::from(self.right) << 1
            | u8::from(self.up) << 2
            | u8::from(self.down) << 3
            | u8::from(self.noop) << 4
            | u8::from(self.yaw_left) << 5
            | u8::from(self.yaw_right) << 6
    }

    /// The keys a study record's bits stand for (the inverse of [`Keys::bits`]; bit 7 is
    /// unused and ignored).
    pub fn from_bits(b: u8) -> Keys {
        let on = |i: u8| b & (1 << i) != 0;
        Keys {
            left: on(0),
            right: on(1),
            up: on(2),
            down: on(3),
            noop: on(4),
            yaw_left: on(5),
            yaw_right: on(6),
        }
    }

    pub fn any(self) -> bool {
        self.bits() != 0
    }

    /// The keys held by either (the keyboard, the on-screen buttons and a gamepad at once).
    pub fn or(self, other: Keys) -> Keys {
        Keys {
            left: self.left || other.left,
            right: self.right || other.right,
            up: self.up || other.up,
            down: self.down || other.down,
            noop: self.noop || other.noop,
            yaw_left: self.yaw_left || other.yaw_left,
            yaw_right: self.yaw_right || other.yaw_right,
        }
    }
}

/// The human pilot's action and the alpha it is shared at, by the paper's rules: with no key
/// held the copilot flies alone (alpha 0); a held control key or the explicit no-op key is
/// shared at the configured alpha.
pub fn human_action(scene: SceneKind, keys: Keys, alpha: f32) -> (usize, f32) {
    let spec = scene.spec();
    if !keys.any() {
        return (spec.noop, 0.0);
    }
    let components = match scene {
        SceneKind::Lander => {
            let steer = match (keys.left, keys.right) {
                (true, false) => 0,
                (false, true) => 2,
                _ => 1,
            };
            [steer, u8::from(keys.up)]
        }
        SceneKind::Quadrotor => {
            // Arrows move in the drone's frame, Down descends; yaw on its own keys.
            let mv = if keys.left {
                0
            } else if keys.right {
                1
            } else if keys.up {
                2
            } else if keys.down {
                4
            } else {
                5
            };
            let yaw = match (keys.yaw_right, keys.yaw_left) {
                (true, false) => 0,
                (false, true) => 1,
                _ => 2,
            };
            [mv, yaw]
        }
    };
    (spec.actions.find(&components).unwrap_or(spec.noop), alpha)
}

/// The keys a person holds for `action` (what a simulated participant presses): the inverse
/// of [`human_action`] for every action the keys can give. The no-op is the explicit no-op
/// key, so control stays shared at the study's alpha (holding nothing is the caller's other
/// choice). An action no key gives (the quadrotor's backward move) is held as the keys of
/// the same action without it.
pub fn keys_for_action(scene: SceneKind, action: usize) -> Keys {
    let spec = scene.spec();
    let c = spec.actions.components(action);
    let mut k = Keys::default();
    match scene {
        SceneKind::Lander => {
            k.left = c[0] == 0;
            k.right = c[0] == 2;
            k.up = c[1] == 1;
        }
        SceneKind::Quadrotor => {
            k.left = c[0] == 0;
            k.right = c[0] == 1;
            k.up = c[0] == 2;
            k.down = c[0] == 4;
            k.yaw_right = c[1] == 0;
            k.yaw_left = c[1] == 1;
        }
    }
    if !k.any() {
        k.noop = true;
    }
    k
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A simulated participant presses keys; the page turns them back into the action it
    /// meant, for every action a key can give.
    #[test]
    fn the_keys_for_an_action_give_that_action_back() {
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            let spec = scene.spec();
            let mut reachable = 0;
            for a in 0..spec.actions.len() {
                let k = keys_for_action(scene, a);
                assert!(k.any(), "{scene:?} action {a} holds a key");
                let (back, alpha) = human_action(scene, k, 0.5);
                assert_eq!(alpha, 0.5, "a held key shares at the study's alpha");
                if back == a {
                    reachable += 1;
                } else {
                    // Only the quadrotor's backward move has no key.
                    assert_eq!(scene, SceneKind::Quadrotor);
                    assert_eq!(spec.actions.components(a)[0], 3, "action {a}");
                }
            }
            let expected = match scene {
                SceneKind::Lander => spec.actions.len(),
                SceneKind::Quadrotor => spec.actions.len() - 3,
            };
            assert_eq!(reachable, expected, "{scene:?}");
        }
    }

    /// The page once had no gamepad: it reads one through this table, in the standard
    /// mapping, so a pad button and the key it stands for are one control.
    #[test]
    fn a_gamepad_holds_the_lander_controls_of_the_standard_mapping() {
        let mut pressed = vec![false; 17];
        let keys = |axes: &[f64], pressed: &[bool]| pad_keys(SceneKind::Lander, axes, pressed);
        assert_eq!(keys(&[0.0, 0.0], &pressed), Keys::default());
        assert!(keys(&[-0.9, 0.0], &pressed).left, "the left stick steers");
        assert!(
            !keys(&[-0.3, 0.0], &pressed).left,
            "a resting stick holds nothing"
        );
        pressed[15] = true;
        assert!(keys(&[0.0, 0.0], &pressed).right, "d-pad right steers");
        pressed[15] = false;
        for b in [12, 0] {
            pressed[b] = true;
            assert!(keys(&[], &pressed).up, "button {b} fires the main engine");
            pressed[b] = false;
        }
        pressed[13] = true;
        let k = keys(&[], &pressed);
        assert!(k.noop && !k.up, "d-pad down is the explicit no-op");
        // The pilot action a pad gives is the one the same keys give.
        assert_eq!(
            human_action(SceneKind::Lander, k, 0.6),
            human_action(SceneKind::Lander, held(&[Key::Noop]), 0.6)
        );
        assert_eq!(keys(&[], &[]), Keys::default(), "a pad with no buttons");
    }

    #[test]
    fn every_control_has_a_gamepad_input_and_keys_combine() {
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            for c in controls(scene) {
                assert!(
                    !c.pad.is_empty(),
                    "{scene:?}: {} has no gamepad input",
                    c.code
                );
            }
        }
        let a = held(&[Key::Left]);
        let b = held(&[Key::Up]);
        assert_eq!(a.or(b), held(&[Key::Left, Key::Up]));
    }

    fn held(keys: &[Key]) -> Keys {
        let mut k = Keys::default();
        for &key in keys {
            k.set(key, true);
        }
        k
    }

    #[test]
    fn no_key_means_alpha_zero_and_a_key_the_configured_alpha() {
        let noop = SceneKind::Lander.spec().noop;
        let lander = |k: &[Key]| human_action(SceneKind::Lander, held(k), 0.6);
        assert_eq!(lander(&[]), (noop, 0.0));
        assert_eq!(lander(&[Key::Up]), (4, 0.6));
        assert_eq!(lander(&[Key::Noop]), (noop, 0.6));
        assert_eq!(lander(&[Key::Left, Key::Up]), (3, 0.6));
    }

    #[test]
    fn every_key_of_the_table_is_handled_and_described() {
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            let help = help_text(scene);
            for c in controls(scene) {
                assert_eq!(key_for(scene, c.code), Some(c.key));
                assert!(help.contains(c.label) && help.contains(c.does), "{help}");
                // A held key is shared at the configured alpha, whatever it is.
                let (a, alpha) = human_action(scene, held(&[c.key]), 0.5);
                assert!(a < scene.spec().actions.len());
                assert_eq!(alpha, 0.5);
            }
            assert_eq!(key_for(scene, "KeyZ"), None);
        }
        assert_eq!(key_for(SceneKind::Lander, "KeyQ"), None);
        // A study's block flown alone was told its ↓ "shares control without steering".
        let alone = help_text_with(SceneKind::Lander, None);
        assert!(
            !alone.contains('↓') && alone.contains("main engine"),
            "{alone}"
        );
        let named = help_text_with(SceneKind::Lander, Some("assistant"));
        assert!(
            named.contains("↓") && named.contains("the assistant goes on"),
            "{named}"
        );
    }

    #[test]
    fn key_bits_are_the_schema_s() {
        assert_eq!(held(&[Key::Left]).bits(), 1);
        assert_eq!(held(&[Key::Noop, Key::YawRight]).bits(), 16 | 64);
    }
}
