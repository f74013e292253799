//! Control sharing: how the executed action comes from the pilot's and the copilot's Q
//! values. Three rules: the paper's equation 3 (tolerance alpha), the authors' code's cascade
//! (the same tolerance, realised dimension by dimension), and intervention assistance
//! (`super::intervention`, no alpha); and two rules with no Q values at all, from the
//! diffusion copilot ([`DiffusionRule`], `super::diffusion`): its denoised action at a level
//! gamma, and IDA (that action only where intervention's test finds it better under every goal).
//!
//! Contract of equation 3: `Q' = Q - min Q`; an action is feasible when
//! `Q'(a) >= (1 - alpha) max Q'`; among feasible actions the one agreeing with the pilot's in
//! the most action dimensions is executed, ties broken by the higher Q (then the lower index).
//! alpha = 0 gives the copilot's greedy action, alpha = 1 the pilot's. Works for any action
//! factorization.

use core::fmt;
use core::str::FromStr;

use super::argmax;
use super::intervention::Intervention;
use sa_sim::error::OutOfRange;
use sa_sim::{ActionSpace, Preset};

/// The one range check of a control-sharing alpha, for every place a person gives one (a
/// URL, a study file, the CLI, Python): in [0, 1], NaN refused, so all of them refuse the
/// same values in the same words.
pub fn check_alpha(alpha: f32) -> Result<f32, OutOfRange> {
    if (0.0..=1.0).contains(&alpha) {
        Ok(alpha)
    } else {
        Err(OutOfRange::new("alpha", "in [0, 1]", alpha))
    }
}

/// Which control-sharing rule a copilot uses.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SharingRule {
    /// Equation 3 as the paper states it ([`shared_action`]).
    #[default]
    Equation3,
    /// The authors' code ([`authors_cascade`], the last action dimension tried first: the
    /// lander's main engine).
    AuthorsCascade,
    /// Intervention assistance: the pilot's action unless the copilot's proposal is better
    /// under every goal, judged by a goal-conditioned network the copilot holds
    /// (`Copilot::with_intervention`). Takes no alpha.
    Intervention(Intervention),
    /// The diffusion copilot's action (`super::diffusion`), or IDA: that action where the
    /// intervention test passes. Takes no alpha; its level is gamma.
    Diffusion(DiffusionRule),
}

/// Diffusion assistance: the level `gamma` the pilot's action is diffused to (kept in
/// thousandths, so that rules compare and name exactly) and whether the action passes
/// intervention's test first (IDA).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct DiffusionRule {
    pub gamma_milli: u16,
    pub ida: bool,
}

impl DiffusionRule {
    /// The level a `diffusion` rule uses when none is named. Chosen on seeds 1000-1002 of
    /// the gamma sweep (docs/results.md, "Diffusion copilot"), not on the reported seeds.
    pub const DIFFUSION_GAMMA: f32 = 0.5;
    /// The level IDA's proposal is denoised from when none is named: 0.6 and 1 were equal
    /// within a standard error on the tuning seeds, and 0.6 is 30 denoising steps a tick
    /// instead of 50.
    pub const IDA_GAMMA: f32 = 0.6;

    pub fn new(gamma: f32, ida: bool) -> Result<DiffusionRule, OutOfRange> {
        let g = crate::diffusion::check_gamma(gamma)?;
        Ok(DiffusionRule {
            gamma_milli: (g * 1000.0).round() as u16,
            ida,
        })
    }

    pub fn gamma(self) -> f32 {
        f32::from(self.gamma_milli) / 1000.0
    }

    fn default_gamma(ida: bool) -> f32 {
        if ida {
            Self::IDA_GAMMA
        } else {
            Self::DIFFUSION_GAMMA
        }
    }

    /// `diffusion` or `ida` at the default level, else with the level after it
    /// (`diffusion-0.600`).
    pub fn name(self) -> String {
        let base = if self.ida { "ida" } else { "diffusion" };
        if self.gamma_milli == (Self::default_gamma(self.ida) * 1000.0).round() as u16 {
            base.into()
        } else {
            format!("{base}-{:.3}", self.gamma())
        }
    }
}

/// A rule named where no alpha belongs, or a name no rule has.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum SharingError {
    #[error("unknown sharing rule '{0}' (equation3, cascade, intervention, diffusion or ida)")]
    Unknown(String),
    #[error("{0}")]
    Gamma(OutOfRange),
    #[error(
        "the diffusion copilot takes no alpha: its level is gamma (--gamma, or the rule's name as in diffusion-0.6)"
    )]
    AlphaWithDiffusion,
    #[error("only the diffusion rules (diffusion, ida) take a gamma")]
    GammaWithoutDiffusion,
    #[error(
        "intervention takes no alpha: the copilot acts only where its action is better than the pilot's under every goal, so there is no tolerance to set (leave --alpha out)"
    )]
    AlphaWithIntervention,
}

impl SharingRule {
    pub fn of(preset: Preset) -> SharingRule {
        match preset {
            Preset::Paper => SharingRule::Equation3,
            Preset::Authors => SharingRule::AuthorsCascade,
        }
    }

    pub fn name(self) -> String {
        match self {
            SharingRule::Equation3 => "equation3".into(),
            SharingRule::AuthorsCascade => "cascade".into(),
            SharingRule::Intervention(i) => i.name(),
            SharingRule::Diffusion(d) => d.name(),
        }
    }

    /// Whether the rule reads an alpha (intervention and the diffusion rules do not).
    pub fn takes_alpha(self) -> bool {
        !matches!(
            self,
            SharingRule::Intervention(_) | SharingRule::Diffusion(_)
        )
    }

    /// The same rule at level `gamma`; refused for a rule that has no level.
    pub fn with_gamma(self, gamma: f32) -> Result<SharingRule, SharingError> {
        match self {
            SharingRule::Diffusion(d) => Ok(SharingRule::Diffusion(
                DiffusionRule::new(gamma, d.ida).map_err(SharingError::Gamma)?,
            )),
            _ => Err(SharingError::GammaWithoutDiffusion),
        }
    }

    /// Refuses an alpha the caller set explicitly for a rule that takes none.
    pub fn check_alpha(self, alpha_given: bool) -> Result<(), SharingError> {
        if alpha_given && matches!(self, SharingRule::Diffusion(_)) {
            Err(SharingError::AlphaWithDiffusion)
        } else if alpha_given && !self.takes_alpha() {
            Err(SharingError::AlphaWithIntervention)
        } else {
            Ok(())
        }
    }

    /// The executed action for Q values, the pilot's action and alpha. The cascade is
    /// defined for two action dimensions; other spaces use equation 3. Intervention is
    /// decided by the copilot's judge, not from these Q values: here it keeps the pilot's.
    pub fn choose(self, q: &[f32], pilot: usize, alpha: f32, space: &ActionSpace) -> usize {
        match self {
            SharingRule::AuthorsCascade if space.dims.len() == 2 => {
                authors_cascade(q, pilot, alpha, space, 1)
            }
            SharingRule::Intervention(_) | SharingRule::Diffusion(_) => pilot,
            _ => shared_action(q, pilot, alpha, space),
        }
    }
}

impl fmt::Display for SharingRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.name())
    }
}

// Runs and sessions carry a rule by its name.
impl serde::Serialize for SharingRule {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&self.name())
    }
}

impl<'de> serde::Deserialize<'de> for SharingRule {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map_err(serde::de::Error::custom)
    }
}

impl FromStr for SharingRule {
    type Err = SharingError;
    /// `equation3`, `cascade` (also `authors_cascade`), `intervention`, and intervention's
    /// variants: `-mean` (the test), then `-goal-average` or `-dominant` (the proposal), as in
    /// `intervention-mean-goal-average`; `diffusion` and `ida`, with a level after them
    /// (`diffusion-0.6`).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        use super::intervention::{Proposal, Test};
        for (base, ida) in [("diffusion", false), ("ida", true)] {
            if let Some(rest) = s.strip_prefix(base) {
                let gamma = match rest {
                    "" => DiffusionRule::default_gamma(ida),
                    _ => rest
                        .strip_prefix('-')
                        .and_then(|g| g.parse::<f32>().ok())
                        .ok_or_else(|| SharingError::Unknown(s.to_string()))?,
                };
                return DiffusionRule::new(gamma, ida)
                    .map(SharingRule::Diffusion)
                    .map_err(SharingError::Gamma);
            }
        }
        Ok(match s {
            "equation3" | "eq3" => SharingRule::Equation3,
            "cascade" | "authors_cascade" | "authors-cascade" => SharingRule::AuthorsCascade,
            _ => {
                let rest = s
                    .strip_prefix("intervention")
                    .ok_or_else(|| SharingError::Unknown(s.to_string()))?;
                let (test, rest) = match rest.strip_prefix("-mean") {
                    Some(r) => (Test::MeanAdvantage, r),
                    None => (Test::AllGoals, rest),
                };
                let proposal = match rest {
                    "" => Proposal::Copilot,
                    "-goal-average" => Proposal::GoalAverage,
                    "-dominant" => Proposal::Dominant,
                    _ => return Err(SharingError::Unknown(s.to_string())),
                };
                SharingRule::Intervention(Intervention { test, proposal })
            }
        })
    }
}

fn feasible(q: &[f32], alpha: f32) -> impl Fn(usize) -> bool + '_ {
    let min = q.iter().copied().fold(f32::INFINITY, f32::min);
    let max = q.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let threshold = (1.0 - alpha.clamp(0.0, 1.0)) * (max - min);
    move |a| q[a] - min >= threshold
}

/// Equation 3: the feasible action most similar to the pilot's.
pub fn shared_action(q: &[f32], pilot: usize, alpha: f32, space: &ActionSpace) -> usize {
    debug_assert_eq!(q.len(), space.len());
    let ok = feasible(q, alpha);
    let mut best: Option<(usize, usize)> = None;
    for a in 0..q.len() {
        if !ok(a) {
            continue;
        }
        let agree = space.agreement(a, pilot);
        best = match best {
            Some((b, b_agree)) if b_agree > agree || (b_agree == agree && q[b] >= q[a]) => {
                Some((b, b_agree))
            }
            _ => Some((a, agree)),
        };
    }
    best.map_or_else(|| argmax(q), |(a, _)| a)
}

/// The authors' released code realises the rule for two-dimensional actions as a cascade:
/// the pilot's action if feasible; else the pilot's value in dimension `first` with the
/// copilot's greedy values elsewhere; else the pilot's value in the other dimension; else the
/// greedy action. It differs from equation 3 when the second candidate is infeasible or the
/// third has the higher Q (see the tests); kept for reproducing their numbers.
pub fn authors_cascade(
    q: &[f32],
    pilot: usize,
    alpha: f32,
    space: &ActionSpace,
    first: usize,
) -> usize {
    assert_eq!(
        space.dims.len(),
        2,
        "the cascade is defined for two action dimensions"
    );
    let ok = feasible(q, alpha);
    let greedy = argmax(q);
    if ok(pilot) {
        return pilot;
    }
    let p = space.components(pilot);
    let g = space.components(greedy);
    let second = 1 - first;
    for keep in [first, second] {
        let mut c = [0u8; 2];
        c[keep] = p[keep];
        c[1 - keep] = g[1 - keep];
        if let Some(a) = space.find(&c)
            && ok(a)
        {
            return a;
        }
    }
    greedy
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::lander::PAPER_ACTIONS;
    use sa_sim::quadrotor::QUAD_ACTIONS;
    use sa_sim::rng::SimRng;

    fn random_q(rng: &mut SimRng, n: usize) -> Vec<f32> {
        (0..n).map(|_| rng.uniform(-5.0, 5.0)).collect()
    }

    #[test]
    fn every_rule_reads_back_from_its_name_and_a_bogus_one_is_refused() {
        use crate::intervention::{Proposal, Test};
        for test in [Test::AllGoals, Test::MeanAdvantage] {
            for proposal in [Proposal::Copilot, Proposal::GoalAverage, Proposal::Dominant] {
                let r = SharingRule::Intervention(Intervention { test, proposal });
                assert_eq!(r.name().parse::<SharingRule>(), Ok(r));
            }
        }
        for r in [SharingRule::Equation3, SharingRule::AuthorsCascade] {
            assert_eq!(r.name().parse::<SharingRule>(), Ok(r));
        }
        for name in [
            "diffusion",
            "ida",
            "diffusion-0.600",
            "ida-0.400",
            "diffusion-0",
            "diffusion-0.4",
        ] {
            let r: SharingRule = name.parse().unwrap();
            assert_eq!(r.name().parse::<SharingRule>(), Ok(r), "{name}");
            assert!(!r.takes_alpha());
        }
        assert_eq!(
            "diffusion-0.5".parse::<SharingRule>().unwrap().name(),
            "diffusion"
        );
        assert!(matches!(
            "diffusion-1.5".parse::<SharingRule>(),
            Err(SharingError::Gamma(_))
        ));
        for bad in ["diffusionx", "ida-", "diffusion-abc", "diffusion-nan"] {
            assert!(bad.parse::<SharingRule>().is_err(), "{bad}");
        }
        for bad in [
            "bogus",
            "intervention-",
            "interventionx",
            "intervention-goal-average-mean",
        ] {
            assert!(matches!(
                bad.parse::<SharingRule>(),
                Err(SharingError::Unknown(_))
            ));
        }
    }

    #[test]
    fn intervention_refuses_an_alpha_and_the_others_take_one() {
        let ida: SharingRule = "intervention".parse().unwrap();
        assert_eq!(
            ida.check_alpha(true),
            Err(SharingError::AlphaWithIntervention)
        );
        assert!(ida.check_alpha(false).is_ok());
        assert!(SharingRule::Equation3.check_alpha(true).is_ok());
        let diffusion: SharingRule = "diffusion".parse().unwrap();
        assert_eq!(
            diffusion.check_alpha(true),
            Err(SharingError::AlphaWithDiffusion)
        );
        assert_eq!(diffusion.with_gamma(0.7).unwrap().name(), "diffusion-0.700");
        assert_eq!(
            SharingRule::Equation3.with_gamma(0.7),
            Err(SharingError::GammaWithoutDiffusion)
        );
        assert!(
            SharingError::AlphaWithIntervention
                .to_string()
                .contains("no alpha")
        );
    }

    #[test]
    fn alpha_zero_is_greedy_and_alpha_one_is_the_pilot() {
        let mut rng = SimRng::new(1);
        for space in [&PAPER_ACTIONS, &QUAD_ACTIONS] {
            for _ in 0..500 {
                let q = random_q(&mut rng, space.len());
                let pilot = rng.int_inclusive(0, space.len() as i64 - 1) as usize;
                assert_eq!(shared_action(&q, pilot, 0.0, space), argmax(&q));
                assert_eq!(shared_action(&q, pilot, 1.0, space), pilot);
            }
        }
    }

    #[test]
    fn executes_the_most_similar_feasible_action() {
        // Lander: main = a / 3, steer = a % 3. Pilot: left + main (3).
        // Q' = Q - 0: feasible at alpha 0.5 are those with Q >= 5: actions 0, 2, 5.
        let q = [6.0, 0.0, 10.0, 1.0, 0.0, 5.5];
        // 0 (left, off) agrees in steering; 5 (right, main) agrees in main; 2 agrees in none.
        // Both 0 and 5 agree in one dimension; 0 has the higher Q.
        assert_eq!(shared_action(&q, 3, 0.5, &PAPER_ACTIONS), 0);
        // Tighter tolerance (Q >= 8): only the greedy action is left.
        assert_eq!(shared_action(&q, 3, 0.2, &PAPER_ACTIONS), 2);
    }

    #[test]
    fn feasible_set_grows_with_alpha() {
        let mut rng = SimRng::new(4);
        for _ in 0..200 {
            let q = random_q(&mut rng, QUAD_ACTIONS.len());
            let pilot = rng.int_inclusive(0, 17) as usize;
            let mut last = 0;
            for k in 0..=10 {
                let a = shared_action(&q, pilot, k as f32 / 10.0, &QUAD_ACTIONS);
                let agree = QUAD_ACTIONS.agreement(a, pilot);
                assert!(agree >= last, "agreement fell as alpha grew");
                last = agree;
            }
        }
    }

    #[test]
    fn cascade_equals_equation_3_when_the_greedy_action_shares_the_pilots_main_bit() {
        let mut rng = SimRng::new(9);
        let mut compared = 0;
        for _ in 0..5000 {
            let q = random_q(&mut rng, 6);
            let pilot = rng.int_inclusive(0, 5) as usize;
            let alpha = rng.unit();
            let g = PAPER_ACTIONS.components(argmax(&q));
            if g[1] != PAPER_ACTIONS.components(pilot)[1] {
                continue;
            }
            compared += 1;
            assert_eq!(
                authors_cascade(&q, pilot, alpha, &PAPER_ACTIONS, 1),
                shared_action(&q, pilot, alpha, &PAPER_ACTIONS),
                "q {q:?} pilot {pilot} alpha {alpha}"
            );
        }
        assert!(compared > 1000);
    }

    #[test]
    fn cascade_differs_from_equation_3_when_the_steering_candidate_has_the_higher_q() {
        // Pilot: left, off (0). Greedy: right + main (5). Feasible at alpha 0.5: Q >= 5.
        // Candidates agreeing in one dimension: keep main off with greedy steering -> 2
        // (right, off), Q 6; keep steering left with greedy main -> 3 (left, main), Q 8.
        let q = [0.0, 0.0, 6.0, 8.0, 0.0, 10.0];
        assert_eq!(authors_cascade(&q, 0, 0.5, &PAPER_ACTIONS, 1), 2);
        assert_eq!(shared_action(&q, 0, 0.5, &PAPER_ACTIONS), 3);
    }
}
