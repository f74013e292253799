//! What a copilot is told of its pilot (the paper's section 4), and the copilots built for
//! each choice: the raw action embedding (no pilot model), a goal decoded by Bayesian
//! inference with the optimal pilot as the known user model, or a goal predicted by an LSTM
//! trained on the pilot's rollouts (known goal space).
//!
//! Contract: [`assisted_copilot`] is the constructor the CLI, the experiments and the
//! page use for an assisted copilot, so a decoder is wired the same way everywhere. The
//! Bayesian decoder's user model is the preset's shipped optimal pilot; its candidate goals
//! are the scene's finite goal set (the lander's nine pad places). A warm start copies that
//! pilot's goal-conditioned network into the copilot, whose decoded input has the same layout.
//! The LSTM decoders ship in `assets/decoders/` (`sa train-goal-decoder`), one per scene for
//! its laggy pilot (and the lander's under the authors' preset), compiled in.

use core::fmt;
use core::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use super::{OptimalPilot, PilotKind};
use crate::shipped::Shipped;
use sa_agent::copilot::{Copilot, PilotInput};
use sa_agent::decoder::{BayesGoalDecoder, GoalDecoder, LstmGoalDecoder};
use sa_agent::diffusion::DiffusionPolicy;
use sa_agent::dqn::DqnConfig;
use sa_agent::encoder::Recurrence;
use sa_agent::intervention::GoalValue;
use sa_agent::sharing::SharingRule;
use sa_agent::weights::{self, WeightsError};
use sa_sim::{Preset, SceneKind};

/// How the copilot learns of the pilot's intent.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DecoderKind {
    /// A one-hot of the pilot's action (the paper's main setting and its user study).
    #[default]
    Raw,
    /// The most probable goal under a known pilot model (Bayesian goal inference).
    Bayes,
    /// The goal an LSTM predicts from the pilot's observations and actions so far.
    Lstm,
}

impl DecoderKind {
    pub const ALL: [DecoderKind; 3] = [DecoderKind::Raw, DecoderKind::Bayes, DecoderKind::Lstm];

    pub fn name(self) -> &'static str {
        match self {
            DecoderKind::Raw => "raw",
            DecoderKind::Bayes => "bayes",
            DecoderKind::Lstm => "lstm",
        }
    }
}

impl fmt::Display for DecoderKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum DecodingError {
    #[error("unknown decoder '{0}' (raw, bayes or lstm)")]
    Unknown(String),
    #[error(
        "the Bayesian decoder needs a fixed set of candidate goals; the {0} scene's goal (a bearing from the drone) has none"
    )]
    NoGoalSet(&'static str),
    #[error(
        "a warm start needs a decoded goal: the raw copilot's input is not the pilot network's"
    )]
    WarmStartNeedsGoal,
    #[error("beta must be a finite number >= 0, not {0}")]
    Beta(f32),
    #[error("this copilot reads {found}, not what the {decoder} decoder gives")]
    Mismatch {
        decoder: &'static str,
        found: &'static str,
    },
    #[error("{0}")]
    Network(String),
    #[error(transparent)]
    WarmStart(#[from] sa_agent::copilot::WarmStartError),
    #[error("the shipped goal decoder does not load: {0}")]
    Weights(#[from] WeightsError),
}

impl FromStr for DecoderKind {
    type Err = DecodingError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        DecoderKind::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| DecodingError::Unknown(s.to_string()))
    }
}

/// The decoder's rationality: how sharply the pilot model prefers its best action. Chosen
/// on held-out episodes (`sa choose-beta`, docs/results.md): the authors used 1000.
pub const DEFAULT_BETA: f32 = 3.0;

/// The goals a Bayesian decoder weighs: the lander's nine pad places, as the goal slot holds
/// them (the pad centre, normalised to the half-width: chunk k of 1..=9 is k / 5 - 1).
pub fn goal_candidates(scene: SceneKind) -> Result<Vec<Vec<f32>>, DecodingError> {
    match scene {
        // The lander's set is the same at every state.
        SceneKind::Lander => Ok(scene.goal_candidates(&[])),
        SceneKind::Quadrotor => Err(DecodingError::NoGoalSet(scene.name())),
    }
}

/// The Bayesian decoder for a scene under a preset: the preset's optimal pilot as the model.
pub fn bayes_decoder(
    scene: SceneKind,
    preset: Preset,
    beta: f32,
) -> Result<BayesGoalDecoder, DecodingError> {
    if !beta.is_finite() || beta < 0.0 {
        return Err(DecodingError::Beta(beta));
    }
    let candidates = goal_candidates(scene)?;
    let pilot = OptimalPilot::shipped_for(scene, preset);
    BayesGoalDecoder::new(
        pilot.network().q_network(),
        scene.spec().obs_dim,
        candidates,
        beta,
    )
    .ok_or_else(|| DecodingError::Network("the pilot network does not take [obs; goal]".into()))
}

/// The shipped LSTM goal decoder for a scene under a preset (trained on its laggy pilot).
pub fn lstm_decoder(scene: SceneKind, preset: Preset) -> Result<LstmGoalDecoder, DecodingError> {
    let body = crate::shipped::Shipped::goal_decoder(scene, preset).bytes();
    let spec = scene.spec();
    let (net, _) = weights::load_goal_decoder(
        body,
        scene.name(),
        spec.obs_dim + spec.actions.len(),
        spec.goal_dim,
    )?;
    LstmGoalDecoder::new(net, spec.obs_dim, spec.actions.len())
        .ok_or_else(|| DecodingError::Network("the goal decoder's input size".into()))
}

/// The decoder a plan names (`None` for the raw embedding).
fn make_decoder(
    scene: SceneKind,
    preset: Preset,
    decoder: DecoderKind,
    beta: f32,
) -> Result<Option<Box<dyn GoalDecoder>>, DecodingError> {
    Ok(match decoder {
        DecoderKind::Raw => None,
        DecoderKind::Bayes => Some(Box::new(bayes_decoder(scene, preset, beta)?)),
        DecoderKind::Lstm => Some(Box::new(lstm_decoder(scene, preset)?)),
    })
}

/// The alpha a copilot runs at by default with the laggy and noisy pilots, for each way of
/// telling it about the pilot: the alpha with the highest mean return over the last 100 of
/// 500 training episodes among 0.1, 0.3, 0.5 and 0.8, measured on seeds 1000-1002 (never
/// the reported seeds 0-9): `sa experiment decoders --seed 1000 --seeds 3 --alphas
/// 0.1,0.3,0.5,0.8` (docs/results.md, "Goal decoding"). `learn` false is the warm start
/// measured as it is. `None` for other pilots.
pub fn chosen_alpha(
    pilot: PilotKind,
    decoder: DecoderKind,
    warm_start: bool,
    learn: bool,
) -> Option<f32> {
    use DecoderKind::*;
    use PilotKind::{Laggy, Noisy};
    Some(match (pilot, decoder, warm_start, learn) {
        (Laggy, Raw, ..) => 0.5,
        (Noisy, Raw, ..) => 0.8,
        (Laggy, Bayes, false, _) => 0.8,
        (Noisy, Bayes, false, _) => 0.8,
        (Laggy, Bayes, true, true) => 0.3,
        (Noisy, Bayes, true, true) => 0.5,
        (Laggy, Bayes, true, false) => 0.3,
        (Noisy, Bayes, true, false) => 0.8,
        (Laggy, Lstm, false, _) => 0.8,
        (Noisy, Lstm, false, _) => 0.8,
        (Laggy, Lstm, true, true) => 0.3,
        (Noisy, Lstm, true, true) => 0.8,
        (Laggy, Lstm, true, false) => 0.5,
        (Noisy, Lstm, true, false) => 0.8,
        _ => return None,
    })
}

/// What an assisted copilot is built from, beside its learner's settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CopilotPlan {
    pub decoder: DecoderKind,
    pub beta: f32,
    /// Start from the optimal pilot's goal-conditioned weights (decoded goals only).
    pub warm_start: bool,
    /// Learn with the shaping of the decoded goal (see `Copilot::shaping_goal`).
    #[serde(default = "yes")]
    pub decoded_shaping: bool,
    /// How control is shared; `None`: the preset's rule (equation 3, or the authors'
    /// cascade).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sharing: Option<SharingRule>,
}

fn yes() -> bool {
    true
}

impl Default for CopilotPlan {
    fn default() -> Self {
        CopilotPlan {
            decoder: DecoderKind::Raw,
            beta: DEFAULT_BETA,
            warm_start: false,
            decoded_shaping: true,
            sharing: None,
        }
    }
}

/// A loaded copilot made ready for a decoder: a decoded one gets the decoder (saved files
/// hold the network, not the decoder), a raw one is checked to read the one-hot. Refused
/// when the copilot's input is not the decoder's.
pub fn attach_decoder(
    copilot: Copilot,
    scene: SceneKind,
    preset: Preset,
    decoder: DecoderKind,
    beta: f32,
) -> Result<Copilot, DecodingError> {
    match (decoder, copilot.input_mode) {
        (DecoderKind::Raw, PilotInput::OneHot) => Ok(copilot),
        (DecoderKind::Bayes | DecoderKind::Lstm, PilotInput::Decoded { dim })
            if dim == scene.spec().goal_dim =>
        {
            let d = make_decoder(scene, preset, decoder, beta)?.expect("a decoder");
            let mut c = copilot.with_decoder(d);
            c.shape_decoded = true;
            Ok(c)
        }
        (d, input) => Err(DecodingError::Mismatch {
            decoder: d.name(),
            found: match input {
                PilotInput::OneHot => "the pilot's raw action",
                PilotInput::None => "nothing of the pilot",
                PilotInput::Goal { .. } => "the true goal",
                PilotInput::Decoded { .. } => "a decoded goal",
            },
        }),
    }
}

/// An assisted copilot for a scene under a preset (see the module contract); the sharing
/// rule is the preset's.
pub fn assisted_copilot(
    scene: SceneKind,
    preset: Preset,
    plan: CopilotPlan,
    cfg: DqnConfig,
    seed: u64,
) -> Result<Copilot, DecodingError> {
    let spec = scene.spec();
    let copilot = match plan.decoder {
        DecoderKind::Raw if plan.warm_start => return Err(DecodingError::WarmStartNeedsGoal),
        DecoderKind::Raw => Copilot::new(spec.obs_dim, spec.actions, PilotInput::OneHot, cfg, seed),
        DecoderKind::Bayes | DecoderKind::Lstm => {
            let decoder = make_decoder(scene, preset, plan.decoder, plan.beta)?.expect("a decoder");
            let mut c = Copilot::new(
                spec.obs_dim,
                spec.actions,
                PilotInput::Decoded { dim: spec.goal_dim },
                cfg,
                seed,
            )
            .with_decoder(decoder);
            c.shape_decoded = plan.decoded_shaping;
            if plan.warm_start {
                c.warm_start_from(OptimalPilot::shipped_for(scene, preset).network())?;
            }
            c
        }
    };
    Ok(share_by(
        copilot,
        scene,
        preset,
        plan.sharing.unwrap_or(SharingRule::of(preset)),
    ))
}

/// Intervention's judge for a scene under a preset: the shipped optimal pilot's
/// goal-conditioned network, over the scene's goal candidates.
pub fn intervention_judge(scene: SceneKind, preset: Preset) -> GoalValue {
    let net = OptimalPilot::shipped_for(scene, preset)
        .network()
        .q_network();
    GoalValue::new(
        net,
        scene,
        format!("the shipped optimal pilot ({preset} preset)"),
    )
    .expect("the shipped optimal pilot takes [observation; goal]")
}

/// The shipped diffusion copilot of a scene under a preset (`Shipped::diffusion`).
pub fn shipped_diffusion(scene: SceneKind, preset: Preset) -> DiffusionPolicy {
    let asset = Shipped::diffusion(scene, preset);
    sa_agent::diffusion::load(
        asset.bytes(),
        scene,
        format!("the shipped diffusion copilot ({preset} preset)"),
    )
    .unwrap_or_else(|e| panic!("{} is not a diffusion copilot: {e}", asset.path()))
    .0
}

/// The copilot sharing control by `rule`; intervention gets its judge
/// ([`intervention_judge`]), the diffusion rules the shipped diffusion copilot (and IDA the
/// judge too). The one place a rule is attached, so the CLI, the experiments and the page
/// judge alike.
pub fn share_by(copilot: Copilot, scene: SceneKind, preset: Preset, rule: SharingRule) -> Copilot {
    match rule {
        SharingRule::Intervention(i) => {
            copilot.with_intervention(i, intervention_judge(scene, preset))
        }
        SharingRule::Diffusion(d) => copilot
            .with_diffusion(
                d,
                shipped_diffusion(scene, preset),
                d.ida.then(|| intervention_judge(scene, preset)),
            )
            .expect("IDA is given its judge"),
        other => copilot
            .with_sharing(other)
            .expect("every other rule takes an alpha"),
    }
}

/// The page's recurrent copilot (`copilot=recurrent`): 16 LSTM units over the last 8
/// inputs 4 ticks apart (0.64 s), the configuration chosen on seeds 1000-1001 for the laggy
/// pilot (docs/results.md, "A recurrent copilot").
pub const PAGE_RECURRENCE: Recurrence = Recurrence {
    hidden: 16,
    window: 8,
    stride: 4,
};

/// A fresh recurrent copilot for the page: from scratch for the raw input (nothing is
/// shipped for it), or warm-started from the optimal pilot's network for a decoder (its
/// memory starts at zero weight). Shares control by the preset's rule.
pub fn recurrent_copilot(
    scene: SceneKind,
    preset: Preset,
    decoder: DecoderKind,
) -> Result<Copilot, DecodingError> {
    let spec = scene.spec();
    match decoder {
        DecoderKind::Raw => Ok(Copilot::new(
            spec.obs_dim,
            spec.actions,
            sa_agent::copilot::PilotInput::OneHot,
            DqnConfig {
                recurrent: Some(PAGE_RECURRENCE),
                ..DqnConfig::for_preset(preset)
            },
            0,
        )
        .with_preset_sharing(preset)),
        d => assisted_copilot(
            scene,
            preset,
            CopilotPlan {
                decoder: d,
                warm_start: true,
                ..CopilotPlan::default()
            },
            DqnConfig {
                recurrent: Some(PAGE_RECURRENCE),
                ..DqnConfig::fine_tuning()
            },
            0,
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::Episode;
    use crate::pilots::{Pilot, PilotKind};
    use sa_agent::decoder::GoalDecoder;
    use sa_sim::EnvConfig;

    #[test]
    fn the_candidates_are_the_pads_the_lander_draws() {
        let c = goal_candidates(SceneKind::Lander).unwrap();
        let mut env = EnvConfig::new(SceneKind::Lander)
            .preset(Preset::Paper)
            .build()
            .unwrap();
        for seed in 0..40 {
            env.reset(seed);
            let g = env.goal();
            assert!(
                c.iter().any(|x| (x[0] - g[0]).abs() < 1e-6),
                "pad {g:?} of seed {seed} is not a candidate"
            );
        }
        assert!(goal_candidates(SceneKind::Quadrotor).is_err());
    }

    /// The decoder, shown the optimal pilot flying, ends most episodes on the true pad.
    #[test]
    fn the_bayes_decoder_finds_the_optimal_pilots_pad() {
        let scene = SceneKind::Lander;
        let mut env = EnvConfig::new(scene).preset(Preset::Paper).build().unwrap();
        let mut pilot = PilotKind::Optimal.make_for(scene, Preset::Paper).unwrap();
        let mut d = bayes_decoder(scene, Preset::Paper, DEFAULT_BETA).unwrap();
        let space = scene.spec().actions;
        let mut right = 0;
        for seed in 0..10 {
            let mut e = Episode::begin(env.as_mut(), 0, 500 + seed);
            pilot.reset(seed);
            d.reset();
            let goal = env.goal();
            for _ in 0..100 {
                let a = pilot.act(e.obs(), &goal, space);
                d.observe(e.obs(), a);
                if e.step(env.as_mut(), a, None).step.outcome.is_some() {
                    break;
                }
            }
            right += usize::from((d.estimate()[0] - goal[0]).abs() < 1e-6);
        }
        assert!(
            right >= 7,
            "the MAP pad was right in {right} of 10 episodes"
        );
    }

    #[test]
    fn the_shipped_lstm_decoders_load_and_estimate_the_lander_pad_from_its_flight() {
        for (scene, preset) in [
            (SceneKind::Lander, Preset::Paper),
            (SceneKind::Lander, Preset::Authors),
            (SceneKind::Quadrotor, Preset::Paper),
        ] {
            let d = lstm_decoder(scene, preset).unwrap();
            assert_eq!(d.estimate().len(), scene.spec().goal_dim);
        }
        // Flown by the laggy pilot it was trained on, the estimate ends nearer the true pad
        // than guessing the middle would, on most episodes.
        let scene = SceneKind::Lander;
        let mut env = EnvConfig::new(scene).preset(Preset::Paper).build().unwrap();
        let mut pilot = PilotKind::Laggy.make_for(scene, Preset::Paper).unwrap();
        let mut d = lstm_decoder(scene, Preset::Paper).unwrap();
        let (mut err, mut middle) = (0.0f32, 0.0f32);
        for seed in 0..20 {
            let mut e = Episode::begin(env.as_mut(), 0, 900 + seed);
            pilot.reset(seed);
            d.reset();
            let goal = env.goal();
            for _ in 0..150 {
                let a = pilot.act(e.obs(), &goal, scene.spec().actions);
                d.observe(e.obs(), a);
                if e.step(env.as_mut(), a, None).step.outcome.is_some() {
                    break;
                }
            }
            err += (d.estimate()[0] - goal[0]).powi(2);
            middle += goal[0].powi(2);
        }
        assert!(
            err < 0.6 * middle,
            "squared error {err} against the middle's {middle}"
        );
    }

    #[test]
    fn a_warm_started_copilot_acts_as_the_pilot_on_the_true_goal() {
        let scene = SceneKind::Lander;
        let plan = CopilotPlan {
            decoder: DecoderKind::Bayes,
            warm_start: true,
            ..CopilotPlan::default()
        };
        let c = assisted_copilot(scene, Preset::Paper, plan, DqnConfig::default(), 0).unwrap();
        let p = OptimalPilot::shipped(scene);
        assert_eq!(c.q_params(), p.network().q_params());
        assert_eq!(c.input_mode, PilotInput::Decoded { dim: 1 });
        let raw_warm = CopilotPlan {
            warm_start: true,
            ..CopilotPlan::default()
        };
        assert_eq!(
            assisted_copilot(scene, Preset::Paper, raw_warm, DqnConfig::default(), 0).err(),
            Some(DecodingError::WarmStartNeedsGoal)
        );
        assert!(bayes_decoder(scene, Preset::Paper, f32::NAN).is_err());
        // A saved decoded copilot gets its decoder back; the wrong decoder is refused.
        let back = attach_decoder(c, scene, Preset::Paper, DecoderKind::Bayes, 3.0).unwrap();
        assert!(back.decoder.is_some() && back.shape_decoded);
        assert!(matches!(
            attach_decoder(back, scene, Preset::Paper, DecoderKind::Raw, 3.0),
            Err(DecodingError::Mismatch { .. })
        ));
        assert_eq!(
            "gru".parse::<DecoderKind>(),
            Err(DecodingError::Unknown("gru".into()))
        );
    }

    /// The recurrent copilot could not be warm-started: the optimal pilot's network has no
    /// encoder. It now starts from that network with zero weights on its memory, so it
    /// begins acting exactly as the pilot's network does, whatever its window holds.
    #[test]
    fn a_recurrent_decoded_copilot_warm_starts_as_the_optimal_pilots_network() {
        use sa_agent::encoder::Recurrence;
        let scene = SceneKind::Lander;
        let spec = scene.spec();
        let cfg = DqnConfig {
            recurrent: Some(Recurrence {
                hidden: 8,
                window: 4,
                stride: 3,
            }),
            ..DqnConfig::fine_tuning()
        };
        let plan = CopilotPlan {
            decoder: DecoderKind::Bayes,
            warm_start: true,
            ..CopilotPlan::default()
        };
        let mut c = assisted_copilot(scene, Preset::Paper, plan, cfg, 3).unwrap();
        assert!(c.is_recurrent());
        let pilot = OptimalPilot::shipped(scene).network().q_network();
        let mut ws = sa_agent::mlp::Workspace::default();
        let base = spec.obs_dim + spec.goal_dim;
        for k in 0..5 {
            let x: Vec<f32> = (0..base * 5)
                .map(|i| ((i + k) as f32 * 0.61).sin())
                .collect();
            let ours = c.q_values(&x);
            let theirs = pilot.forward(&x[..base], 1, &mut ws).to_vec();
            assert_eq!(ours, theirs);
        }
        // A network of another shape is refused.
        let mut raw = Copilot::new(
            spec.obs_dim,
            spec.actions,
            PilotInput::OneHot,
            DqnConfig::default(),
            1,
        );
        assert!(
            raw.warm_start_from(OptimalPilot::shipped(scene).network())
                .is_err()
        );
    }

    /// Intervention's judge is the optimal pilot's network over the scene's candidates; it
    /// never overrules the optimal pilot, whose action is the judge's best for the true goal.
    #[test]
    fn the_judge_never_overrules_the_optimal_pilot() {
        use sa_agent::intervention::Intervention;
        for scene in [SceneKind::Lander, SceneKind::Quadrotor] {
            let mut env = EnvConfig::new(scene).preset(Preset::Paper).build().unwrap();
            let mut pilot = PilotKind::Optimal.make_for(scene, Preset::Paper).unwrap();
            let mut judge = intervention_judge(scene, Preset::Paper);
            let mut stepped_in = 0;
            for seed in 0..3 {
                let mut ep = Episode::begin(env.as_mut(), 0, seed);
                pilot.reset(seed);
                for _ in 0..200 {
                    let a = pilot.act(ep.obs(), &env.goal(), env.action_space());
                    let obs = ep.obs().to_vec();
                    let (_, intervened) = judge.decide(Intervention::default(), &obs, a, None);
                    stepped_in += usize::from(intervened);
                    ep.step(env.as_mut(), a, None);
                    if ep.outcome().is_some() {
                        break;
                    }
                }
            }
            assert_eq!(stepped_in, 0, "{scene:?}");
        }
    }
}
