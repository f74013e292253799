//! The keyboard, the on-screen buttons and gamepads: each mapped through the one controls
//! table (`game::input`) into the held keys the frame loop reads.
//!
//! Contract: typing in a form field is not flying; keys count only while the driver plays;
//! a lost focus releases every key (keys released meanwhile never send keyup). On a touch
//! screen one button per control stands under the game, labelled (`aria-label`) with what
//! it does; pointer events drive it, so a held finger holds the control, and lifting,
//! cancelling or losing the pointer releases it. A gamepad in the standard mapping is read
//! every frame (the Gamepad API has no events for held buttons).

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::error::PageError;
use super::window;
use sa_game::Keys;
use sa_game::input::{controls, key_for, pad_keys};
use sa_sim::SceneKind;
use sa_study::definition::Device;

/// What the listeners read and change: the page's app implements it (`app.rs`), so this file
/// knows nothing of the app beyond the keys.
pub trait Controlled {
    /// Whether a driver is playing, so that a held control counts.
    fn playing(&self) -> bool;
    /// Whether this part of the study lets the keyboard fly.
    fn keyboard_allowed(&self) -> bool;
    fn scene(&self) -> SceneKind;
    /// The keys held on the keyboard.
    fn keys(&mut self) -> &mut Keys;
    /// The controls held on the on-screen buttons.
    fn touch(&mut self) -> &mut Keys;
}

/// Which devices held a control, since the driver last took them.
#[derive(Clone, Copy, Debug, Default)]
pub struct Devices {
    keyboard: bool,
    gamepad: bool,
    touch: bool,
}

impl Devices {
    /// Notes the devices holding anything this frame.
    pub fn note(&mut self, keyboard: Keys, touch: Keys, pad: Keys) {
        self.keyboard |= keyboard.any();
        self.touch |= touch.any();
        self.gamepad |= pad.any();
    }

    pub fn list(self) -> Vec<Device> {
        [
            (self.keyboard, Device::Keyboard),
            (self.gamepad, Device::Gamepad),
            (self.touch, Device::Touch),
        ]
        .into_iter()
        .filter_map(|(on, d)| on.then_some(d))
        .collect()
    }

    pub fn names(self) -> Vec<&'static str> {
        self.list().into_iter().map(Device::name).collect()
    }

    /// The devices noted so far, forgetting them.
    pub fn take(&mut self) -> Vec<Device> {
        std::mem::take(self).list()
    }
}

/// The keys the first connected gamepad in the standard mapping holds now.
pub fn gamepad_keys(scene: SceneKind) -> Keys {
    let Ok(pads) = window().navigator().get_gamepads() else {
        return Keys::default();
    };
    for pad in pads.iter() {
        let Ok(pad) = pad.dyn_into::<web_sys::Gamepad>() else {
            continue;
        };
        if !pad.connected() || pad.mapping() != web_sys::GamepadMappingType::Standard {
            continue;
        }
        let axes: Vec<f64> = pad.axes().iter().filter_map(|a| a.as_f64()).collect();
        let pressed: Vec<bool> = pad
            .buttons()
            .iter()
            .map(|b| {
                b.dyn_into::<web_sys::GamepadButton>()
                    .is_ok_and(|b| b.pressed())
            })
            .collect();
        return pad_keys(scene, &axes, &pressed);
    }
    Keys::default()
}

/// Whether the device's only pointer is a touch screen (a phone, a tablet).
pub fn touch_only() -> bool {
    let w = window();
    let coarse = w
        .match_media("(any-pointer: fine)")
        .ok()
        .flatten()
        .is_none_or(|m| !m.matches());
    w.navigator().max_touch_points() > 0 && coarse
}

/// The on-screen buttons under the game, one per control of the scene; shown on touch
/// screens only.
pub fn install_touch<A: Controlled + 'static>(
    app: &Rc<RefCell<A>>,
    scene: SceneKind,
) -> Result<(), PageError> {
    let Some(doc) = window().document() else {
        return Ok(());
    };
    let Some(bar) = doc.get_element_by_id("touch") else {
        return Ok(());
    };
    if window().navigator().max_touch_points() == 0 {
        return Ok(());
    }
    for control in controls(scene) {
        let b = doc
            .create_element("button")
            .map_err(|_| PageError::cannot("make a button"))?;
        b.set_text_content(Some(control.label));
        let _ = b.set_attribute("aria-label", control.does);
        let _ = b.set_attribute("type", "button");
        let key = control.key;
        for (event, down) in [
            ("pointerdown", true),
            ("pointerup", false),
            ("pointercancel", false),
            ("lostpointercapture", false),
        ] {
            let app = app.clone();
            let target = b.clone();
            let cb = Closure::<dyn FnMut(web_sys::PointerEvent)>::new(
                move |e: web_sys::PointerEvent| {
                    e.prevent_default();
                    if down {
                        let _ = target.set_pointer_capture(e.pointer_id());
                    }
                    let mut a = app.borrow_mut();
                    let held = down && a.playing();
                    a.touch().set(key, held);
                },
            );
            b.add_event_listener_with_callback(event, cb.as_ref().unchecked_ref())
                .map_err(|_| PageError::cannot("listen to a button"))?;
            cb.forget();
        }
        let _ = bar.append_child(&b);
    }
    let _ = bar.class_list().remove_1("hidden");
    Ok(())
}

pub fn install<A: Controlled + 'static>(app: &Rc<RefCell<A>>) -> Result<(), PageError> {
    let w = window();
    for (event, down) in [("keydown", true), ("keyup", false)] {
        let app = app.clone();
        let cb =
            Closure::<dyn FnMut(web_sys::KeyboardEvent)>::new(move |e: web_sys::KeyboardEvent| {
                if let Some(t) = e
                    .target()
                    .and_then(|t| t.dyn_into::<web_sys::HtmlElement>().ok())
                    && matches!(t.tag_name().as_str(), "INPUT" | "SELECT" | "TEXTAREA")
                {
                    return;
                }
                let mut a = app.borrow_mut();
                if !a.playing() || !a.keyboard_allowed() {
                    *a.keys() = Keys::default();
                    return;
                }
                if let Some(key) = key_for(a.scene(), &e.code()) {
                    a.keys().set(key, down);
                    e.prevent_default();
                }
            });
        w.add_event_listener_with_callback(event, cb.as_ref().unchecked_ref())
            .map_err(|_| PageError::cannot("listen to the keyboard"))?;
        cb.forget();
    }
    let app2 = app.clone();
    let blur = Closure::<dyn FnMut()>::new(move || {
        *app2.borrow_mut().keys() = Keys::default();
    });
    w.add_event_listener_with_callback("blur", blur.as_ref().unchecked_ref())
        .map_err(|_| PageError::cannot("listen to blur"))?;
    blur.forget();
    Ok(())
}
