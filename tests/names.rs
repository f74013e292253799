//! The names a person types (URL parameters, study files, CLI arguments) and the names the
//! records hold (serde) are written twice for these types: a `name()` table and a `FromStr`
//! beside serde's renames. Until they come from one source, this pins that all three agree
//! for every variant, so a renamed variant cannot read back as another.
#![cfg(not(target_arch = "wasm32"))]

use std::fmt::Debug;
use std::str::FromStr;

use serde::Serialize;

/// `name(v)` is what serde writes for `v`, and what `FromStr` reads back as `v`.
fn agree<T>(all: &[T], name: impl Fn(&T) -> String)
where
    T: Serialize + FromStr + PartialEq + Debug,
{
    for v in all {
        let n = name(v);
        assert_eq!(
            serde_json::to_value(v).unwrap(),
            serde_json::Value::String(n.clone()),
            "{v:?}: name() and serde disagree"
        );
        assert!(
            n.parse::<T>().is_ok_and(|back| back == *v),
            "{v:?}: '{n}' does not parse back"
        );
    }
}

#[test]
fn every_name_table_agrees_with_serde_and_parses_back() {
    use sa_sim::{Outcome, Preset, SceneKind};
    agree(&Preset::ALL, |p| p.name().into());
    agree(&[SceneKind::Lander, SceneKind::Quadrotor], |s| {
        s.name().into()
    });
    agree(&sa_episode::pilots::PilotKind::ALL, |p| p.name().into());
    agree(&sa_episode::pilots::decoding::DecoderKind::ALL, |d| {
        d.name().into()
    });
    agree(&sa_study::Condition::ALL, |c| c.name().into());
    agree(&sa_experiments::plan::ExperimentKind::ALL, |e| {
        e.name().into()
    });
    // Outcomes are only written (records, hashes): serde's name and name() agree.
    for o in Outcome::ALL {
        assert_eq!(
            serde_json::to_value(o).unwrap(),
            serde_json::Value::String(o.name().into())
        );
    }
}
