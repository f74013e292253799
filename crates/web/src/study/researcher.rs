//! The researcher page (`?researcher`): every study session stored in this browser, with
//! exports.

use std::rc::Rc;

use super::cards::click;
use super::persistence::all_sessions;
use crate::dom::{self, by_id};
use crate::error::PageError;
use crate::idb::Db;
use sa_study::cards::esc;
use sa_study::record::{Session, file_safe};

/// The researcher page (`?researcher`): the sessions stored in this browser, with exports.
pub async fn show() -> Result<(), PageError> {
    let db = Db::open().await?;
    let (sessions, damaged) = all_sessions(&db).await?;
    let Ok(root) = by_id("researcher") else {
        return Err(PageError::NoElement("researcher".into()));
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
    if !damaged.is_empty() {
        html.push_str(&format!(
            "<h3 class=\"error\">{} stored sessions could not be read</h3><ul id=\"damaged\">",
            damaged.len()
        ));
        for (sid, why) in &damaged {
            html.push_str(&format!("<li>{}: {}</li>", esc(sid), esc(why)));
        }
        html.push_str("</ul>");
    }
    root.set_inner_html(&html);
    let _ = root.class_list().remove_1("hidden");
    let sessions = Rc::new(sessions);
    let stem = |s: &Session| file_safe(&s.session_id);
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
