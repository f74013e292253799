//! The completion screen's upload to the study's receiver (when it names one), with retries
//! and backoff, and the redirect that waits for the receiver's confirmation.

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::StudyRun;
use crate::study::cards::esc;
use crate::web::dom::{self, by_id, set_text};
use crate::web::window;

/// The completion screen's upload (if the study names one) and redirect.
pub fn finish(st: &StudyRun) {
    let def = &st.session.study;
    let body = st.json();
    let stem = st.file_stem();
    let status = st.upload.clone();
    let redirect = def.completion_url.clone();
    let upload = def.upload.clone();
    wasm_bindgen_futures::spawn_local(async move {
        if let Some(up) = upload {
            let mut ok = false;
            for attempt in 1..=up.attempts {
                set_text(
                    "study-upload",
                    &format!(
                        "Sending your data to the researcher (attempt {attempt} of {})…",
                        up.attempts
                    ),
                );
                *status.borrow_mut() = format!("sending {attempt}");
                match post(&up.url, &body).await {
                    Ok(()) => {
                        ok = true;
                        break;
                    }
                    Err(e) => {
                        web_sys::console::warn_1(&JsValue::from_str(&format!("upload: {e}")));
                        if attempt < up.attempts {
                            dom::sleep_ms(1000 * (1 << (attempt - 1).min(5))).await;
                        }
                    }
                }
            }
            if !ok {
                *status.borrow_mut() = "failed".into();
                set_text(
                    "study-upload",
                    &format!(
                        "Your data could not be sent. Please download it with the button below ({stem}.json) and send it to the researcher."
                    ),
                );
                if let Ok(e) = by_id("study-upload") {
                    let _ = e.class_list().add_1("error");
                }
                return;
            }
            *status.borrow_mut() = "confirmed".into();
            set_text("study-upload", "Your data has been received. Thank you.");
        } else {
            *status.borrow_mut() = "none".into();
            set_text(
                "study-upload",
                "Your data is stored in this browser; the researcher collects it from here or you may download it.",
            );
        }
        if let Some(url) = redirect {
            if let Ok(e) = by_id("study-redirect") {
                e.set_inner_html(&format!(
                    "Returning you in a few seconds… <a href=\"{}\">continue now</a>",
                    esc(&url)
                ));
            }
            dom::sleep_ms(3000).await;
            let _ = window().location().set_href(&url);
        }
    });
}

async fn post(url: &str, body: &str) -> Result<(), String> {
    let init = web_sys::RequestInit::new();
    init.set_method("POST");
    init.set_mode(web_sys::RequestMode::Cors);
    init.set_body(&JsValue::from_str(body));
    let req = web_sys::Request::new_with_str_and_init(url, &init)
        .map_err(|_| format!("bad upload address {url}"))?;
    let _ = req.headers().set("Content-Type", "application/json");
    let resp = wasm_bindgen_futures::JsFuture::from(window().fetch_with_request(&req))
        .await
        .map_err(|_| "the network request failed".to_string())?;
    let resp: web_sys::Response = resp.unchecked_into();
    if resp.ok() {
        Ok(())
    } else {
        Err(format!("the receiver answered {}", resp.status()))
    }
}
