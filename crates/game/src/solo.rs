//! A study's copilot before any participant: the one a session starts from, and its rates
//! flying alone over the study's own assisted-block seeds. The page starts every session
//! from [`study_copilot`]; `sa analyze` compares participants with [`simulate`] when the
//! study (like the authors' protocol) has no block where the participant watches it.
//!
//! Contract: `copilot: "shipped"` gives the scene's shipped copilot (pretrained with the
//! no-op pilot) for the raw input, or a decoded copilot warm-started from the optimal
//! pilot's network; another `copilot` names a file only a page can fetch, so both return
//! `None` for it. The simulation is deterministic: the copilot flies each of the assisted
//! block's episodes (the seeds every participant's assisted block has) with the no-op pilot
//! input at alpha 0, greedily and without learning, through the one episode step.

use super::{Game, Keys, Mode, shipped_copilot};
use sa_agent::copilot::Copilot;
use sa_agent::dqn::DqnConfig;
use sa_episode::pilots::decoding::{CopilotPlan, DecoderKind, DecodingError, assisted_copilot};
use sa_sim::{Outcome, Preset};
use sa_study::analysis::SoloCounts;
use sa_study::{Condition, Plan, StudyDef};

/// The copilot a session of `def` starts from, when the study names the shipped one.
pub fn study_copilot(def: &StudyDef) -> Result<Option<Copilot>, DecodingError> {
    if def.copilot != "shipped" {
        return Ok(None);
    }
    if def.decoder == DecoderKind::Raw {
        return Ok(Some(shipped_copilot(def.scene)));
    }
    let plan = CopilotPlan {
        decoder: def.decoder,
        warm_start: true,
        ..CopilotPlan::default()
    };
    assisted_copilot(
        def.scene,
        Preset::Paper,
        plan,
        DqnConfig::fine_tuning(),
        def.seed,
    )
    .map(Some)
}

/// The study's starting copilot flying its assisted block's episodes alone (see the module
/// contract); `None` when the study's copilot is a file, or it has no assisted block.
pub fn simulate(def: &StudyDef) -> Result<Option<SoloCounts>, DecodingError> {
    let Some(copilot) = study_copilot(def)? else {
        return Ok(None);
    };
    let plan = Plan::new(def, 0);
    let Some(block) = plan
        .blocks
        .iter()
        .find(|b| b.condition == Condition::PilotCopilot)
        .cloned()
    else {
        return Ok(None);
    };
    let env = def.env();
    let mut g = Game::with_env(
        env,
        Mode::Copilot,
        def.alpha,
        copilot,
        plan.block_seed(&block),
    )
    .map_err(|e| DecodingError::Network(e.to_string()))?;
    g.learning = false;
    let mut rates = SoloCounts {
        episodes: 0,
        successes: 0,
        crashes: 0,
    };
    for ep in 0..block.episodes {
        g.restart_at(ep);
        let outcome = loop {
            if let Some(r) = g.frame(0.1, Keys::default(), 0).finished {
                break r.outcome;
            }
        };
        rates.episodes += 1;
        rates.successes += u32::from(outcome == Outcome::Success);
        rates.crashes += u32::from(outcome.is_crash());
    }
    Ok(Some(rates))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_solo_copilot_is_simulated_on_the_assisted_seeds_and_repeats() {
        let mut def = StudyDef::parse(include_str!("../../../assets/studies/lander-paper.json"))
            .expect("shipped");
        def.episodes_per_condition = 3;
        def.max_episode_steps = Some(200);
        let a = simulate(&def).unwrap().expect("the shipped copilot");
        assert_eq!(a.episodes, 3);
        assert_eq!(
            Some(a),
            simulate(&def).unwrap(),
            "the simulation is deterministic"
        );
        def.copilot = "copilots/mine.safetensors".into();
        assert_eq!(
            simulate(&def).unwrap(),
            None,
            "a file is only the page's to fetch"
        );
    }
}
