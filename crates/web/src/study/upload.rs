//! Sending the study to its receiver (when the study names one): pieces as the study goes
//! (each finished episode, questionnaire and copilot snapshot, with the session's header),
//! and the whole session at completion, with retries, backoff and the redirect that waits
//! for the receiver's confirmation.
//!
//! Contract: pieces go out one at a time, in the order they were made, each retried with
//! backoff until the receiver confirms it (the receiver's merge is idempotent, so a piece
//! sent twice is harmless); a piece the receiver refuses (4xx) is not retried and is
//! reported. Small requests are sent with `keepalive`, so one under way when the tab closes
//! still arrives; on `pagehide` every small piece still queued is fired the same way. What
//! is not confirmed stays in IndexedDB and is sent again when the session is reopened.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::StudyRun;
use crate::dom::{self, by_id, set_text};
use crate::window;
use sa_study::cards::esc;
use sa_study::progress::SaveState;

/// Browsers cap the bodies of `keepalive` requests in flight at 64 KiB in all.
const KEEPALIVE_MAX: usize = 60_000;

/// The queue of pieces for the receiver's `/piece`.
#[derive(Clone)]
pub struct Pieces {
    url: String,
    queue: Rc<RefCell<VecDeque<String>>>,
    pumping: Rc<RefCell<bool>>,
    save: Rc<RefCell<SaveState>>,
    pub sent: Rc<RefCell<u32>>,
    pub refused: Rc<RefCell<Vec<String>>>,
}

impl Pieces {
    pub fn new(url: String, save: Rc<RefCell<SaveState>>) -> Pieces {
        save.borrow_mut().unsent = Some(0);
        let p = Pieces {
            url,
            queue: Rc::default(),
            pumping: Rc::default(),
            save,
            sent: Rc::default(),
            refused: Rc::default(),
        };
        p.flush_on_pagehide();
        p
    }

    fn count(&self) {
        self.save.borrow_mut().unsent = Some(self.queue.borrow().len() as u32);
    }

    pub fn unsent(&self) -> usize {
        self.queue.borrow().len()
    }

    /// Queues a piece and makes sure the queue is being sent.
    pub fn push(&self, body: String) {
        self.queue.borrow_mut().push_back(body);
        self.count();
        if *self.pumping.borrow() {
            return;
        }
        *self.pumping.borrow_mut() = true;
        let me = self.clone();
        wasm_bindgen_futures::spawn_local(async move {
            let mut wait = 1000;
            loop {
                let Some(body) = me.queue.borrow().front().cloned() else {
                    break;
                };
                match post(&me.url, &body).await {
                    Ok(_) => {
                        me.queue.borrow_mut().pop_front();
                        *me.sent.borrow_mut() += 1;
                        wait = 1000;
                    }
                    Err(Failure::Refused(status, why)) => {
                        // Sending it again would be refused again; the copy in this browser
                        // and the final upload remain.
                        web_sys::console::warn_1(&JsValue::from_str(&format!(
                            "the receiver refused a piece ({status}): {why}"
                        )));
                        me.queue.borrow_mut().pop_front();
                        me.refused.borrow_mut().push(format!("{status}: {why}"));
                    }
                    Err(Failure::Retry(e)) => {
                        web_sys::console::warn_1(&JsValue::from_str(&format!(
                            "piece upload: {e}; trying again in {} s",
                            wait / 1000
                        )));
                        dom::sleep_ms(wait).await;
                        wait = (wait * 2).min(30_000);
                    }
                }
                me.count();
            }
            me.count();
            *me.pumping.borrow_mut() = false;
        });
    }

    /// On `pagehide`, fires every small queued piece with `keepalive` (they outlive the
    /// page); the rest stay in IndexedDB for the next visit.
    fn flush_on_pagehide(&self) {
        let me = self.clone();
        let f = Closure::<dyn FnMut()>::new(move || {
            let mut budget = KEEPALIVE_MAX;
            for body in me.queue.borrow().iter().skip(1) {
                if body.len() > budget {
                    break;
                }
                budget -= body.len();
                let _ = request(&me.url, body, true).map(|r| window().fetch_with_request(&r));
            }
        });
        let _ = window().add_event_listener_with_callback("pagehide", f.as_ref().unchecked_ref());
        f.forget();
    }
}

/// The completion screen's upload (if the study names one) and redirect.
pub fn finish(st: &StudyRun) {
    let def = &st.session.study;
    let body = st.json();
    let stem = st.file_stem();
    let status = st.upload.clone();
    let redirect = def.completion_url.clone();
    let upload = def.upload.clone();
    let code_from_receiver = def.completion_code_from_receiver;
    let save = st.store.save.clone();
    wasm_bindgen_futures::spawn_local(async move {
        let stored_here = {
            let s = save.borrow();
            match &s.failed {
                Some(e) => format!("Your data could NOT be stored in this browser ({e})."),
                None if s.no_local_store => {
                    "This browser could not keep a copy of your data.".to_string()
                }
                None if s.pending > 0 => "Your data is being stored in this browser.".to_string(),
                None => "A copy of your data is stored in this browser.".to_string(),
            }
        };
        if let Some(up) = upload {
            let mut answer = None;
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
                    Ok(a) => {
                        answer = Some(a);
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
            let Some(answer) = answer else {
                *status.borrow_mut() = "failed".into();
                set_text(
                    "study-upload",
                    &format!(
                        "Your data could not be sent. {stored_here} Please download it with the button below ({stem}.json) and send it to the researcher."
                    ),
                );
                if let Ok(e) = by_id("study-upload") {
                    let _ = e.class_list().add_1("error");
                }
                return;
            };
            *status.borrow_mut() = "confirmed".into();
            set_text(
                "study-upload",
                &format!(
                    "The researcher's server has received your data. {stored_here} Thank you."
                ),
            );
            if code_from_receiver {
                match answer.get("completion_code").and_then(|c| c.as_str()) {
                    Some(code) => {
                        if let Ok(e) = by_id("study-code") {
                            e.set_inner_html(&format!(
                                "Your completion code: <strong>{}</strong>",
                                esc(code)
                            ));
                        }
                    }
                    None => {
                        set_text(
                            "study-code",
                            "The researcher's server did not send a completion code; please contact the researcher with your participant id.",
                        );
                    }
                }
            }
        } else {
            *status.borrow_mut() = "none".into();
            set_text(
                "study-upload",
                &format!("{stored_here} {}", sa_study::cards::kept_here_only()),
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

enum Failure {
    /// The receiver answered 4xx (other than 408 and 429): the same request would fail again.
    Refused(u16, String),
    /// The network failed or the receiver was busy or failing: try again later.
    Retry(String),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Failure::Refused(s, why) => write!(f, "the receiver refused it ({s}: {why})"),
            Failure::Retry(e) => write!(f, "{e}"),
        }
    }
}

fn request(url: &str, body: &str, keepalive: bool) -> Result<web_sys::Request, Failure> {
    let init = web_sys::RequestInit::new();
    init.set_method("POST");
    init.set_mode(web_sys::RequestMode::Cors);
    init.set_body(&JsValue::from_str(body));
    if keepalive {
        let _ = js_sys::Reflect::set(&init, &"keepalive".into(), &JsValue::TRUE);
    }
    let req = web_sys::Request::new_with_str_and_init(url, &init)
        .map_err(|_| Failure::Refused(0, format!("bad upload address {url}")))?;
    let _ = req.headers().set("Content-Type", "application/json");
    Ok(req)
}

/// POSTs `body` and returns the receiver's JSON answer.
async fn post(url: &str, body: &str) -> Result<serde_json::Value, Failure> {
    let req = request(url, body, body.len() <= KEEPALIVE_MAX)?;
    let resp = wasm_bindgen_futures::JsFuture::from(window().fetch_with_request(&req))
        .await
        .map_err(|_| Failure::Retry("the network request failed".into()))?;
    let resp: web_sys::Response = resp.unchecked_into();
    let text = match resp.text() {
        Ok(p) => wasm_bindgen_futures::JsFuture::from(p)
            .await
            .ok()
            .and_then(|t| t.as_string())
            .unwrap_or_default(),
        Err(_) => String::new(),
    };
    let answer: serde_json::Value = serde_json::from_str(&text).unwrap_or_default();
    let status = resp.status();
    if resp.ok() {
        Ok(answer)
    } else {
        let why = answer
            .get("error")
            .and_then(|e| e.as_str())
            .unwrap_or("no reason given")
            .chars()
            .take(300)
            .collect();
        if (400..500).contains(&status) && status != 408 && status != 429 {
            Err(Failure::Refused(status, why))
        } else {
            Err(Failure::Retry(format!(
                "the receiver answered {status}: {why}"
            )))
        }
    }
}
