//! The study's storage in the page: reading the study, the URL and a stored session before
//! the first frame, and committing each part of the session to IndexedDB as it is made.
//!
//! Contract: nothing starts until the study file and every URL parameter have been checked
//! (a bad one is an error for the researcher). Each part is written under the keys of
//! `study::progress`; a write counts as saved only once its transaction has committed, and a
//! stored part that does not parse is an error, never skipped.

use sa_episode::pilots::decoding::{DEFAULT_BETA, attach_decoder};
use sa_sim::Preset;
use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;

use super::StudyRun;
use super::upload::Pieces;
use crate::dom;
use crate::error::{FetchProblem, PageError};
use crate::idb::Db;
use crate::window;
use sa_game::load_copilot;
use sa_game::protocol::{Resumed, resume_copilot};
use sa_study::progress::{
    SaveState, episodes_prefix, learner_key, meta_key, session_of_meta_key, snapshots_prefix,
};
use sa_study::record::Session;
use sa_study::startup::{StartRequest, continue_session};
use sa_study::{Plan, StudyDef, query_pairs};

/// The session's database (if the browser has one) and what its writes have come to.
pub struct Store {
    db: Option<Db>,
    pub save: Rc<RefCell<SaveState>>,
}

impl Store {
    fn new(db: Option<Db>) -> Store {
        let save: Rc<RefCell<SaveState>> = Rc::default();
        save.borrow_mut().no_local_store = db.is_none();
        Store { db, save }
    }

    /// Writes `value` under `key` in the background; the save state follows the commit.
    pub fn write(&self, key: String, value: String) {
        self.write_text(key, wasm_bindgen::JsValue::from_str(&value));
    }

    /// [`Store::write`] of a text already in JavaScript (the worker's stored learner).
    pub fn write_text(&self, key: String, value: wasm_bindgen::JsValue) {
        let Some(db) = self.db.clone() else { return };
        let save = self.save.clone();
        save.borrow_mut().pending += 1;
        wasm_bindgen_futures::spawn_local(async move {
            let r = db.put(&key, &value).await;
            let mut s = save.borrow_mut();
            s.pending -= 1;
            match r {
                Ok(()) => s.saved += 1,
                Err(e) => {
                    dom::error(&format!(
                        "Your data could not be saved in this browser ({e}). Please download it from the end screen, or now with the button below."
                    ));
                    s.failed = Some(e.to_string());
                }
            }
        });
    }
}

/// Why a study page cannot start: a link or file the researcher must fix, or something the
/// participant can act on (another tab, a browser that cannot store the study). Each holds
/// the sentence its reader is shown.
#[derive(Debug, thiserror::Error)]
pub enum PrepareError {
    #[error("This study link cannot start (a message for the researcher): {0}")]
    Researcher(String),
    #[error("{0}")]
    Participant(String),
}

impl From<PageError> for PrepareError {
    fn from(e: PageError) -> PrepareError {
        PrepareError::Researcher(e.to_string())
    }
}

impl From<String> for PrepareError {
    fn from(e: String) -> PrepareError {
        PrepareError::Researcher(e)
    }
}

impl From<&str> for PrepareError {
    fn from(e: &str) -> PrepareError {
        PrepareError::Researcher(e.to_string())
    }
}

thread_local! {
    /// The session locks this page holds (until it goes).
    static HELD: RefCell<std::collections::BTreeSet<String>> = RefCell::default();
}

/// Holds the Web Lock named `name` for as long as the page lives, if no other tab holds it:
/// `Some(false)` when another does, `None` where the browser has no Web Locks.
async fn hold_lock(name: &str) -> Option<bool> {
    use js_sys::{Function, Object, Promise, Reflect};
    use wasm_bindgen::JsValue;
    let locks = Reflect::get(&window().navigator(), &"locks".into()).ok()?;
    if locks.is_undefined() || locks.is_null() {
        return None;
    }
    let request: Function = Reflect::get(&locks, &"request".into())
        .ok()?
        .dyn_into()
        .ok()?;
    let opts = Object::new();
    let _ = Reflect::set(&opts, &"ifAvailable".into(), &JsValue::TRUE);
    let name = JsValue::from_str(name);
    let granted = Promise::new(&mut |resolve, _| {
        let cb = wasm_bindgen::closure::Closure::once_into_js(move |lock: JsValue| -> JsValue {
            let got = !lock.is_null() && !lock.is_undefined();
            let _ = resolve.call1(&JsValue::NULL, &JsValue::from_bool(got));
            if got {
                // Never settles: the lock is held until the page goes.
                Promise::new(&mut |_, _| {}).into()
            } else {
                JsValue::UNDEFINED
            }
        });
        let _ = request.call3(&locks, &name, &opts, &cb);
    });
    wasm_bindgen_futures::JsFuture::from(granted)
        .await
        .ok()
        .and_then(|v| v.as_bool())
}

/// Asks the browser to keep this site's storage under pressure (`navigator.storage.persist`),
/// in the background; the answer lands in `out`.
fn ask_persistence(out: Rc<RefCell<Option<bool>>>) {
    use js_sys::{Function, Promise, Reflect};
    wasm_bindgen_futures::spawn_local(async move {
        let Ok(storage) = Reflect::get(&window().navigator(), &"storage".into()) else {
            return;
        };
        let Some(f) = Reflect::get(&storage, &"persist".into())
            .ok()
            .and_then(|f| f.dyn_into::<Function>().ok())
        else {
            return;
        };
        let Some(p) = f
            .call0(&storage)
            .ok()
            .and_then(|p| p.dyn_into::<Promise>().ok())
        else {
            return;
        };
        if let Ok(v) = wasm_bindgen_futures::JsFuture::from(p).await {
            *out.borrow_mut() = v.as_bool();
        }
    });
}

/// The receiver's counterbalancing number for a participant, or why there is none (within
/// five seconds).
async fn assigned_number(url: &str, study: &str, participant: &str) -> Result<u64, PageError> {
    let enc = |s: &str| String::from(js_sys::encode_uri_component(s));
    let sep = if url.contains('?') { '&' } else { '?' };
    let full = format!(
        "{url}{sep}study={}&participant={}",
        enc(study),
        enc(participant)
    );
    let fetch = window().fetch_with_str(&full);
    let timeout = js_sys::Promise::new(&mut |resolve, _| {
        let _ = window().set_timeout_with_callback_and_timeout_and_arguments_1(
            &resolve,
            5000,
            &"timeout".into(),
        );
    });
    let first = wasm_bindgen_futures::JsFuture::from(js_sys::Promise::race(&js_sys::Array::of2(
        &fetch, &timeout,
    )))
    .await
    .map_err(|_| PageError::fetch(&full, FetchProblem::Unreachable))?;
    if first.as_string().as_deref() == Some("timeout") {
        return Err(PageError::fetch(&full, FetchProblem::Timeout));
    }
    let resp: web_sys::Response = first.unchecked_into();
    let text = wasm_bindgen_futures::JsFuture::from(
        resp.text()
            .map_err(|_| PageError::fetch(&full, FetchProblem::NoBody))?,
    )
    .await
    .ok()
    .and_then(|t| t.as_string())
    .unwrap_or_default();
    if !resp.ok() {
        return Err(PageError::fetch(
            &full,
            FetchProblem::Refused {
                status: resp.status(),
                body: text.chars().take(200).collect(),
            },
        ));
    }
    serde_json::from_str::<serde_json::Value>(&text)
        .ok()
        .and_then(|v| v.get("number").and_then(|n| n.as_u64()))
        .ok_or_else(|| PageError::fetch(&full, FetchProblem::NoNumber))
}

/// Everything a study page needs before the first frame: the checked definition, the
/// participant's session (new or read back), and the copilot to start from.
pub struct Prepared {
    pub run: StudyRun,
    pub copilot: sa_agent::copilot::Copilot,
    pub note: Option<String>,
}

pub fn iso_now() -> String {
    String::from(js_sys::Date::new_0().to_iso_string())
}

/// An anonymous participant id: 64 bits from `crypto.getRandomValues`, never guessable
/// (it names the session's records and the receiver's number).
fn random_id() -> Result<String, PrepareError> {
    let t = sa_study::record::new_token().map_err(|e| {
        PrepareError::Participant(format!("This browser gave no random numbers ({e})."))
    })?;
    Ok(format!("anon-{}", &t[..16]))
}

fn token() -> Result<String, PrepareError> {
    sa_study::record::new_token().map_err(|e| {
        PrepareError::Participant(format!("This browser gave no random numbers ({e})."))
    })
}

/// Reads the study, the URL and the stored session. Errors are for the researcher.
pub async fn prepare(search: &str) -> Result<Prepared, PrepareError> {
    let params = query_pairs(search);
    let req = StartRequest::from_params(&params).map_err(|e| format!("{e}."))?;
    let name = &req.study;
    let url = format!("studies/{name}.json");
    let text = crate::fetch::bytes(&url)
        .await
        .map_err(|e| format!("The study '{name}' could not be loaded: {e}."))?;
    let def = StudyDef::parse_served(name, &text).map_err(|e| match e {
        sa_study::StudyError::Param { .. } => format!("{e}."),
        e => format!("The study file {url} is not valid: {e}."),
    })?;
    let def = def.with_params(&params).map_err(|e| format!("{e}."))?;
    let def = if req.preview { def.previewed() } else { def };
    let storage = window().local_storage().ok().flatten();
    let remembered_key = req.remembered_key(&def.id);
    let remembered = storage
        .as_ref()
        .and_then(|s| s.get_item(&remembered_key).ok().flatten());
    // A fresh id, drawn only when neither the link nor this browser has one.
    let fresh = match (&req.participant, &remembered) {
        (None, None) => Some(random_id()?),
        _ => None,
    };
    let participant = req
        .participant_id(remembered, || fresh.unwrap_or_default())
        .map_err(|e| format!("{e}"))?;
    if let Some(s) = &storage {
        let _ = s.set_item(&remembered_key, &participant);
    }
    let sid = Session::id_for(&def.id, &participant);
    // One tab per session: a second one would write over the first's records. (A jsPsych
    // timeline prepares the session once per trial, in the tab that holds the lock.)
    let lock = format!("shared-autonomy-study:{sid}");
    // Whether this is the session's first start in this page load (a jsPsych timeline's
    // later trials are not: the same visit, nothing of it to send again).
    let first_here = !HELD.with(|h| h.borrow().contains(&lock));
    if first_here && hold_lock(&lock).await == Some(false) {
        return Err(PrepareError::Participant(
            "This study is already open in another tab or window of this browser. Please close this one and continue in the other.".into(),
        ));
    }
    HELD.with(|h| h.borrow_mut().insert(lock));
    let db = Db::open().await;
    let mut note = None;
    let (db, stored) = match db {
        Ok(db) => {
            let stored = load_session(&db, &sid).await?;
            (Some(db), stored)
        }
        Err(e) if def.upload.is_none() => {
            // Nothing would keep the participant's data: refuse before they start.
            return Err(PrepareError::Participant(format!(
                "This browser cannot store the study's data ({e}), and the study does not send it anywhere. Please open the link in a normal (not private) window, or in another browser."
            )));
        }
        Err(e) => {
            note = Some(format!(
                "This browser cannot store the study ({e}); your data is sent to the researcher as you go. Please keep the page open until the end."
            ));
            (None, None)
        }
    };
    let resumed = stored.is_some();
    let token = token()?;
    let (session, said) = match stored {
        Some(s) => {
            let (mut s, said) = continue_session(s, &def, || token);
            if !first_here {
                s.visits -= 1;
            }
            (s, said)
        }
        None => {
            let assigned = match (&req.number, &def.assign_url) {
                (None, Some(url)) => Some(
                    assigned_number(url, &def.id, &participant)
                        .await
                        .map_err(|e| {
                            let error = e.to_string();
                            web_sys::console::warn_1(&format!("assign: {error}").into());
                            error
                        }),
                ),
                _ => None,
            };
            let number = req.number(&participant, assigned);
            req.new_session(&def, &participant, number, iso_now(), token)
        }
    };
    note = said.or(note);
    session.study.validate().map_err(PageError::from)?;
    let def = session.study.clone();
    // Before consent: a phone participant of a study it cannot fly is told so.
    if let Some(n) = sa_study::cards::device_note(&def, crate::input::touch_only()) {
        note = Some(n);
    }
    let needed = sa_game::networks_needed(
        def.scene,
        Preset::Paper,
        sa_game::Mode::Human,
        def.decoder,
        &def.conditions
            .iter()
            .map(|&c| def.sharing_in(c))
            .collect::<Vec<_>>(),
    );
    crate::fetch::networks(&needed).await.map_err(|e| {
        PrepareError::Participant(format!(
            "The game's files did not all load ({e}). Check the connection and reload the page."
        ))
    })?;
    let plan = Plan::new(&def, session.participant_number);
    // The copilot: the study's starting one, then where the session left it (the stored
    // learner, with any recorded episode it lacks replayed onto it: game::protocol).
    let start = match sa_game::solo::study_copilot(&def)
        .map_err(|e| format!("The study's copilot cannot be built: {e}."))?
    {
        Some(c) => c,
        None => {
            let body = crate::fetch::bytes(&def.copilot)
                .await
                .map_err(|e| format!("The study's copilot could not be loaded: {e}."))?;
            load_copilot(def.scene, &body, None)
                .map_err(PageError::from)
                .and_then(|c| with_decoder(c, &def).map_err(PageError::from))
                .map_err(|e| format!("The study's copilot {} does not load: {e}.", def.copilot))?
        }
    };
    let stored = match (&db, resumed) {
        (Some(db), true) => db.get(&learner_key(&sid)).await?,
        _ => None,
    };
    let (copilot, how) = resume_copilot(&session, start, stored.as_deref()).map_err(|e| {
        PrepareError::Participant(format!(
            "Your session could not be restored exactly ({e}). Please tell the researcher, and download your data with the button below."
        ))
    })?;
    if let Resumed::Replayed { from, why } = how {
        web_sys::console::log_1(
            &format!("the copilot was rebuilt from recorded episodes {from} on: {why}").into(),
        );
    }
    let stage = session.stage(&plan, !def.final_questions.is_empty());
    let store = Store::new(db);
    let pieces = def
        .upload
        .as_ref()
        .filter(|u| u.pieces)
        .and_then(|u| u.piece_url())
        .map(|url| Pieces::new(url, store.save.clone()));
    let persisted = Rc::new(RefCell::new(None));
    ask_persistence(persisted.clone());
    let run = StudyRun {
        plan,
        session,
        store,
        pieces,
        persisted,
        stage,
        playing: false,
        block_ending: None,
        copilot_dirty: false,
        learner_hash: None,
        saved_learner: None,
        stopped: false,
        cue_shown: false,
        countdown: None,
        episode_started_ms: 0.0,
        resumed,
        skip_break: resumed,
        upload: Rc::new(RefCell::new(String::new())),
        events: Rc::default(),
        embedded: None,
    };
    run.save_meta();
    if resumed && first_here {
        // What an earlier visit sent may not all have arrived: send it all again (the
        // receiver keeps one copy of each item).
        run.resend_everything();
    }
    Ok(Prepared { run, copilot, note })
}

/// Reads a session back from its parts; a part that does not parse is an error (shown to
/// the researcher), never skipped.
async fn load_session(db: &Db, sid: &str) -> Result<Option<Session>, PageError> {
    let Some(meta) = db.get(&meta_key(sid)).await? else {
        return Ok(None);
    };
    assemble(db, sid, &meta).await.map(Some)
}

async fn assemble(db: &Db, sid: &str, meta: &str) -> Result<Session, PageError> {
    let bad = |part: &str, detail: String| PageError::Damaged {
        sid: sid.to_string(),
        part: part.to_string(),
        detail,
    };
    let value: serde_json::Value =
        serde_json::from_str(meta).map_err(|e| bad("meta", e.to_string()))?;
    let mut s = Session::from_value(value).map_err(|e| bad("meta", e.to_string()))?;
    for (k, v) in db.with_prefix(&episodes_prefix(sid)).await? {
        s.episodes
            .push(serde_json::from_str(&v).map_err(|e| bad(&k, e.to_string()))?);
    }
    for (k, v) in db.with_prefix(&snapshots_prefix(sid)).await? {
        s.copilots
            .push(serde_json::from_str(&v).map_err(|e| bad(&k, e.to_string()))?);
    }
    s.check().map_err(|e| bad("record", e.to_string()))?;
    Ok(s)
}

/// Every session stored in this browser that can be read back, and for each one that
/// cannot, its id and why (the researcher page lists both: one damaged session never hides
/// the others).
pub async fn all_sessions(db: &Db) -> Result<(Vec<Session>, Vec<(String, String)>), PageError> {
    let all = db.with_prefix("").await?;
    let (mut out, mut damaged) = (Vec::new(), Vec::new());
    for (k, v) in &all {
        if let Some(sid) = session_of_meta_key(k) {
            match assemble(db, sid, v).await {
                Ok(s) => out.push(s),
                Err(e) => damaged.push((sid.to_string(), e.to_string())),
            }
        }
    }
    Ok((out, damaged))
}

/// A loaded copilot made ready for the study's decoder (refused if it reads another input).
fn with_decoder(
    c: sa_agent::copilot::Copilot,
    def: &sa_study::StudyDef,
) -> Result<sa_agent::copilot::Copilot, sa_episode::pilots::decoding::DecodingError> {
    attach_decoder(c, def.scene, Preset::Paper, def.decoder, DEFAULT_BETA)
}
