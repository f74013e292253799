//! The copilot's training in a Web Worker, so that no frame and no key press waits for an
//! update: the page flies with its copilot as the actor, and a worker running this same
//! WebAssembly module holds the [`Learner`] (see `sa_agent::dqn::split`, bit for bit as one
//! learner).
//!
//! Contract: [`Trainer::start`] starts `learner-worker.js`, a module worker that imports the
//! page's own module and instantiates its WebAssembly (both URLs passed in the query); the module's start function sees a
//! worker scope and calls [`serve`] instead of starting the page. Messages are plain
//! objects with a `kind`: the page sends `start` (the learner's shape and the copilot's
//! whole state) and then one `train` per finished learned episode (its experience, the
//! updates it owes, and, in a study, the number of recorded episodes, for the stored
//! learner, and at a block's end a request for its whole state); the worker answers
//! `loaded` once it listens, `ready`, `trained` (the acting state and the updates' loss, the whole state when
//! asked, and in a study the stored learner's JSON and fingerprint, made in the worker so
//! the page never encodes megabytes) or `failed` with a reason. Bytes travel as
//! `Uint8Array`s whose buffers are transferred. Anything else, a message that does not
//! decode, a worker that does not load, errors or answers out of turn is a [`Reply::Failed`]
//! for the driver to show; the page never goes on with another copilot than the learner's.

use std::cell::RefCell;
use std::collections::VecDeque;
use std::rc::Rc;

use js_sys::{Object, Reflect, Uint8Array};
use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use sa_agent::copilot::Copilot;
use sa_agent::dqn::{ActingState, Experience, Learner, LearnerSpec, SplitError};
use sa_game::protocol::StoredLearner;
use sa_game::remote::TrainingJob;

/// What the worker said.
pub enum Reply {
    Trained {
        state: ActingState,
        saved: Option<Saved>,
        /// The worker's wall time for the training, in milliseconds.
        ms: f64,
        /// The learner's whole state, when it was asked for (a block's last episode).
        checkpoint: Option<Vec<u8>>,
        /// The mean loss of the updates made (none before learning starts).
        loss: Option<f32>,
    },
    Failed(String),
}

/// The stored learner after a study's episode, as `learner_key` holds it.
pub struct Saved {
    /// Kept a JavaScript string from the worker to IndexedDB: the learner with its replay is
    /// megabytes, and copying it into Rust and back took a frame of its own on a throttled
    /// CPU (a frame while the copilot trained reached 23.6 ms at 4x).
    pub json: js_sys::JsString,
    pub fingerprint: String,
}

type Inbox = Rc<RefCell<VecDeque<Reply>>>;

/// Why the learner could not start or answer (shown to the participant, or sent back by the
/// worker as its `failed` message).
#[derive(Debug, thiserror::Error)]
pub enum LearnerError {
    #[error("the page names no module for the learner to load")]
    NoModule,
    #[error("the browser refused a worker ({0})")]
    NoWorker(String),
    #[error("no {0} in the message")]
    Missing(&'static str),
    #[error("training was asked before the learner started")]
    NotStarted,
    #[error("the updates asked are not a count")]
    NotACount,
    #[error("the learner got a message of kind {0:?}")]
    Kind(Option<String>),
    #[error(transparent)]
    Split(#[from] SplitError),
}

/// The page's side of the worker.
pub struct Trainer {
    worker: web_sys::Worker,
    inbox: Inbox,
    /// Messages held until the worker says it listens (one posted earlier could be lost
    /// while its module loads).
    held: Rc<RefCell<Option<Vec<JsValue>>>>,
    _on_message: Closure<dyn FnMut(web_sys::MessageEvent)>,
    _on_error: Closure<dyn FnMut(web_sys::Event)>,
}

fn get(v: &JsValue, key: &str) -> JsValue {
    Reflect::get(v, &JsValue::from_str(key)).unwrap_or(JsValue::UNDEFINED)
}

fn set(o: &Object, key: &str, v: &JsValue) {
    let _ = Reflect::set(o, &JsValue::from_str(key), v);
}

fn bytes_of(v: &JsValue) -> Option<Vec<u8>> {
    v.dyn_ref::<Uint8Array>().map(Uint8Array::to_vec)
}

fn message(kind: &str) -> Object {
    let o = Object::new();
    set(&o, "kind", &JsValue::from_str(kind));
    o
}

thread_local! {
    /// The module and WebAssembly URLs a page that is not the game's own names (the jsPsych
    /// plugin's, which imported them itself).
    static NAMED: std::cell::RefCell<Option<(String, String)>> = const { std::cell::RefCell::new(None) };
}

/// Names the module and its WebAssembly for the worker (see `NAMED`).
pub fn name_module(module: String, wasm: String) {
    NAMED.with(|n| *n.borrow_mut() = Some((module, wasm)));
}

/// The page's own JavaScript module and its WebAssembly (Trunk preloads both, under hashed
/// names), as absolute URLs.
fn module_urls() -> Result<(String, String), LearnerError> {
    if let Some(named) = NAMED.with(|n| n.borrow().clone()) {
        return Ok(named);
    }
    let href = |selector: &str| {
        super::window()
            .document()
            .and_then(|d| d.query_selector(selector).ok().flatten())
            .and_then(|link| get(&link, "href").as_string())
            .filter(|h| !h.is_empty())
            .ok_or(LearnerError::NoModule)
    };
    Ok((
        href("link[rel=modulepreload]")?,
        href("link[rel=preload][type='application/wasm']")?,
    ))
}

impl Trainer {
    /// Starts the worker with `copilot`'s learner; the answers come through [`Trainer::poll`].
    pub fn start(copilot: &Copilot) -> Result<Trainer, LearnerError> {
        let (module, wasm) = module_urls()?;
        let url = format!(
            "{}?module={}&wasm={}",
            super::fetch::url("learner-worker.js"),
            String::from(js_sys::encode_uri_component(&module)),
            String::from(js_sys::encode_uri_component(&wasm))
        );
        let opts = web_sys::WorkerOptions::new();
        opts.set_type(web_sys::WorkerType::Module);
        let worker = web_sys::Worker::new_with_options(&url, &opts)
            .map_err(|e| LearnerError::NoWorker(format!("{e:?}")))?;
        let inbox: Inbox = Rc::default();
        let held: Rc<RefCell<Option<Vec<JsValue>>>> = Rc::new(RefCell::new(Some(Vec::new())));
        let on_message = {
            let (inbox, held, worker) = (inbox.clone(), held.clone(), worker.clone());
            Closure::<dyn FnMut(web_sys::MessageEvent)>::new(move |e: web_sys::MessageEvent| {
                let data = e.data();
                let reply = match get(&data, "kind").as_string().as_deref() {
                    Some("loaded") => {
                        for m in held.borrow_mut().take().unwrap_or_default() {
                            post(&worker, &m);
                        }
                        return;
                    }
                    Some("ready") => return,
                    Some("trained") => match bytes_of(&get(&data, "state"))
                        .ok_or(LearnerError::Missing("acting state"))
                        .and_then(|b| Ok(ActingState::from_bytes(&b)?))
                    {
                        Ok(state) => Reply::Trained {
                            state,
                            ms: get(&data, "ms").as_f64().unwrap_or(f64::NAN),
                            checkpoint: bytes_of(&get(&data, "checkpoint")),
                            loss: get(&data, "loss").as_f64().map(|l| l as f32),
                            saved: get(&data, "learner")
                                .dyn_into::<js_sys::JsString>()
                                .ok()
                                .map(|json| Saved {
                                    json,
                                    fingerprint: get(&data, "fingerprint")
                                        .as_string()
                                        .unwrap_or_default(),
                                }),
                        },
                        Err(e) => Reply::Failed(format!("its answer did not read: {e}")),
                    },
                    Some("failed") => Reply::Failed(
                        get(&data, "message")
                            .as_string()
                            .unwrap_or_else(|| "no reason given".into()),
                    ),
                    other => Reply::Failed(format!("it sent a message of kind {other:?}")),
                };
                inbox.borrow_mut().push_back(reply);
            })
        };
        let on_error = {
            let inbox = inbox.clone();
            Closure::<dyn FnMut(web_sys::Event)>::new(move |e: web_sys::Event| {
                let what = get(&e, "message")
                    .as_string()
                    .filter(|m| !m.is_empty())
                    .unwrap_or_else(|| "its script did not load".into());
                inbox.borrow_mut().push_back(Reply::Failed(what));
            })
        };
        worker.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
        worker.set_onerror(Some(on_error.as_ref().unchecked_ref()));
        let t = Trainer {
            worker,
            inbox,
            held,
            _on_message: on_message,
            _on_error: on_error,
        };
        let (spec, state) = copilot.learner_parts();
        let m = message("start");
        set(&m, "spec", &Uint8Array::from(&spec.to_bytes()[..]));
        set(&m, "checkpoint", &Uint8Array::from(&state[..]));
        t.send_message(m.into());
        Ok(t)
    }

    fn send_message(&self, m: JsValue) {
        match self.held.borrow_mut().as_mut() {
            Some(h) => h.push(m),
            None => post(&self.worker, &m),
        }
    }

    /// Hands a finished episode's training to the worker; `episodes` (a study's recorded
    /// episodes) asks for the stored learner with the answer, and `whole` for the learner's
    /// whole state.
    pub fn send(&self, job: TrainingJob, episodes: Option<usize>, whole: bool) {
        let m = message("train");
        set(&m, "whole", &JsValue::from_bool(whole));
        set(
            &m,
            "experience",
            &Uint8Array::from(&job.experience.to_bytes()[..]),
        );
        set(&m, "updates", &JsValue::from(job.updates));
        if let Some(n) = episodes {
            set(&m, "episodes", &JsValue::from(n as u32));
        }
        self.send_message(m.into());
    }

    pub fn poll(&self) -> Option<Reply> {
        self.inbox.borrow_mut().pop_front()
    }
}

impl Drop for Trainer {
    fn drop(&mut self) {
        self.worker.terminate();
    }
}

/// Posts `m`, transferring the buffers of its byte arrays.
fn post(to: &impl Poster, m: &JsValue) {
    let transfer = js_sys::Array::new();
    for key in ["spec", "checkpoint", "experience", "state"] {
        if let Some(a) = get(m, key).dyn_ref::<Uint8Array>() {
            transfer.push(&a.buffer());
        }
    }
    to.post(m, &transfer);
}

trait Poster {
    fn post(&self, m: &JsValue, transfer: &js_sys::Array);
}

impl Poster for web_sys::Worker {
    fn post(&self, m: &JsValue, transfer: &js_sys::Array) {
        let _ = self.post_message_with_transfer(m, transfer);
    }
}

impl Poster for web_sys::DedicatedWorkerGlobalScope {
    fn post(&self, m: &JsValue, transfer: &js_sys::Array) {
        let _ = self.post_message_with_transfer(m, transfer);
    }
}

/// Whether this module runs in a worker (then [`serve`] instead of the page).
pub fn in_worker() -> bool {
    js_sys::global()
        .dyn_ref::<web_sys::DedicatedWorkerGlobalScope>()
        .is_some()
}

/// The worker's side: answers the page's messages (see the module contract).
pub fn serve() {
    let scope: web_sys::DedicatedWorkerGlobalScope = js_sys::global().unchecked_into();
    {
        let scope = scope.clone();
        std::panic::set_hook(Box::new(move |info| {
            let m = message("failed");
            set(
                &m,
                "message",
                &JsValue::from_str(&format!("the learner stopped: {info}")),
            );
            post(&scope, &m.into());
        }));
    }
    let learner: Rc<RefCell<Option<Learner>>> = Rc::default();
    let reply_to = scope.clone();
    let on_message =
        Closure::<dyn FnMut(web_sys::MessageEvent)>::new(move |e: web_sys::MessageEvent| {
            let answer = handle(&learner, &e.data()).unwrap_or_else(|why| {
                let m = message("failed");
                set(&m, "message", &JsValue::from_str(&why.to_string()));
                m.into()
            });
            post(&reply_to, &answer);
        });
    scope.set_onmessage(Some(on_message.as_ref().unchecked_ref()));
    on_message.forget();
    post(&scope, &message("loaded").into());
}

fn handle(learner: &Rc<RefCell<Option<Learner>>>, data: &JsValue) -> Result<JsValue, LearnerError> {
    let bytes = |key: &'static str| bytes_of(&get(data, key)).ok_or(LearnerError::Missing(key));
    match get(data, "kind").as_string().as_deref() {
        Some("start") => {
            let spec = LearnerSpec::from_bytes(&bytes("spec")?)?;
            *learner.borrow_mut() = Some(Learner::new(spec, &bytes("checkpoint")?)?);
            Ok(message("ready").into())
        }
        Some("train") => {
            let mut slot = learner.borrow_mut();
            let l = slot.as_mut().ok_or(LearnerError::NotStarted)?;
            let e = Experience::from_bytes(&bytes("experience")?)?;
            let updates = get(data, "updates")
                .as_f64()
                .filter(|u| u.fract() == 0.0 && (0.0..=1e7).contains(u))
                .ok_or(LearnerError::NotACount)?;
            let t0 = js_sys::Date::now();
            let state = l.train(e, updates as usize)?;
            let m = message("trained");
            set(&m, "ms", &JsValue::from(js_sys::Date::now() - t0));
            if let Some(loss) = l.last_loss() {
                set(&m, "loss", &JsValue::from(loss));
            }
            if get(data, "whole").as_bool() == Some(true) {
                set(&m, "checkpoint", &Uint8Array::from(&l.checkpoint()[..]));
            }
            set(&m, "state", &Uint8Array::from(&state.to_bytes()[..]));
            if let Some(n) = get(data, "episodes").as_f64() {
                let stored = StoredLearner::from_checkpoint(n as usize, &l.checkpoint());
                set(&m, "fingerprint", &JsValue::from_str(&stored.fingerprint()));
                let json = serde_json::to_string(&stored).expect("a learner serializes");
                set(&m, "learner", &JsValue::from_str(&json));
            }
            Ok(m.into())
        }
        other => Err(LearnerError::Kind(other.map(str::to_string))),
    }
}
