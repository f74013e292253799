//! A small promise-based wrapper over IndexedDB: one database, one object store of string
//! values under string keys.
//!
//! Contract: `put` resolves only once its transaction has completed (the browser has
//! committed the write), so a record reported saved survives closing the tab; every failure
//! is a [`PageError`], never a panic.

use wasm_bindgen::JsCast;
use wasm_bindgen::prelude::*;
use wasm_bindgen_futures::JsFuture;

use super::error::PageError;

const DB_NAME: &str = "shared-autonomy";
const STORE: &str = "records";

#[derive(Clone)]
pub struct Db(web_sys::IdbDatabase);

fn js_err(what: &'static str, e: JsValue) -> PageError {
    PageError::browser(what, e)
}

/// Resolves with the request's result on success, rejects on error.
async fn request(req: &web_sys::IdbRequest) -> Result<JsValue, JsValue> {
    let req2 = req.clone();
    let promise = js_sys::Promise::new(&mut |resolve, reject| {
        let r = req2.clone();
        let ok = Closure::once_into_js(move || {
            let _ = resolve.call1(&JsValue::NULL, &r.result().unwrap_or(JsValue::UNDEFINED));
        });
        let r = req2.clone();
        let fail = Closure::once_into_js(move || {
            let e = r
                .error()
                .ok()
                .flatten()
                .map(JsValue::from)
                .unwrap_or_else(|| JsValue::from_str("request failed"));
            let _ = reject.call1(&JsValue::NULL, &e);
        });
        req2.set_onsuccess(Some(ok.unchecked_ref()));
        req2.set_onerror(Some(fail.unchecked_ref()));
    });
    JsFuture::from(promise).await
}

/// Resolves when the transaction commits, rejects when it aborts or fails.
async fn committed(tx: &web_sys::IdbTransaction) -> Result<(), JsValue> {
    let tx2 = tx.clone();
    let promise = js_sys::Promise::new(&mut |resolve, reject| {
        let ok = Closure::once_into_js(move || {
            let _ = resolve.call0(&JsValue::NULL);
        });
        let reject2 = reject.clone();
        let fail = Closure::once_into_js(move || {
            let _ = reject.call1(&JsValue::NULL, &JsValue::from_str("the write failed"));
        });
        let abort = Closure::once_into_js(move || {
            let _ = reject2.call1(
                &JsValue::NULL,
                &JsValue::from_str("the write was aborted (storage full?)"),
            );
        });
        tx2.set_oncomplete(Some(ok.unchecked_ref()));
        tx2.set_onerror(Some(fail.unchecked_ref()));
        tx2.set_onabort(Some(abort.unchecked_ref()));
    });
    JsFuture::from(promise).await.map(|_| ())
}

impl Db {
    pub async fn open() -> Result<Db, PageError> {
        let factory = web_sys::window()
            .ok_or(PageError::NoIndexedDb)?
            .indexed_db()
            .map_err(|e| js_err("IndexedDB is not available", e))?
            .ok_or(PageError::NoIndexedDb)?;
        let req = factory
            .open_with_u32(DB_NAME, 1)
            .map_err(|e| js_err("opening IndexedDB", e))?;
        let req2 = req.clone();
        let upgrade = Closure::once_into_js(move || {
            if let Ok(db) = req2
                .result()
                .and_then(|r| r.dyn_into::<web_sys::IdbDatabase>())
                && !db.object_store_names().contains(STORE)
            {
                let _ = db.create_object_store(STORE);
            }
        });
        req.set_onupgradeneeded(Some(upgrade.unchecked_ref()));
        let db = request(&req)
            .await
            .map_err(|e| js_err("opening IndexedDB", e))?;
        Ok(Db(db.unchecked_into()))
    }

    fn store(
        &self,
        mode: web_sys::IdbTransactionMode,
    ) -> Result<(web_sys::IdbTransaction, web_sys::IdbObjectStore), PageError> {
        let tx = self
            .0
            .transaction_with_str_and_mode(STORE, mode)
            .map_err(|e| js_err("starting a transaction", e))?;
        let store = tx
            .object_store(STORE)
            .map_err(|e| js_err("opening the store", e))?;
        Ok((tx, store))
    }

    /// Stores `value` under `key` and waits for the commit.
    pub async fn put(&self, key: &str, value: &JsValue) -> Result<(), PageError> {
        let (tx, store) = self.store(web_sys::IdbTransactionMode::Readwrite)?;
        store
            .put_with_key(value, &JsValue::from_str(key))
            .map_err(|e| js_err("writing", e))?;
        committed(&tx).await.map_err(|e| js_err("saving", e))
    }

    pub async fn get(&self, key: &str) -> Result<Option<String>, PageError> {
        let (_tx, store) = self.store(web_sys::IdbTransactionMode::Readonly)?;
        let req = store
            .get(&JsValue::from_str(key))
            .map_err(|e| js_err("reading", e))?;
        let v = request(&req).await.map_err(|e| js_err("reading", e))?;
        Ok(v.as_string())
    }

    /// Every (key, value) whose key starts with `prefix`, in key order.
    pub async fn with_prefix(&self, prefix: &str) -> Result<Vec<(String, String)>, PageError> {
        let (_tx, store) = self.store(web_sys::IdbTransactionMode::Readonly)?;
        // Every key with the prefix sorts between the prefix and the prefix + U+FFFF.
        let range = web_sys::IdbKeyRange::bound(
            &JsValue::from_str(prefix),
            &JsValue::from_str(&format!("{prefix}\u{ffff}")),
        )
        .map_err(|e| js_err("key range", e))?;
        let keys_req = store
            .get_all_keys_with_key(&range)
            .map_err(|e| js_err("listing", e))?;
        let values_req = store
            .get_all_with_key(&range)
            .map_err(|e| js_err("listing", e))?;
        let keys: js_sys::Array = request(&keys_req)
            .await
            .map_err(|e| js_err("listing", e))?
            .unchecked_into();
        let values: js_sys::Array = request(&values_req)
            .await
            .map_err(|e| js_err("listing", e))?
            .unchecked_into();
        Ok(keys
            .iter()
            .zip(values.iter())
            .filter_map(|(k, v)| Some((k.as_string()?, v.as_string()?)))
            .collect())
    }
}
