//! The keyboard: key events mapped through the one controls table (`game::input`) into the
//! held keys the frame loop reads.
//!
//! Contract: typing in a form field is not flying; keys count only while the driver plays;
//! a lost focus releases every key (keys released meanwhile never send keyup).

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::app::App;
use super::window;
use crate::game::Keys;
use crate::game::input::key_for;

pub fn install(app: &Rc<RefCell<App>>) -> Result<(), String> {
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
                if !a.playing() {
                    a.ctx.keys = Keys::default();
                    return;
                }
                if let Some(key) = key_for(a.ctx.game.scene, &e.code()) {
                    a.ctx.keys.set(key, down);
                    e.prevent_default();
                }
            });
        w.add_event_listener_with_callback(event, cb.as_ref().unchecked_ref())
            .map_err(|_| "cannot listen to the keyboard")?;
        cb.forget();
    }
    let app2 = app.clone();
    let blur = Closure::<dyn FnMut()>::new(move || {
        app2.borrow_mut().ctx.keys = Keys::default();
    });
    w.add_event_listener_with_callback("blur", blur.as_ref().unchecked_ref())
        .map_err(|_| "cannot listen to blur")?;
    blur.forget();
    Ok(())
}
