//! Small helpers over the page's HTML: text, messages, buttons, file pickers, downloads.
//!
//! Contract: every element the game touches has an id in `web/index.html`; a missing one is
//! a [`PageError`], never a panic.

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::error::PageError;
use sa_agent::sharing::SharingRule;
use sa_sim::{Preset, SceneKind};

fn document() -> Option<web_sys::Document> {
    web_sys::window()?.document()
}

pub fn by_id(id: &str) -> Result<web_sys::Element, PageError> {
    document()
        .and_then(|d| d.get_element_by_id(id))
        .ok_or_else(|| PageError::NoElement(id.to_string()))
}

pub fn set_text(id: &str, text: &str) {
    if let Ok(e) = by_id(id)
        && e.text_content().as_deref() != Some(text)
    {
        e.set_text_content(Some(text));
    }
}

/// Replaces the loading text (or the game) with a readable error.
pub fn show_fatal(text: &str) {
    web_sys::console::error_1(&JsValue::from_str(text));
    if let Ok(e) = by_id("loading") {
        e.set_text_content(Some(text));
        let _ = e.class_list().add_1("fatal");
        let _ = e.set_attribute("style", "display:block");
    }
}

/// Hides the loading text once the game runs.
pub fn loaded() {
    if let Ok(e) = by_id("loading") {
        let _ = e.set_attribute("style", "display:none");
    }
    if let Ok(e) = by_id("app") {
        let _ = e.class_list().add_1("ready");
    }
}

/// Hides the loading text for a page without the game (the researcher page).
pub fn loaded_plain() {
    if let Ok(e) = by_id("loading") {
        let _ = e.set_attribute("style", "display:none");
    }
}

pub fn message(text: &str) {
    if let Ok(e) = by_id("message") {
        e.set_text_content(Some(text));
        let _ = e.class_list().remove_1("error");
    }
}

pub fn error(text: &str) {
    web_sys::console::warn_1(&JsValue::from_str(text));
    if let Ok(e) = by_id("message") {
        e.set_text_content(Some(text));
        let _ = e.class_list().add_1("error");
    }
}

pub fn on_click(id: &str, f: impl FnMut() + 'static) -> Result<(), PageError> {
    let cb = Closure::<dyn FnMut()>::new(f);
    by_id(id)?
        .add_event_listener_with_callback("click", cb.as_ref().unchecked_ref())
        .map_err(|_| PageError::cannot(format!("listen to #{id}")))?;
    cb.forget();
    Ok(())
}

/// Calls `f` with the names and bytes of the files picked in the `<input type=file>` `id`.
pub fn on_files(id: &str, f: impl Fn(Vec<(String, Vec<u8>)>) + 'static) -> Result<(), PageError> {
    let input: web_sys::HtmlInputElement =
        by_id(id)?.dyn_into().map_err(|_| wrong(id, "an input"))?;
    let f = std::rc::Rc::new(f);
    let input2 = input.clone();
    let cb = Closure::<dyn FnMut()>::new(move || {
        let Some(list) = input2.files() else { return };
        let files: Vec<web_sys::File> = (0..list.length()).filter_map(|i| list.get(i)).collect();
        let f = f.clone();
        let input3 = input2.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let mut out = Vec::new();
            for file in files {
                match wasm_bindgen_futures::JsFuture::from(file.array_buffer()).await {
                    Ok(buf) => out.push((file.name(), js_sys::Uint8Array::new(&buf).to_vec())),
                    Err(_) => {
                        error(&format!("{} could not be read.", file.name()));
                        return;
                    }
                }
            }
            // Picking the same file again must fire `change` again.
            input3.set_value("");
            f(out);
        });
    });
    input
        .add_event_listener_with_callback("change", cb.as_ref().unchecked_ref())
        .map_err(|_| PageError::cannot(format!("listen to #{id}")))?;
    cb.forget();
    Ok(())
}

pub fn wrong(id: &str, kind: &'static str) -> PageError {
    PageError::WrongElement {
        id: id.to_string(),
        kind,
    }
}

/// Offers `bytes` as a download named `name`.
pub fn download(name: &str, bytes: &[u8], mime: &str) {
    let run = || -> Option<()> {
        let array = js_sys::Uint8Array::from(bytes);
        let parts = js_sys::Array::of1(&array);
        let opts = web_sys::BlobPropertyBag::new();
        opts.set_type(mime);
        let blob = web_sys::Blob::new_with_u8_array_sequence_and_options(&parts, &opts).ok()?;
        let url = web_sys::Url::create_object_url_with_blob(&blob).ok()?;
        let a: web_sys::HtmlAnchorElement =
            document()?.create_element("a").ok()?.dyn_into().ok()?;
        a.set_href(&url);
        a.set_download(name);
        a.click();
        let _ = web_sys::Url::revoke_object_url(&url);
        Some(())
    };
    if run().is_none() {
        error(&format!("{name} could not be offered for download."));
    }
}

/// Fills the settings form from the current settings; changing it reloads the page with the
/// new URL parameters (the one place settings come from).
pub fn init_controls(
    scene: SceneKind,
    preset: Preset,
    mode: &str,
    alpha: f32,
    seed: u64,
    assist: sa_agent::sharing::SharingRule,
) -> Result<(), PageError> {
    let select = |id: &str| -> Result<web_sys::HtmlSelectElement, PageError> {
        by_id(id)?.dyn_into().map_err(|_| wrong(id, "a select"))
    };
    let input = |id: &str| -> Result<web_sys::HtmlInputElement, PageError> {
        by_id(id)?.dyn_into().map_err(|_| wrong(id, "an input"))
    };
    select("scene")?.set_value(scene.name());
    select("mode")?.set_value(mode);
    select("preset")?.set_value(preset.name());
    input("alpha")?.set_value(&format!("{alpha}"));
    // The form offers the paper's rule, intervention's chosen variant and the diffusion rules
    // at their chosen levels; a link's other variant shows as the nearest of those.
    select("assist")?.set_value(match assist {
        SharingRule::Diffusion(d) if d.ida => "ida",
        SharingRule::Diffusion(_) => "diffusion",
        SharingRule::Intervention(_) => "intervention-goal-average",
        _ => "equation3",
    });
    input("seed")?.set_value(&seed.to_string());
    set_text("bindings", &sa_game::input::help_text(scene));
    on_click("apply", move || {
        let get = |id: &str| -> String {
            by_id(id)
                .ok()
                .and_then(|e| {
                    e.clone()
                        .dyn_into::<web_sys::HtmlSelectElement>()
                        .map(|s| s.value())
                        .or_else(|_| e.dyn_into::<web_sys::HtmlInputElement>().map(|i| i.value()))
                        .ok()
                })
                .unwrap_or_default()
        };
        let Ok(params) = web_sys::UrlSearchParams::new() else {
            return;
        };
        for id in ["scene", "preset", "mode", "alpha", "seed"] {
            params.set(id, &get(id));
        }
        // Intervention takes no alpha (a link with both is refused); the paper's rule is the
        // preset's default and needs no parameter.
        let assist = get("assist");
        if assist.starts_with("intervention") {
            params.set("assist", &assist);
            params.delete("alpha");
        }
        if let Some(w) = web_sys::window() {
            let _ = w.location().set_search(&String::from(params.to_string()));
        }
    })
}

/// Resolves after `ms` milliseconds, yielding to the browser's event loop meanwhile.
pub async fn sleep_ms(ms: i32) {
    let p = js_sys::Promise::new(&mut |resolve, _| {
        if let Some(w) = web_sys::window() {
            let _ = w.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, ms);
        }
    });
    let _ = wasm_bindgen_futures::JsFuture::from(p).await;
}
