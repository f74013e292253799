//! Files the page reads from its own site: a study's file or copilot, and the shipped
//! networks it needs ([`sa_game::networks_needed`]), which the wasm does not carry.
//!
//! Contract: every failure is a [`PageError::Fetch`] naming the URL; nothing is handed over
//! unless the whole file arrived.

use wasm_bindgen::JsCast;
use wasm_bindgen_futures::JsFuture;

use super::error::{FetchProblem, PageError};
use crate::window;
use sa_episode::shipped::{self, Shipped};

async fn body(url: &str, request: js_sys::Promise) -> Result<Vec<u8>, PageError> {
    let fail = |p| PageError::fetch(url, p);
    let resp = JsFuture::from(request)
        .await
        .map_err(|_| fail(FetchProblem::Unreachable))?;
    let resp: web_sys::Response = resp.unchecked_into();
    if !resp.ok() {
        return Err(fail(FetchProblem::Status(resp.status())));
    }
    let buf = JsFuture::from(
        resp.array_buffer()
            .map_err(|_| fail(FetchProblem::NoBody))?,
    )
    .await
    .map_err(|_| fail(FetchProblem::Unreadable))?;
    Ok(js_sys::Uint8Array::new(&buf).to_vec())
}

thread_local! {
    /// Where the game's files are, for a page that is not the game's own (the jsPsych
    /// plugin's): prefixed to every relative path. Empty on the game's page.
    static BASE: std::cell::RefCell<String> = const { std::cell::RefCell::new(String::new()) };
}

/// Sets where the game's files are (see `BASE`).
pub fn set_base(base: &str) {
    BASE.with(|b| *b.borrow_mut() = base.to_string());
}

/// `path` under the game's files: relative paths are prefixed with the base.
pub fn url(path: &str) -> String {
    if path.contains("://") || path.starts_with('/') || path.starts_with("data:") {
        return path.to_string();
    }
    BASE.with(|b| format!("{}{path}", b.borrow()))
}

pub async fn bytes(url: &str) -> Result<Vec<u8>, PageError> {
    let url = self::url(url);
    body(&url, window().fetch_with_str(&url)).await
}

/// Fetches `assets`, all at once, and hands them to [`shipped::provide`].
pub async fn networks(assets: &[Shipped]) -> Result<(), PageError> {
    let requests: Vec<_> = assets
        .iter()
        .map(|a| window().fetch_with_str(&url(a.path())))
        .collect();
    for (&a, request) in assets.iter().zip(requests) {
        shipped::provide(a, body(&url(a.path()), request).await?);
    }
    Ok(())
}
