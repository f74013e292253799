//! The free-play page's settings from its URL
//! (`?scene=lander&preset=paper&mode=human-copilot&alpha=0.6&seed=0&decoder=raw&view=top`).
//!
//! Contract: every parameter is checked before anything starts. A value that does not parse
//! is refused with the parameter's name; a parameter the page does not know (a misspelling
//! such as `alhpa`, or `Mode` for `mode`) is refused too, naming the nearest known one, so a
//! link that does not say what its author meant never starts a game that looks right.

use crate::Mode;
use sa_agent::sharing::{SharingRule, check_alpha};
use sa_episode::pilots::decoding::{DecoderKind, goal_candidates};
use sa_render::Camera;
use sa_sim::{Preset, SceneKind};

/// A URL parameter that is unknown or has a bad value.
#[derive(Debug, PartialEq, thiserror::Error)]
#[error("URL parameter '{name}': {message}")]
pub struct ParamError {
    pub name: String,
    pub message: String,
}

impl ParamError {
    fn bad(name: &str, message: String) -> ParamError {
        ParamError {
            name: name.to_string(),
            message,
        }
    }
}

/// What free play reads (and `researcher`, the page's other entry; `study` goes to the
/// study's own parser).
pub const FREE_PLAY_PARAMS: [&str; 11] = [
    "scene",
    "preset",
    "mode",
    "alpha",
    "assist",
    "copilot",
    "seed",
    "decoder",
    "view",
    "researcher",
    "study",
];

/// Refuses the first parameter not in `known` (marketing `utm_` tags pass), naming the
/// nearest known one.
pub fn refuse_unknown(params: &[(String, String)], known: &[&str]) -> Result<(), ParamError> {
    for (name, _) in params {
        if known.contains(&name.as_str()) || name.starts_with("utm_") {
            continue;
        }
        let hint = match sa_study::nearest(name, known) {
            Some(k) => format!("; did you mean '{k}'?"),
            None => String::new(),
        };
        return Err(ParamError::bad(
            name,
            format!(
                "this page has no such parameter{hint} (it reads: {})",
                known.join(", ")
            ),
        ));
    }
    Ok(())
}

/// Free play's settings, from the URL
/// (`?scene=lander&preset=paper&mode=human-copilot&alpha=0.6&seed=0&decoder=raw`).
#[derive(Debug)]
pub struct Settings {
    pub scene: SceneKind,
    pub preset: Preset,
    pub mode: Mode,
    pub alpha: f32,
    pub seed: u64,
    /// What the copilot is told of the pilot (`decoder=raw|bayes|lstm`, default raw as in
    /// the paper's user study).
    pub decoder: DecoderKind,
    /// `view=top|fpv` (default: the scene's; the quadrotor's own camera, as in the paper).
    pub camera: Camera,
    /// How the copilot shares control (`assist=equation3|intervention`, or intervention's
    /// variants; default the preset's rule: equation 3 under the paper's).
    pub assist: SharingRule,
    /// `copilot=recurrent`: a recurrent copilot (an LSTM over its past inputs,
    /// [`crate::PAGE_RECURRENCE`]) instead of the feed-forward one (`copilot=shipped`,
    /// the default).
    pub recurrent: bool,
}

pub fn settings(params: &[(String, String)]) -> Result<Settings, ParamError> {
    refuse_unknown(params, &FREE_PLAY_PARAMS)?;
    let get = |k: &str| params.iter().find(|(n, _)| n == k).map(|(_, v)| v.as_str());
    let scene = match get("scene") {
        Some(s) => s
            .parse::<SceneKind>()
            .map_err(|e| ParamError::bad("scene", e.to_string()))?,
        None => SceneKind::Lander,
    };
    let preset = match get("preset") {
        Some(p) => p
            .parse::<Preset>()
            .map_err(|e| ParamError::bad("preset", e.to_string()))?,
        None => Preset::Paper,
    };
    let mode = match get("mode") {
        Some(m) => Mode::parse(m).map_err(|e| ParamError::bad("mode", e.to_string()))?,
        None => Mode::HumanCopilot,
    };
    let alpha = match get("alpha") {
        Some(a) => {
            let v: f32 = a
                .parse()
                .map_err(|_| ParamError::bad("alpha", format!("'{a}' is not a number")))?;
            check_alpha(v).map_err(|e| ParamError::bad("alpha", e.to_string()))?
        }
        None => 0.6,
    };
    let seed = match get("seed") {
        Some(s) => s
            .parse()
            .map_err(|_| ParamError::bad("seed", format!("'{s}' is not a whole number")))?,
        None => 0,
    };
    let decoder = match get("decoder") {
        Some(d) => {
            let d = d
                .parse::<DecoderKind>()
                .map_err(|e| ParamError::bad("decoder", e.to_string()))?;
            // The Bayesian decoder needs a finite set of goals to weigh.
            if d == DecoderKind::Bayes {
                goal_candidates(scene).map_err(|e| ParamError::bad("decoder", e.to_string()))?;
            }
            d
        }
        None => DecoderKind::Raw,
    };
    let camera = match get("view") {
        Some(v) => v
            .parse::<Camera>()
            .map_err(|e| ParamError::bad("view", e.to_string()))?,
        None => Camera::default_for(scene),
    };
    if !camera.fits(scene) {
        return Err(ParamError::bad(
            "view",
            format!(
                "the {} has no '{}' view (only top)",
                scene.name(),
                camera.name()
            ),
        ));
    }
    let assist = match get("assist") {
        Some(a) => {
            let rule = a
                .parse::<SharingRule>()
                .map_err(|e| ParamError::bad("assist", e.to_string()))?;
            rule.check_alpha(get("alpha").is_some())
                .map_err(|e| ParamError::bad("alpha", e.to_string()))?;
            rule
        }
        None => SharingRule::of(preset),
    };
    let recurrent = match get("copilot") {
        None | Some("shipped") => false,
        Some("recurrent") => true,
        Some(other) => {
            return Err(ParamError::bad(
                "copilot",
                format!("'{other}' is not a copilot here (shipped or recurrent)"),
            ));
        }
    };
    Ok(Settings {
        scene,
        preset,
        mode,
        alpha,
        seed,
        decoder,
        camera,
        assist,
        recurrent,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(q: &str) -> Vec<(String, String)> {
        sa_study::query_pairs(q)
    }

    #[test]
    fn a_link_picks_the_assist_rule_and_refuses_bogus_or_an_alpha_with_intervention() {
        assert_eq!(
            settings(&params("?")).unwrap().assist,
            SharingRule::Equation3
        );
        let s = settings(&params("?assist=intervention")).unwrap();
        assert!(!s.assist.takes_alpha());
        let e = settings(&params("?assist=bogus")).unwrap_err();
        assert_eq!(e.name, "assist");
        assert!(
            e.message
                .contains("equation3, cascade, intervention, diffusion or ida"),
            "{e}"
        );
        let e = settings(&params("?assist=intervention&alpha=0.5")).unwrap_err();
        assert_eq!(e.name, "alpha");
        assert!(e.message.contains("no alpha"), "{e}");
        // The diffusion copilot: its level in the name, no alpha, a level out of range named.
        let s = settings(&params("?assist=diffusion-0.3")).unwrap();
        assert_eq!(s.assist.name(), "diffusion-0.300");
        let e = settings(&params("?assist=diffusion&alpha=0.5")).unwrap_err();
        assert_eq!(e.name, "alpha");
        assert!(e.message.contains("gamma"), "{e}");
        let e = settings(&params("?assist=ida-2")).unwrap_err();
        assert_eq!(e.name, "assist");
        assert!(e.message.contains("gamma must be in [0, 1]"), "{e}");
        let e = settings(&params("?asist=intervention")).unwrap_err();
        assert!(e.message.contains("did you mean 'assist'"), "{e}");
    }

    #[test]
    fn a_link_may_ask_for_the_recurrent_copilot() {
        assert!(!settings(&params("?")).unwrap().recurrent);
        assert!(settings(&params("?copilot=recurrent")).unwrap().recurrent);
        let e = settings(&params("?copilot=lstm")).unwrap_err();
        assert_eq!(e.name, "copilot");
        assert!(e.message.contains("shipped or recurrent"), "{e}");
    }

    #[test]
    fn a_good_link_reads_its_settings() {
        let s = settings(&params("?mode=laggy-copilot&alpha=0.8&seed=3")).unwrap();
        assert_eq!((s.alpha, s.seed), (0.8, 3));
        assert_eq!(s.scene, SceneKind::Lander);
    }

    /// `alhpa=0.5` and `Mode=copilot` were once ignored and the game started with the
    /// defaults, although the README said a bad parameter stops the page.
    #[test]
    fn misspelled_and_unknown_parameters_are_refused_with_the_nearest_name() {
        let e = settings(&params("?alhpa=0.5")).unwrap_err();
        assert_eq!(e.name, "alhpa");
        assert!(e.message.contains("did you mean 'alpha'"), "{e}");
        let e = settings(&params("?Mode=copilot")).unwrap_err();
        assert!(e.message.contains("did you mean 'mode'"), "{e}");
        let e = settings(&params("?zzzzzz=1")).unwrap_err();
        assert!(!e.message.contains("did you mean"), "{e}");
        assert!(settings(&params("?utm_source=mail")).is_ok());
    }

    #[test]
    fn bad_values_are_named() {
        for (q, name) in [
            ("?alpha=2", "alpha"),
            ("?seed=x", "seed"),
            ("?scene=moon", "scene"),
            ("?scene=quadrotor&decoder=bayes&view=top", "decoder"),
        ] {
            let e = settings(&params(q)).unwrap_err();
            assert_eq!(e.name, name, "{q}: {e}");
        }
    }
}
