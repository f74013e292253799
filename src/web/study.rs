//! Study mode in the page (`?study=NAME`): the participant's path from consent to the
//! completion screen, with every finished episode written to IndexedDB, resume on reload,
//! export, and the optional upload.
//!
//! Contract: nothing starts until the study file and every URL parameter have been checked
//! (a bad one shows the researcher-facing error). Each finished episode is committed to
//! IndexedDB before it counts as saved; reopening the same URL reads the record back and
//! continues at the stage it implies, so a closed tab loses at most the episode in progress.
//! Nothing leaves the browser unless the study names an upload address.

use std::cell::RefCell;
use std::rc::Rc;

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;

use super::dom::{self, by_id, set_text};
use super::idb::Db;
use super::{App, window};
use crate::agent::weights;
use crate::game::{Game, load_copilot, shipped_copilot};
use crate::sim::{SceneKind, make_env_limited};
use crate::study::definition::ItemKind;
use crate::study::plan::{BlockKind, participant_number};
use crate::study::record::{
    Answers, CopilotSnapshot, Environment, EpisodeLog, Platform, Session, file_safe,
};
use crate::study::{Plan, Stage, StudyDef, query_pairs};

thread_local! {
    static APP: RefCell<Option<Rc<RefCell<App>>>> = const { RefCell::new(None) };
}

fn with_app(f: impl FnOnce(&mut App)) {
    let app = APP.with(|a| a.borrow().clone());
    if let Some(app) = app {
        f(&mut app.borrow_mut());
    }
}

/// Writes in flight and their outcome, shown in the progress bar and read by the tests.
#[derive(Default)]
pub struct SaveStatus {
    pub pending: u32,
    pub saved: u32,
    pub failed: Option<String>,
}

pub struct StudyRun {
    pub plan: Plan,
    pub session: Session,
    db: Option<Db>,
    pub stage: Stage,
    /// The scene steps only while a block is being played.
    pub playing: bool,
    save: Rc<RefCell<SaveStatus>>,
    /// The block whose last episode finished, waiting for its training to end.
    block_ending: Option<usize>,
    /// An assisted episode's training is running; save the copilot when it ends.
    copilot_dirty: bool,
    episode_started_ms: f64,
    /// The page was reopened on a session already under way.
    resumed: bool,
    upload: Rc<RefCell<String>>,
}

fn iso_now() -> String {
    String::from(js_sys::Date::new_0().to_iso_string())
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn key(sid: &str, part: &str) -> String {
    format!("{sid}|{part}")
}

fn episode_key(sid: &str, e: &EpisodeLog) -> String {
    key(sid, &format!("ep|{:03}|{:05}", e.block, e.episode))
}

/// Everything a study page needs before the first frame: the checked definition, the
/// participant's session (new or read back), and the copilot to start from.
pub struct Prepared {
    pub run: StudyRun,
    pub copilot: crate::agent::copilot::Copilot,
    pub note: Option<String>,
}

async fn fetch_bytes(url: &str) -> Result<Vec<u8>, String> {
    let resp = wasm_bindgen_futures::JsFuture::from(window().fetch_with_str(url))
        .await
        .map_err(|_| format!("{url} could not be fetched"))?;
    let resp: web_sys::Response = resp.unchecked_into();
    if !resp.ok() {
        return Err(format!("{url} answered {}", resp.status()));
    }
    let buf = wasm_bindgen_futures::JsFuture::from(
        resp.array_buffer().map_err(|_| format!("{url}: no body"))?,
    )
    .await
    .map_err(|_| format!("{url}: the body could not be read"))?;
    Ok(js_sys::Uint8Array::new(&buf).to_vec())
}

fn random_id() -> String {
    let n = (js_sys::Math::random() * 4_294_967_296.0) as u64;
    let m = (js_sys::Math::random() * 65_536.0) as u64;
    format!("anon-{n:08x}{m:04x}")
}

/// Reads the study, the URL and the stored session. Errors are for the researcher.
pub async fn prepare(search: &str) -> Result<Prepared, String> {
    let params = query_pairs(search);
    let get = |k: &str| {
        params
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.clone())
            .filter(|v| !v.is_empty())
    };
    let name = get("study").ok_or("no study named")?;
    if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        || name.starts_with('.')
    {
        return Err(format!(
            "URL parameter 'study': '{name}' is not a study file name"
        ));
    }
    let url = format!("studies/{name}.json");
    let text = fetch_bytes(&url)
        .await
        .map_err(|e| format!("The study '{name}' could not be loaded: {e}."))?;
    let def = StudyDef::parse(&String::from_utf8_lossy(&text))
        .map_err(|e| format!("The study file {url} is not valid: {e}."))?;
    let def = def.with_params(&params).map_err(|e| format!("{e}."))?;
    let number = match get("number") {
        Some(n) => Some(
            n.parse::<u64>()
                .map_err(|_| format!("URL parameter 'number': '{n}' is not a whole number"))?,
        ),
        None => None,
    };
    let storage = window().local_storage().ok().flatten();
    let remembered_key = format!("shared-autonomy.study.{}.participant", def.id);
    let participant = match get("participant").or_else(|| get("PROLIFIC_PID")) {
        Some(p) => p,
        None => {
            // Reopening the same URL must find the same session.
            let stored = storage
                .as_ref()
                .and_then(|s| s.get_item(&remembered_key).ok().flatten());
            stored.unwrap_or_else(random_id)
        }
    };
    if participant.len() > 128 || participant.chars().any(|c| c.is_control()) {
        return Err("URL parameter 'participant': too long or has control characters".into());
    }
    if let Some(s) = &storage {
        let _ = s.set_item(&remembered_key, &participant);
    }
    let sid = Session::id_for(&def.id, &participant);
    let db = Db::open().await;
    let mut note = None;
    let (db, stored) = match db {
        Ok(db) => {
            let stored = load_session(&db, &sid).await?;
            (Some(db), stored)
        }
        Err(e) => {
            note = Some(format!(
                "This browser cannot store the study ({e}); please keep the page open until the end and download your data there."
            ));
            (None, None)
        }
    };
    let resumed = stored.is_some();
    let session = match stored {
        Some(mut s) => {
            s.visits += 1;
            if s.study != def {
                note = Some(
                    "This session was started with other study settings; it continues with those."
                        .into(),
                );
            }
            s
        }
        None => Session::new(
            def.clone(),
            participant.clone(),
            participant_number(&participant, number),
            Platform {
                prolific_pid: get("PROLIFIC_PID"),
                study_id: get("STUDY_ID"),
                session_id: get("SESSION_ID"),
            },
            iso_now(),
        ),
    };
    session.study.validate().map_err(|e| e.to_string())?;
    let def = session.study.clone();
    let plan = Plan::new(&def, session.participant_number);
    // The copilot: where the session left it, else the study's starting one.
    let mut copilot = None;
    if let (Some(db), true) = (&db, resumed)
        && let Some(text) = db.get(&key(&sid, "copilot")).await?
    {
        match crate::base64::decode(&text)
            .ok_or_else(|| "not base64".to_string())
            .and_then(|b| load_copilot(def.scene, &b, None).map_err(|e| e.to_string()))
        {
            Ok(c) => copilot = Some(c),
            Err(e) => {
                note = Some(format!(
                    "The copilot saved with this session could not be read ({e}); starting from the study's copilot."
                ))
            }
        }
    }
    let copilot = match copilot {
        Some(c) => c,
        None if def.copilot == "shipped" => shipped_copilot(def.scene),
        None => {
            let body = fetch_bytes(&def.copilot)
                .await
                .map_err(|e| format!("The study's copilot could not be loaded: {e}."))?;
            load_copilot(def.scene, &body, None)
                .map_err(|e| format!("The study's copilot {} does not load: {e}.", def.copilot))?
        }
    };
    let stage = plan.stage(&session, !def.final_questions.is_empty());
    let run = StudyRun {
        plan,
        session,
        db,
        stage,
        playing: false,
        save: Rc::default(),
        block_ending: None,
        copilot_dirty: false,
        episode_started_ms: 0.0,
        resumed,
        upload: Rc::new(RefCell::new(String::new())),
    };
    run.save_meta();
    Ok(Prepared { run, copilot, note })
}

/// Reads a session back from its parts; a part that does not parse is an error (shown to
/// the researcher), never skipped.
async fn load_session(db: &Db, sid: &str) -> Result<Option<Session>, String> {
    let Some(meta) = db.get(&key(sid, "meta")).await? else {
        return Ok(None);
    };
    assemble(db, sid, &meta).await.map(Some)
}

async fn assemble(db: &Db, sid: &str, meta: &str) -> Result<Session, String> {
    let bad = |what: &str, e: String| format!("The stored session {sid} is damaged ({what}: {e}).");
    let value: serde_json::Value =
        serde_json::from_str(meta).map_err(|e| bad("meta", e.to_string()))?;
    let mut s = Session::from_value(value).map_err(|e| bad("meta", e.to_string()))?;
    for (k, v) in db.with_prefix(&key(sid, "ep|")).await? {
        s.episodes
            .push(serde_json::from_str(&v).map_err(|e| bad(&k, e.to_string()))?);
    }
    for (k, v) in db.with_prefix(&key(sid, "snap|")).await? {
        s.copilots
            .push(serde_json::from_str(&v).map_err(|e| bad(&k, e.to_string()))?);
    }
    s.check().map_err(|e| bad("record", e.to_string()))?;
    Ok(s)
}

/// Every session stored in this browser (the researcher page).
pub async fn all_sessions(db: &Db) -> Result<Vec<Session>, String> {
    let all = db.with_prefix("").await?;
    let mut out = Vec::new();
    for (k, v) in &all {
        if let Some(sid) = k.strip_suffix("|meta") {
            out.push(assemble(db, sid, v).await?);
        }
    }
    Ok(out)
}

impl StudyRun {
    fn sid(&self) -> String {
        self.session.session_id.clone()
    }

    fn write(&self, key: String, value: String) {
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
                    s.failed = Some(e);
                }
            }
        });
    }

    /// The session without its episodes and weights (those are stored one per record).
    fn save_meta(&self) {
        let meta = serde_json::to_string(&self.session_header()).expect("a session serializes");
        self.write(key(&self.sid(), "meta"), meta);
    }

    fn session_header(&self) -> Session {
        let s = &self.session;
        Session {
            schema_version: s.schema_version,
            app_version: s.app_version.clone(),
            session_id: s.session_id.clone(),
            study: s.study.clone(),
            participant: s.participant.clone(),
            participant_number: s.participant_number,
            platform: s.platform.clone(),
            counterbalance: s.counterbalance,
            order: s.order.clone(),
            started_at: s.started_at.clone(),
            consented_at: s.consented_at.clone(),
            instructed_at: s.instructed_at.clone(),
            completed_at: s.completed_at.clone(),
            visits: s.visits,
            environment: s.environment.clone(),
            episodes: Vec::new(),
            answers: s.answers.clone(),
            copilots: Vec::new(),
        }
    }

    fn advance(&mut self) {
        self.stage = self.plan.stage(
            &self.session,
            !self.session.study.final_questions.is_empty(),
        );
        if self.stage == Stage::Complete && self.session.completed_at.is_none() {
            self.session.completed_at = Some(iso_now());
            self.save_meta();
        }
    }

    fn json(&self) -> String {
        serde_json::to_string(&self.session).expect("a session serializes")
    }

    fn file_stem(&self) -> String {
        format!("study-{}", file_safe(&self.session.session_id))
    }

    fn download_json(&self) {
        dom::download(
            &format!("{}.json", self.file_stem()),
            self.json().as_bytes(),
            "application/json",
        );
    }

    fn progress_text(&self) -> String {
        let saved = {
            let s = self.save.borrow();
            if s.failed.is_some() {
                " · NOT SAVED".to_string()
            } else if s.pending > 0 {
                " · saving…".to_string()
            } else {
                " · saved".to_string()
            }
        };
        match self.stage {
            Stage::Block { block, episode } => {
                let b = &self.plan.blocks[block];
                let shown = (episode + 1).min(b.episodes);
                match b.kind {
                    BlockKind::Practice => {
                        format!("Practice · episode {shown} of {}{saved}", b.episodes)
                    }
                    BlockKind::Test => {
                        let nth = self.plan.blocks[..=block]
                            .iter()
                            .filter(|x| x.kind == BlockKind::Test)
                            .count();
                        format!(
                            "Block {nth} of {} ({}) · episode {shown} of {}{saved}",
                            self.plan.test_blocks(),
                            b.condition.label(),
                            b.episodes
                        )
                    }
                }
            }
            Stage::Complete => format!("Done{saved}"),
            _ => String::new(),
        }
    }

    /// The state the browser tests read.
    pub fn state_json(&self) -> String {
        let s = self.save.borrow();
        let stage = match self.stage {
            Stage::Consent => serde_json::json!({"stage": "consent"}),
            Stage::Instructions => serde_json::json!({"stage": "instructions"}),
            Stage::Block { block, episode } => {
                serde_json::json!({"stage": "block", "block": block, "episode": episode})
            }
            Stage::Questionnaire { after_block } => {
                serde_json::json!({"stage": "questionnaire", "after_block": after_block})
            }
            Stage::Complete => serde_json::json!({"stage": "complete"}),
        };
        serde_json::json!({
            "stage": stage,
            "playing": self.playing,
            // A finished block waiting for the copilot's training before the next stage.
            "closing": self.block_ending.is_some(),
            "session_id": self.session.session_id,
            "participant_number": self.session.participant_number,
            "order": self.session.order,
            "episodes": self.session.episodes.len(),
            "answers": self.session.answers.len(),
            "copilots": self.session.copilots.len(),
            "visits": self.session.visits,
            "resumed": self.resumed,
            "pending_writes": s.pending,
            "saved_writes": s.saved,
            "save_failed": s.failed,
            "upload": *self.upload.borrow(),
            "completed": self.session.completed_at.is_some(),
        })
        .to_string()
    }
}

/// Study-mode steps of the page's frame, called by [`App::frame`].
impl App {
    pub(super) fn study_episode_finished(&mut self, r: crate::experiments::EpisodeRecord) {
        let steps = std::mem::take(&mut self.game.steps);
        let clock = super::now();
        let Some(st) = self.study.as_mut() else {
            return;
        };
        let Stage::Block { block, episode } = st.stage else {
            return;
        };
        let b = st.plan.blocks[block].clone();
        let log = EpisodeLog::new(
            &st.session.study,
            &st.session.participant,
            &b,
            episode,
            &r,
            steps,
            st.episode_started_ms,
            clock,
        );
        st.write(
            episode_key(&st.sid(), &log),
            serde_json::to_string(&log).expect("an episode serializes"),
        );
        st.session.episodes.push(log);
        st.episode_started_ms = clock;
        if b.condition.assisted() && self.game.learning {
            st.copilot_dirty = true;
        }
        if episode + 1 >= b.episodes {
            st.playing = false;
            st.block_ending = Some(block);
        } else {
            st.stage = Stage::Block {
                block,
                episode: episode + 1,
            };
        }
    }

    /// After each frame: save the copilot once training ends, close a finished block.
    pub(super) fn study_after_frame(&mut self) {
        let pending = self.game.training().pending;
        let Some(st) = self.study.as_mut() else {
            return;
        };
        if st.playing && self.game.between() && st.episode_started_ms > 0.0 {
            // The next episode starts after the pause: time it from there.
            st.episode_started_ms = super::now();
        }
        if pending == 0 && st.copilot_dirty {
            st.copilot_dirty = false;
            let (body, _) = weights::save(
                &self.game.copilot,
                st.session.study.scene.name(),
                st.session.study.seed,
            );
            st.write(key(&st.sid(), "copilot"), crate::base64::encode(&body));
            if let Some(block) = st.block_ending {
                let snap = CopilotSnapshot {
                    block,
                    updates: self.game.copilot.dqn.updates,
                    safetensors_base64: crate::base64::encode(&body),
                };
                st.write(
                    key(&st.sid(), &format!("snap|{block:03}")),
                    serde_json::to_string(&snap).expect("a snapshot serializes"),
                );
                st.session.copilots.push(snap);
            }
        }
        if pending == 0 && !st.copilot_dirty && st.block_ending.take().is_some() {
            st.advance();
            render_stage(st, None);
        }
        set_text("study-bar", &st.progress_text());
    }

    fn start_block(&mut self, block: usize, episode: u32) {
        let refresh = self.refresh_hz();
        let backend = self.gpu.backend.clone();
        let Some(st) = self.study.as_mut() else {
            return;
        };
        let def = st.session.study.clone();
        let b = st.plan.blocks[block].clone();
        if st.session.environment.is_none() {
            let w = window();
            let num = |v: Result<JsValue, JsValue>| v.ok().and_then(|v| v.as_f64()).unwrap_or(0.0);
            st.session.environment = Some(Environment {
                user_agent: w.navigator().user_agent().unwrap_or_default(),
                window_width: num(w.inner_width()) as u32,
                window_height: num(w.inner_height()) as u32,
                device_pixel_ratio: w.device_pixel_ratio(),
                refresh_hz: refresh,
                backend,
                fullscreen: w
                    .document()
                    .is_some_and(|d| d.fullscreen_element().is_some()),
            });
            st.save_meta();
        }
        let seed = st.plan.block_seed(&b);
        // The copilot carries over from block to block.
        let copilot = std::mem::replace(&mut self.game.copilot, shipped_copilot(def.scene));
        let env = make_env_limited(def.scene, def.max_episode_steps);
        let mut game = match Game::with_env(env, b.condition.mode(), def.alpha, copilot, seed) {
            Ok(g) => g,
            Err(e) => {
                dom::show_fatal(&format!("The block could not start: {e}"));
                return;
            }
        };
        game.record_steps = true;
        game.learning = def.learn_online;
        game.between_episodes = f64::from(def.pause_between_episodes_s);
        game.restart_at(episode);
        self.game = game;
        self.exhaust.clear();
        st.stage = Stage::Block { block, episode };
        st.playing = true;
        st.episode_started_ms = super::now();
        hide_card();
        if let Ok(c) = by_id("game") {
            let _ = c.unchecked_into::<web_sys::HtmlElement>().focus();
        }
    }

    /// Median display refresh rate over the frames seen so far.
    fn refresh_hz(&self) -> f64 {
        let mut v: Vec<f64> = self
            .stats
            .interval
            .iter()
            .rev()
            .take(240)
            .copied()
            .filter(|x| *x > 1.0)
            .collect();
        if v.is_empty() {
            return 0.0;
        }
        v.sort_by(f64::total_cmp);
        1000.0 / v[v.len() / 2]
    }
}

fn card() -> Option<web_sys::HtmlElement> {
    by_id("study-card").ok().map(|e| e.unchecked_into())
}

fn show_card(html: &str) {
    if let Some(c) = card() {
        c.set_inner_html(html);
    }
    if let Ok(o) = by_id("study") {
        let _ = o.class_list().remove_1("hidden");
    }
}

fn hide_card() {
    if let Ok(o) = by_id("study") {
        let _ = o.class_list().add_1("hidden");
    }
}

fn paragraphs(text: &str) -> String {
    text.split("\n\n")
        .map(|p| format!("<p>{}</p>", esc(p)))
        .collect()
}

fn bindings(scene: SceneKind) -> &'static str {
    match scene {
        SceneKind::Lander => {
            "<p class=\"keys\">← → side engines · ↑ main engine · ↓ “keep doing what you do” (shares control without steering)</p>"
        }
        SceneKind::Quadrotor => {
            "<p class=\"keys\">← → ↑ move · ↓ descend · Q / E turn · Space “keep doing what you do”</p>"
        }
    }
}

fn click(id: &str, f: impl FnMut() + 'static) {
    if let Err(e) = dom::on_click(id, f) {
        dom::error(&e);
    }
}

/// Draws the card for the current stage and wires its buttons.
fn render_stage(st: &mut StudyRun, note: Option<&str>) {
    let def = st.session.study.clone();
    let note_html = note
        .map(|n| format!("<p class=\"note\">{}</p>", esc(n)))
        .unwrap_or_default();
    match st.stage {
        Stage::Consent => {
            show_card(&format!(
                "<h2>{}</h2>{note_html}{}<p class=\"small\">Participant: {}</p>\
                 <button id=\"study-consent\">I agree to take part</button> \
                 <button id=\"study-fullscreen\">Full screen</button>",
                esc(if def.title.is_empty() {
                    "Study"
                } else {
                    &def.title
                }),
                paragraphs(&def.consent),
                esc(&st.session.participant)
            ));
            click("study-fullscreen", || {
                if let Some(d) = window().document().and_then(|d| d.document_element()) {
                    let _ = d.request_fullscreen();
                }
            });
            click("study-consent", || {
                stamp_and_advance(|s| s.consented_at = Some(iso_now()))
            });
        }
        Stage::Instructions => {
            show_card(&format!(
                "<h2>How to play</h2>{note_html}{}{}<button id=\"study-instructed\">Start the practice</button>",
                paragraphs(&def.instructions),
                bindings(def.scene)
            ));
            click("study-instructed", || {
                stamp_and_advance(|s| s.instructed_at = Some(iso_now()))
            });
        }
        Stage::Block { block, episode } => {
            let b = st.plan.blocks[block].clone();
            let first_test = b.kind == BlockKind::Test
                && st.plan.blocks[..block]
                    .iter()
                    .all(|x| x.kind == BlockKind::Practice);
            let pause = if episode == 0 && block > 0 && !st.resumed {
                def.pause_between_blocks_s
            } else {
                0.0
            };
            let heading = match (b.kind, episode) {
                (_, e) if e > 0 => format!(
                    "Welcome back: continuing at episode {} of {}",
                    e + 1,
                    b.episodes
                ),
                (BlockKind::Practice, _) => "Practice".to_string(),
                (BlockKind::Test, _) if first_test => "The practice is over".to_string(),
                (BlockKind::Test, _) => "Next block".to_string(),
            };
            show_card(&format!(
                "<h2>{}</h2>{note_html}<p>{}: {} episodes.</p>{}\
                 <p id=\"study-countdown\"></p><button id=\"study-start\" disabled>Start</button>",
                esc(&heading),
                esc(b.condition.label()),
                b.episodes,
                bindings(def.scene)
            ));
            click("study-start", move || {
                with_app(|app| app.start_block(block, episode));
            });
            countdown(pause);
        }
        Stage::Questionnaire { after_block } => {
            let items = match after_block {
                Some(_) => &def.block_questions,
                None => &def.final_questions,
            };
            let mut html = String::from(match after_block {
                Some(_) => "<h2>About the block you just flew with the assistant</h2>",
                None => "<h2>A last few questions</h2>",
            });
            html.push_str(&note_html);
            html.push_str("<form id=\"study-form\" onsubmit=\"return false\">");
            for item in items {
                match item.kind {
                    ItemKind::Likert7 => {
                        html.push_str(&format!(
                            "<fieldset class=\"likert\"><legend>{}</legend><span class=\"small\">{}</span>",
                            esc(&item.text),
                            esc(&item.low)
                        ));
                        for v in 1..=7 {
                            html.push_str(&format!(
                                "<label><input type=\"radio\" name=\"q-{id}\" value=\"{v}\">{v}</label>",
                                id = esc(&item.id)
                            ));
                        }
                        html.push_str(&format!(
                            "<span class=\"small\">{}</span></fieldset>",
                            esc(&item.high)
                        ));
                    }
                    ItemKind::Text => html.push_str(&format!(
                        "<label class=\"text\">{}<textarea name=\"q-{}\" rows=\"3\"></textarea></label>",
                        esc(&item.text),
                        esc(&item.id)
                    )),
                }
            }
            html.push_str(
                "<p id=\"study-form-error\" class=\"error\"></p><button id=\"study-submit\">Continue</button></form>",
            );
            show_card(&html);
            click("study-submit", move || submit_answers(after_block));
        }
        Stage::Complete => {
            let code = def
                .completion_code
                .as_ref()
                .map(|c| {
                    format!(
                        "<p>Your completion code: <strong id=\"study-code\">{}</strong></p>",
                        esc(c)
                    )
                })
                .unwrap_or_default();
            show_card(&format!(
                "<h2>Thank you!</h2>{note_html}<p>The study is complete.</p>{code}\
                 <p id=\"study-upload\"></p>\
                 <p><button id=\"study-json\">Download my data (JSON)</button> \
                 <button id=\"study-csv\">Download a summary (CSV)</button></p>\
                 <p id=\"study-redirect\"></p>"
            ));
            click("study-json", || {
                with_app(|app| {
                    if let Some(st) = &app.study {
                        st.download_json();
                    }
                })
            });
            click("study-csv", || {
                with_app(|app| {
                    if let Some(st) = &app.study {
                        dom::download(
                            &format!("{}.csv", st.file_stem()),
                            Session::csv(std::slice::from_ref(&st.session)).as_bytes(),
                            "text/csv",
                        );
                    }
                })
            });
            finish(st);
        }
    }
}

/// Records a step of the participant's path (consent, instructions), saves it, moves on.
fn stamp_and_advance(stamp: impl FnOnce(&mut Session)) {
    with_app(|app| {
        if let Some(st) = app.study.as_mut() {
            stamp(&mut st.session);
            st.save_meta();
            st.advance();
            render_stage(st, None);
        }
    })
}

/// Enables the start button after `seconds`, counting down.
fn countdown(seconds: f32) {
    let end = super::now() + f64::from(seconds) * 1000.0;
    type Tick = Rc<RefCell<Option<Closure<dyn FnMut()>>>>;
    let tick: Tick = Rc::new(RefCell::new(None));
    let tick2 = tick.clone();
    *tick.borrow_mut() = Some(Closure::new(move || {
        let left = (end - super::now()) / 1000.0;
        if left > 0.0 {
            set_text(
                "study-countdown",
                &format!("Short break: {:.0} s", left.ceil()),
            );
            if let Some(cb) = tick2.borrow().as_ref() {
                let _ = window().set_timeout_with_callback_and_timeout_and_arguments_0(
                    cb.as_ref().unchecked_ref(),
                    200,
                );
            }
        } else {
            set_text("study-countdown", "");
            if let Ok(b) = by_id("study-start") {
                let _ = b.remove_attribute("disabled");
            }
            // Break the cycle: this closure is done.
            tick2.borrow_mut().take();
        }
    }));
    if let Some(cb) = tick.borrow().as_ref() {
        let _ = window()
            .set_timeout_with_callback_and_timeout_and_arguments_0(cb.as_ref().unchecked_ref(), 0);
    }
}

fn submit_answers(after_block: Option<usize>) {
    with_app(|app| {
        let Some(st) = app.study.as_mut() else { return };
        let def = st.session.study.clone();
        let items = match after_block {
            Some(_) => &def.block_questions,
            None => &def.final_questions,
        };
        let Some(doc) = window().document() else {
            return;
        };
        let mut answers = Answers {
            after_block,
            condition: after_block.map(|b| st.plan.blocks[b].condition),
            at: iso_now(),
            likert: Default::default(),
            text: Default::default(),
        };
        let mut missing = Vec::new();
        for item in items {
            match item.kind {
                ItemKind::Likert7 => {
                    let sel = format!("input[name=\"q-{}\"]:checked", item.id);
                    let v = doc
                        .query_selector(&sel)
                        .ok()
                        .flatten()
                        .and_then(|e| e.dyn_into::<web_sys::HtmlInputElement>().ok())
                        .and_then(|i| i.value().parse::<u8>().ok());
                    match v {
                        Some(v) => {
                            answers.likert.insert(item.id.clone(), v);
                        }
                        None if item.required => missing.push(item.text.clone()),
                        None => {}
                    }
                }
                ItemKind::Text => {
                    let sel = format!("textarea[name=\"q-{}\"]", item.id);
                    if let Some(t) = doc
                        .query_selector(&sel)
                        .ok()
                        .flatten()
                        .and_then(|e| e.dyn_into::<web_sys::HtmlTextAreaElement>().ok())
                    {
                        let v = t.value();
                        if !v.trim().is_empty() {
                            answers.text.insert(item.id.clone(), v);
                        }
                    }
                }
            }
        }
        if !missing.is_empty() {
            set_text(
                "study-form-error",
                &format!("Please answer: {}", missing.join(" · ")),
            );
            return;
        }
        st.session.answers.push(answers);
        st.save_meta();
        st.advance();
        render_stage(st, None);
    });
}

/// The completion screen's upload (if the study names one) and redirect.
fn finish(st: &StudyRun) {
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

/// Wires the study into a running page: the first card, and the test hook.
pub fn install(app: &Rc<RefCell<App>>, note: Option<String>) -> Result<(), String> {
    APP.with(|a| *a.borrow_mut() = Some(app.clone()));
    if let Ok(b) = window()
        .document()
        .ok_or("no document")?
        .body()
        .ok_or("no body")
    {
        let _ = b.class_list().add_1("study-mode");
    }
    {
        let mut a = app.borrow_mut();
        let st = a.study.as_mut().ok_or("not a study")?;
        render_stage(st, note.as_deref());
    }
    let a = app.clone();
    let hook = Closure::<dyn Fn() -> String>::new(move || {
        a.borrow()
            .study
            .as_ref()
            .map(StudyRun::state_json)
            .unwrap_or_default()
    });
    js_sys::Reflect::set(&window(), &JsValue::from_str("saStudy"), hook.as_ref())
        .map_err(|_| "cannot set window.saStudy")?;
    hook.forget();
    click("study-save-now", || {
        with_app(|app| {
            if let Some(st) = &app.study {
                st.download_json();
            }
        })
    });
    Ok(())
}

/// The researcher page (`?researcher`): the sessions stored in this browser, with exports.
pub async fn researcher() -> Result<(), String> {
    let db = Db::open().await?;
    let sessions = all_sessions(&db).await?;
    let Ok(root) = by_id("researcher") else {
        return Err("the page has no #researcher element".into());
    };
    let mut html = format!(
        "<h2>Study sessions stored in this browser ({})</h2>\
         <p><button id=\"all-json\">Export all (JSON)</button> <button id=\"all-csv\">Export all (CSV)</button></p>\
         <table><tr><th>session</th><th>started</th><th>episodes</th><th>answers</th><th>completed</th><th></th></tr>",
        sessions.len()
    );
    for (i, s) in sessions.iter().enumerate() {
        html.push_str(&format!(
            "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td><button id=\"json-{i}\">JSON</button> <button id=\"csv-{i}\">CSV</button></td></tr>",
            esc(&s.session_id),
            esc(&s.started_at),
            s.episodes.len(),
            s.answers.len(),
            s.completed_at.as_deref().map(esc).unwrap_or_else(|| "no".into())
        ));
    }
    html.push_str("</table>");
    root.set_inner_html(&html);
    let _ = root.class_list().remove_1("hidden");
    let sessions = Rc::new(sessions);
    let stem = |s: &Session| -> String {
        s.session_id
            .chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || "-_.".contains(c) {
                    c
                } else {
                    '_'
                }
            })
            .collect()
    };
    for i in 0..sessions.len() {
        let ss = sessions.clone();
        click(&format!("json-{i}"), move || {
            let s = &ss[i];
            let body = serde_json::to_string(s).expect("a session serializes");
            dom::download(
                &format!("study-{}.json", stem(s)),
                body.as_bytes(),
                "application/json",
            );
        });
        let ss = sessions.clone();
        click(&format!("csv-{i}"), move || {
            let s = &ss[i];
            dom::download(
                &format!("study-{}.csv", stem(s)),
                Session::csv(std::slice::from_ref(s)).as_bytes(),
                "text/csv",
            );
        });
    }
    let ss = sessions.clone();
    click("all-json", move || {
        let body = serde_json::to_string(&*ss).expect("sessions serialize");
        dom::download("study-sessions.json", body.as_bytes(), "application/json");
    });
    let ss = sessions.clone();
    click("all-csv", move || {
        dom::download(
            "study-sessions.csv",
            Session::csv(&ss).as_bytes(),
            "text/csv",
        );
    });
    dom::loaded_plain();
    Ok(())
}
