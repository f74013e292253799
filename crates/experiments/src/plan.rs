//! An experiment's request and the runs it makes: `sa experiment`'s arguments, resolved and
//! checked, become a [`Plan`] whose every seed is written in a [`RunSpec`].
//!
//! Contract: [`Plan::new`] either returns a plan every run of which can start, or a
//! [`PlanError`] naming the argument, before anything runs. Planning is pure: the same
//! request gives the same specs in the same order (longest first).

use std::fmt;
use std::str::FromStr;

use serde::Serialize;

use super::{CopilotSpec, RunSpec, assistance};
use sa_agent::sharing::{SharingError, SharingRule, check_alpha};
use sa_episode::pilots::decoding::{
    CopilotPlan, DEFAULT_BETA, DecoderKind, DecodingError, chosen_alpha, goal_candidates,
};
use sa_episode::pilots::{PilotCalls, PilotError, PilotKind};
use sa_sim::error::OutOfRange;
use sa_sim::{Preset, SceneKind};

/// Which of the paper's simulation results to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExperimentKind {
    /// Each pilot alone, with the copilot, and the solo copilot (the paper's Table 1).
    Table1,
    /// Copilots trained with one pilot, evaluated with each other pilot (Table 2).
    Table2,
    /// Reward and success over training episodes (Figure 2).
    Curves,
    /// Success of the assisted pilots against alpha.
    AlphaSweep,
    /// Table 1 and Table 2 from the same training runs (each assisted run of Table 1 is
    /// then evaluated with every pilot).
    Tables,
    /// Success against alpha for each way of telling the copilot about the pilot (Figure 2,
    /// third plot).
    Decoders,
    /// Every simulated pilot alone, with equation 3, the cascade and intervention.
    Assistance,
}

impl ExperimentKind {
    pub const ALL: [ExperimentKind; 7] = [
        ExperimentKind::Table1,
        ExperimentKind::Table2,
        ExperimentKind::Curves,
        ExperimentKind::AlphaSweep,
        ExperimentKind::Tables,
        ExperimentKind::Decoders,
        ExperimentKind::Assistance,
    ];

    /// The name on the command line, in output folders and in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            ExperimentKind::Table1 => "table1",
            ExperimentKind::Table2 => "table2",
            ExperimentKind::Curves => "curves",
            ExperimentKind::AlphaSweep => "alpha-sweep",
            ExperimentKind::Tables => "tables",
            ExperimentKind::Decoders => "decoders",
            ExperimentKind::Assistance => "assistance",
        }
    }

    /// Whether Figure 2's curves are drawn from its runs.
    pub fn draws_curves(self) -> bool {
        matches!(
            self,
            ExperimentKind::Table1 | ExperimentKind::Curves | ExperimentKind::Tables
        )
    }
}

impl fmt::Display for ExperimentKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for ExperimentKind {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        ExperimentKind::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| PlanError::UnknownExperiment(s.to_string()))
    }
}

/// The copilots the decoders experiment compares.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Variant {
    Raw,
    Scratch(DecoderKind),
    Warm(DecoderKind),
    Frozen(DecoderKind),
}

impl Variant {
    pub const ALL: [Variant; 7] = [
        Variant::Raw,
        Variant::Scratch(DecoderKind::Bayes),
        Variant::Warm(DecoderKind::Bayes),
        Variant::Frozen(DecoderKind::Bayes),
        Variant::Scratch(DecoderKind::Lstm),
        Variant::Warm(DecoderKind::Lstm),
        Variant::Frozen(DecoderKind::Lstm),
    ];

    /// The name `--variants` takes.
    pub fn name(self) -> String {
        match self {
            Variant::Raw => "raw".into(),
            Variant::Scratch(d) => d.name().into(),
            Variant::Warm(d) => format!("{d}-warm"),
            Variant::Frozen(d) => format!("{d}-frozen"),
        }
    }

    /// The row label in the tables and figures.
    pub fn label(self) -> String {
        let goal = |d: DecoderKind| match d {
            DecoderKind::Bayes => "Bayesian goal",
            DecoderKind::Lstm => "LSTM goal",
            DecoderKind::Raw => "raw action",
        };
        match self {
            Variant::Raw => "raw action, from scratch".into(),
            Variant::Scratch(d) => format!("{}, from scratch", goal(d)),
            Variant::Warm(d) => format!("{}, warm start, fine-tuned", goal(d)),
            Variant::Frozen(d) => format!("{}, warm start, not trained", goal(d)),
        }
    }

    pub fn copilot(self, alpha: f32, beta: f32) -> CopilotSpec {
        let plan = |decoder, warm_start| CopilotPlan {
            decoder,
            beta,
            warm_start,
            ..CopilotPlan::default()
        };
        let (plan, learn) = match self {
            Variant::Raw => (CopilotPlan::default(), true),
            Variant::Scratch(d) => (plan(d, false), true),
            Variant::Warm(d) => (plan(d, true), true),
            Variant::Frozen(d) => (plan(d, true), false),
        };
        CopilotSpec {
            alpha,
            pilot_input: true,
            plan,
            learn,
        }
    }

    /// The documented alpha for this copilot with `pilot` (the paper's per pilot otherwise).
    pub fn chosen_alpha(self, pilot: PilotKind) -> f32 {
        let c = self.copilot(0.0, DEFAULT_BETA);
        chosen_alpha(pilot, c.plan.decoder, c.plan.warm_start, c.learn)
            .unwrap_or_else(|| pilot.paper_alpha())
    }

    /// The variant a run's copilot is.
    pub fn of(c: &CopilotSpec) -> Variant {
        match (c.plan.decoder, c.plan.warm_start, c.learn) {
            (DecoderKind::Raw, _, _) => Variant::Raw,
            (d, false, _) => Variant::Scratch(d),
            (d, true, true) => Variant::Warm(d),
            (d, true, false) => Variant::Frozen(d),
        }
    }
}

/// A bad argument, named, found before any run starts.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error(
        "unknown experiment '{0}' (table1, table2, curves, alpha-sweep, tables, decoders, assistance)"
    )]
    UnknownExperiment(String),
    #[error("--seeds, --episodes, --steps and --eval-episodes must be positive")]
    NotPositive,
    #[error("--alphas chosen is for the decoders experiment")]
    ChosenOutsideDecoders,
    #[error("--alphas: '{0}' is not a number")]
    AlphaNotANumber(String),
    #[error("--alphas: {0}")]
    Alpha(OutOfRange),
    #[error(
        "unknown variant '{0}' (raw, bayes, bayes-warm, bayes-frozen, lstm, lstm-warm, lstm-frozen)"
    )]
    UnknownVariant(String),
    #[error("--beta must be a finite number >= 0, got {0}")]
    Beta(f32),
    #[error("--sharing takes one rule here (a list is for the assistance experiment)")]
    OneRule,
    #[error("--shard takes i/n with 0 <= i < n, got '{0}'")]
    Shard(String),
    #[error(transparent)]
    Pilot(#[from] PilotError),
    #[error(transparent)]
    Sharing(#[from] SharingError),
    #[error(transparent)]
    Decoding(#[from] DecodingError),
}

/// The alphas a sweep runs at.
#[derive(Clone, Debug, PartialEq)]
pub enum Alphas {
    List(Vec<f32>),
    /// Each pilot and copilot at its documented alpha (the decoders experiment).
    Chosen,
}

impl FromStr for Alphas {
    type Err = PlanError;
    /// `0,0.5,1` or `chosen`.
    fn from_str(s: &str) -> Result<Self, PlanError> {
        if s.trim() == "chosen" {
            return Ok(Alphas::Chosen);
        }
        s.split(',')
            .map(|v| {
                let a: f32 = v
                    .trim()
                    .parse()
                    .map_err(|_| PlanError::AlphaNotANumber(v.to_string()))?;
                check_alpha(a).map_err(PlanError::Alpha)
            })
            .collect::<Result<_, _>>()
            .map(Alphas::List)
    }
}

/// A comma-separated list of pilots, variants or rules.
pub fn parse_list<T: FromStr>(s: &str) -> Result<Vec<T>, T::Err> {
    s.split(',').map(|x| x.trim().parse()).collect()
}

impl FromStr for Variant {
    type Err = PlanError;
    fn from_str(s: &str) -> Result<Self, PlanError> {
        Variant::ALL
            .into_iter()
            .find(|v| v.name() == s)
            .ok_or_else(|| PlanError::UnknownVariant(s.to_string()))
    }
}

/// `i/n`: slice i (0-based) of n of the run list.
pub fn parse_shard(s: &str) -> Result<(usize, usize), PlanError> {
    let bad = || PlanError::Shard(s.to_string());
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if n == 0 || i >= n {
        return Err(bad());
    }
    Ok((i, n))
}

/// What `sa experiment` was asked for; `None` fields take the experiment's defaults.
#[derive(Clone, Debug)]
pub struct Request {
    pub which: ExperimentKind,
    pub scene: SceneKind,
    pub preset: Preset,
    /// Environment steps per training run (default: the preset's).
    pub steps: Option<u64>,
    /// Seeds per configuration (the paper: 10).
    pub seeds: u64,
    /// Run k of a configuration uses `first_seed + k`.
    pub first_seed: u64,
    /// Training episodes per run (default: 500; a cap of 100,000 when counted in steps).
    pub episodes: Option<u32>,
    /// Episodes for each solo pilot, each evaluation and the tail rates are read from.
    pub eval_episodes: u32,
    pub alphas: Alphas,
    /// The tests' size: 2 seeds, 12 episodes, 6 evaluation episodes, counted in episodes.
    pub quick: bool,
    pub pilots: Option<Vec<PilotKind>>,
    /// The Bayesian decoder's rationality (decoders experiment).
    pub beta: f32,
    pub variants: Option<Vec<Variant>>,
    pub sharing: Option<Vec<SharingRule>>,
}

impl Request {
    /// The paper's size for `which` on `scene`.
    pub fn new(which: ExperimentKind, scene: SceneKind) -> Request {
        Request {
            which,
            scene,
            preset: Preset::Paper,
            steps: None,
            seeds: 10,
            first_seed: 0,
            episodes: None,
            eval_episodes: 100,
            alphas: Alphas::List(vec![0.0, 0.2, 0.4, 0.6, 0.8, 1.0]),
            quick: false,
            pilots: None,
            beta: DEFAULT_BETA,
            variants: None,
            sharing: None,
        }
    }
}

/// A checked request with every run spelled out.
#[derive(Clone, Debug)]
pub struct Plan {
    pub which: ExperimentKind,
    pub scene: SceneKind,
    pub preset: Preset,
    pub steps: Option<u64>,
    pub episodes: u32,
    pub eval_episodes: u32,
    pub seeds: Vec<u64>,
    pub pilots: Vec<PilotKind>,
    pub alphas: Alphas,
    pub variants: Vec<Variant>,
    /// The assistance experiment's rules, or the one rule every assisted run shares by.
    pub rules: Vec<SharingRule>,
    pub specs: Vec<RunSpec>,
}

impl Plan {
    pub fn new(mut r: Request) -> Result<Plan, PlanError> {
        if r.quick {
            r.seeds = 2;
            r.episodes = Some(12);
            r.eval_episodes = 6;
            r.steps = None;
        } else {
            r.steps = r.steps.or(r.preset.run_steps());
        }
        let episodes = r
            .episodes
            .unwrap_or(if r.steps.is_some() { 100_000 } else { 500 });
        if r.seeds == 0 || episodes == 0 || r.eval_episodes == 0 || r.steps == Some(0) {
            return Err(PlanError::NotPositive);
        }
        let decoders = r.which == ExperimentKind::Decoders;
        if r.alphas == Alphas::Chosen && !decoders {
            return Err(PlanError::ChosenOutsideDecoders);
        }
        if decoders {
            // Refuse what cannot be decoded before any run starts.
            goal_candidates(r.scene)?;
            if !r.beta.is_finite() || r.beta < 0.0 {
                return Err(PlanError::Beta(r.beta));
            }
        }
        let assistance = r.which == ExperimentKind::Assistance;
        let rules = match (r.sharing.take(), assistance) {
            (Some(list), _) => list,
            (None, true) => assistance::default_rules(),
            (None, false) => Vec::new(),
        };
        if !assistance {
            match rules.as_slice() {
                [] => {}
                // The sweeps vary alpha, which intervention does not read.
                [rule]
                    if !rule.takes_alpha()
                        && matches!(
                            r.which,
                            ExperimentKind::AlphaSweep | ExperimentKind::Decoders
                        ) =>
                {
                    return Err(rule
                        .check_alpha(true)
                        .err()
                        .unwrap_or(SharingError::AlphaWithIntervention)
                        .into());
                }
                [_] => {}
                _ => return Err(PlanError::OneRule),
            }
        }
        let pilots = match (r.pilots.take(), r.which) {
            (Some(list), _) => list,
            (None, ExperimentKind::Decoders) => vec![PilotKind::Laggy, PilotKind::Noisy],
            (None, ExperimentKind::Assistance) => assistance::pilots(r.scene),
            (None, _) => PilotKind::table(r.scene).to_vec(),
        };
        let mut plan = Plan {
            which: r.which,
            scene: r.scene,
            preset: r.preset,
            steps: r.steps,
            episodes,
            eval_episodes: r.eval_episodes,
            seeds: (0..r.seeds).map(|k| r.first_seed + k).collect(),
            pilots,
            alphas: r.alphas,
            variants: r.variants.unwrap_or_else(|| Variant::ALL.to_vec()),
            rules,
            specs: Vec::new(),
        };
        plan.specs = if assistance {
            assistance::plan(
                plan.scene,
                plan.preset,
                &plan.pilots,
                &plan.rules,
                &plan.seeds,
                plan.episodes,
            )
        } else {
            let mut specs = plan.runs(r.beta);
            if let [rule] = plan.rules.as_slice() {
                for s in specs.iter_mut() {
                    if let Some(c) = s.copilot.as_mut().filter(|c| c.pilot_input) {
                        *c = c.shared_by(*rule);
                    }
                }
            }
            specs
        };
        Ok(plan)
    }

    /// The output folder's name: `lander-table1`, `lander-authors-tables`.
    pub fn dir_name(&self) -> String {
        let preset = match self.preset {
            Preset::Paper => String::new(),
            p => format!("-{p}"),
        };
        format!("{}{preset}-{}", self.scene.name(), self.which)
    }

    /// The training budget in words.
    pub fn budget_text(&self) -> String {
        match self.steps {
            Some(n) => format!("{n} steps per training run"),
            None => format!("{} episodes per training run", self.episodes),
        }
    }

    /// The training episodes the assisted rates are read from.
    pub fn tail(&self) -> usize {
        self.eval_episodes as usize
    }

    fn assisted(&self, pilot: PilotKind, alpha: f32, seed: u64) -> RunSpec {
        RunSpec {
            scene: self.scene,
            preset: self.preset,
            pilot,
            copilot: Some(CopilotSpec::raw(alpha)),
            episodes: self.episodes,
            steps: self.steps,
            seed,
            solo_asked_twice: false,
            eval: Vec::new(),
            eval_episodes: 0,
        }
    }

    /// Every experiment's runs but the assistance one's (planned in `assistance`).
    fn runs(&self, beta: f32) -> Vec<RunSpec> {
        let alphas: &[f32] = match &self.alphas {
            Alphas::List(a) => a,
            Alphas::Chosen => &[],
        };
        let mut specs = Vec::new();
        for &seed in &self.seeds {
            for &p in &self.pilots {
                match self.which {
                    ExperimentKind::Table1 | ExperimentKind::Curves => {
                        specs.push(self.assisted(p, p.paper_alpha(), seed))
                    }
                    ExperimentKind::Table2 | ExperimentKind::Tables => specs.push(RunSpec {
                        eval: self.pilots.clone(),
                        eval_episodes: self.eval_episodes,
                        ..self.assisted(p, p.paper_alpha(), seed)
                    }),
                    ExperimentKind::AlphaSweep => {
                        for &alpha in alphas {
                            specs.push(self.assisted(p, alpha, seed));
                        }
                    }
                    ExperimentKind::Decoders if self.alphas == Alphas::Chosen => {
                        for &v in &self.variants {
                            let alpha = v.chosen_alpha(p);
                            specs.push(RunSpec {
                                copilot: Some(v.copilot(alpha, beta)),
                                ..self.assisted(p, alpha, seed)
                            });
                        }
                    }
                    ExperimentKind::Decoders => {
                        for &v in &self.variants {
                            for &alpha in alphas {
                                specs.push(RunSpec {
                                    copilot: Some(v.copilot(alpha, beta)),
                                    ..self.assisted(p, alpha, seed)
                                });
                            }
                        }
                    }
                    ExperimentKind::Assistance => {}
                }
            }
            if matches!(self.which, ExperimentKind::Table1 | ExperimentKind::Tables) {
                specs.extend(self.solo_runs(seed));
            }
        }
        // Longest first, so the last worker is not left with a long run alone.
        specs.sort_by_key(|s| std::cmp::Reverse(s.copilot.is_some()));
        specs
    }

    /// Table 1's solo rows for one seed: each pilot and the optimal one alone.
    fn solo_runs(&self, seed: u64) -> Vec<RunSpec> {
        let mut specs = Vec::new();
        for p in self.pilots.iter().copied().chain([PilotKind::Optimal]) {
            let solo = RunSpec {
                copilot: None,
                episodes: self.eval_episodes,
                steps: None,
                ..self.assisted(p, 0.0, seed)
            };
            // The pilots the authors' assisted runs flew with, asked twice per step.
            if PilotCalls::of(self.preset) != PilotCalls::Once
                && matches!(p, PilotKind::Laggy | PilotKind::Noisy)
            {
                specs.push(RunSpec {
                    solo_asked_twice: true,
                    ..solo.clone()
                });
            }
            specs.push(solo);
        }
        specs
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quick(which: ExperimentKind) -> Request {
        Request {
            quick: true,
            ..Request::new(which, SceneKind::Lander)
        }
    }

    #[test]
    fn table1_plans_each_pilot_assisted_and_alone_for_every_seed() {
        let plan = Plan::new(quick(ExperimentKind::Table1)).unwrap();
        // Four pilots assisted and five alone (the optimal pilot too), two seeds.
        assert_eq!(plan.specs.len(), 2 * (4 + 5));
        assert!(plan.specs[..8].iter().all(|s| s.copilot.is_some()));
        assert!(plan.specs.iter().all(|s| s.episodes <= 12));
        assert_eq!(plan.dir_name(), "lander-table1");
        let names: std::collections::HashSet<String> =
            plan.specs.iter().map(RunSpec::name).collect();
        assert_eq!(names.len(), plan.specs.len(), "run names are unique");
    }

    #[test]
    fn the_authors_preset_counts_runs_in_steps_and_asks_the_solo_pilots_twice() {
        let plan = Plan::new(Request {
            preset: Preset::Authors,
            ..Request::new(ExperimentKind::Table1, SceneKind::Lander)
        })
        .unwrap();
        assert_eq!(plan.steps, Some(500_000));
        assert_eq!(plan.episodes, 100_000);
        assert!(plan.specs.iter().any(|s| s.solo_asked_twice));
        assert_eq!(plan.dir_name(), "lander-authors-table1");
    }

    #[test]
    fn bad_requests_are_refused_by_name() {
        let refused = |r: Request| Plan::new(r).unwrap_err().to_string();
        let zero = Request {
            seeds: 0,
            ..Request::new(ExperimentKind::Table1, SceneKind::Lander)
        };
        assert!(refused(zero).contains("--seeds"));
        let chosen = Request {
            alphas: Alphas::Chosen,
            ..quick(ExperimentKind::AlphaSweep)
        };
        assert!(refused(chosen).contains("chosen"));
        let two_rules = Request {
            sharing: Some(vec![SharingRule::Equation3, SharingRule::AuthorsCascade]),
            ..quick(ExperimentKind::Table1)
        };
        assert!(refused(two_rules).contains("one rule"));
        let quad_decoders = Request::new(ExperimentKind::Decoders, SceneKind::Quadrotor);
        assert!(Plan::new(quad_decoders).is_err());
        assert!("0,1.5".parse::<Alphas>().is_err());
        assert!("0,x".parse::<Alphas>().is_err());
        assert_eq!("chosen".parse::<Alphas>().unwrap(), Alphas::Chosen);
        assert!("tabel1".parse::<ExperimentKind>().is_err());
        assert!(parse_list::<Variant>("raw,bayes-warmm").is_err());
        assert!(parse_shard("2/2").is_err() && parse_shard("1/2").is_ok());
    }

    #[test]
    fn one_rule_applies_to_every_assisted_run_and_intervention_refuses_a_sweep() {
        let rule: SharingRule = "intervention".parse().unwrap();
        let plan = Plan::new(Request {
            sharing: Some(vec![rule]),
            ..quick(ExperimentKind::Table1)
        })
        .unwrap();
        for s in plan.specs.iter().filter_map(|s| s.copilot) {
            assert_eq!(s.plan.sharing, Some(rule));
            assert_eq!(s.alpha, 0.0);
        }
        let sweep = Request {
            sharing: Some(vec![rule]),
            ..quick(ExperimentKind::AlphaSweep)
        };
        assert!(matches!(Plan::new(sweep), Err(PlanError::Sharing(_))));
    }

    #[test]
    fn every_experiment_reads_back_from_its_name_and_every_variant_too() {
        for k in ExperimentKind::ALL {
            assert_eq!(k.name().parse::<ExperimentKind>().unwrap(), k);
        }
        for v in Variant::ALL {
            assert_eq!(v.name().parse::<Variant>().unwrap(), v);
            assert_eq!(Variant::of(&v.copilot(0.5, DEFAULT_BETA)), v);
        }
    }
}
