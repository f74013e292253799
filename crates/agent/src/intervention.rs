//! Intervention assistance (IA): McMahan, Peng, Zhou and Kao, "Shared Autonomy with IDA:
//! Interventional Diffusion Assistance", NeurIPS 2024. The pilot's action stands unless the
//! copilot's proposal is worth more under every goal the pilot could have.
//!
//! Contract. With a goal-conditioned value `Q(s, a | g)` (the expert's; here the shipped
//! optimal pilot's network) and the goals `G` the pilot could have at `s`
//! ([`SceneKind::goal_candidates`]), the *copilot advantage* as the authors' released code
//! computes it is `A(s, a_c, a_p) = (1/|G|) sum_g sign(Q(s, a_c | g) - Q(s, a_p | g))`, in
//! [-1, 1], and IA executes the copilot's `a_c` when `A = 1` (better under every goal, as the
//! abstract states the rule), else the pilot's `a_p`. A tie under any goal counts 0, so it
//! keeps the pilot's action. No alpha: nothing is tuned per pilot. The rule is a pure
//! function of Q values ([`intervenes`]).
//!
//! What the paper bounds (as its abstract states it): the return of IA is at least about the
//! pilot's for a near-optimal pilot and at least about the copilot's for a poor one, because
//! it only replaces actions that are worse under every goal the pilot might hold. The bound
//! needs `Q` to be the expert's value; with a learned, imperfect `Q` it holds only as far as
//! `Q` ranks actions rightly.
//!
//! Variants (named as the paper and its released code have them; those that cost nothing are
//! [`Test`]'s):
//! - [`Test::AllGoals`]: IA itself, `A = 1`.
//! - [`Test::MeanAdvantage`]: the goal-averaged value difference
//!   `(1/|G|) sum_g Q(s, a_c | g) - Q(s, a_p | g) > 0`, the released code's first intervention
//!   function (it averaged Q over the goals). It intervenes more, and forgoes the guarantee.
//! - Not built here: a margin below 1 on `A` (the released code's default, 0.99, is `A = 1`
//!   for fewer than 100 goals); the advantage summed over the trajectory so far with a
//!   discount (the released code's default discount, 0, is the per-step rule); goals drawn at
//!   random over a continuous goal space when no finite set is known (both scenes here have
//!   one); and the paper's intervention-penalty baseline, a copilot trained with a cost per
//!   intervention, which is a learner rather than a rule.
//!
//! The proposal `a_c` is the greedy action of whichever copilot is in use (raw, decoded or
//! recurrent); with no trained copilot it is the action best on average over the goals
//! ([`goal_average_best`], [`Proposal::GoalAverage`]).

use serde::{Deserialize, Serialize};

use super::argmax;
use super::mlp::{Mlp, Workspace};
use sa_sim::SceneKind;

/// When the copilot's proposal replaces the pilot's action.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Test {
    /// Better under every goal (`A = 1`): IA as the paper defines it.
    #[default]
    AllGoals,
    /// Better on average over the goals (the released code's first function).
    MeanAdvantage,
}

/// Where the proposal comes from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Proposal {
    /// The copilot's own greedy action (exploring as equation 3's copilot does).
    #[default]
    Copilot,
    /// The action with the highest mean value over the goals, from the judge alone: no
    /// copilot network is used or trained.
    GoalAverage,
    /// The action whose smallest margin over the pilot's action, across the goals, is the
    /// largest (from the judge alone): the copilot intervenes whenever any action beats the
    /// pilot's under every goal, with the one that beats it by most in the worst case.
    Dominant,
}

/// The intervention rule's settings, as runs and sessions record them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Intervention {
    #[serde(default)]
    pub test: Test,
    #[serde(default)]
    pub proposal: Proposal,
}

impl Intervention {
    /// The variant the page and studies use where none is named (a `pilot-intervention`
    /// block, the form's "intervention"): IA's test with the goal-average proposal. Chosen on
    /// seeds 1000-1002 of `sa experiment assistance` (both scenes, every simulated pilot): it
    /// was the only variant never worse than any pilot alone on both scenes (the dominant
    /// proposal crashed the quadrotor's hovering pilots; the copilot's own proposal, trained
    /// from scratch, helped least), docs/results.md "Intervention assistance".
    pub const CHOSEN: Intervention = Intervention {
        test: Test::AllGoals,
        proposal: Proposal::GoalAverage,
    };

    /// The name runs and sessions carry: `intervention`, with the variant after it when it
    /// is not the paper's.
    pub fn name(self) -> String {
        let mut s = String::from("intervention");
        if self.test == Test::MeanAdvantage {
            s.push_str("-mean");
        }
        match self.proposal {
            Proposal::Copilot => {}
            Proposal::GoalAverage => s.push_str("-goal-average"),
            Proposal::Dominant => s.push_str("-dominant"),
        }
        s
    }
}

/// The copilot advantage (as the released code computes it): the mean over goals of the sign of
/// `Q(s, proposal | g) - Q(s, pilot | g)`. `rows` holds one row of `actions` Q values per goal.
pub fn copilot_advantage(rows: &[f32], actions: usize, pilot: usize, proposal: usize) -> f32 {
    let n = rows.len() / actions;
    if n == 0 {
        return 0.0;
    }
    let sum: f32 = rows
        .chunks_exact(actions)
        .map(|q| match q[proposal].partial_cmp(&q[pilot]) {
            Some(core::cmp::Ordering::Greater) => 1.0,
            Some(core::cmp::Ordering::Less) => -1.0,
            // Equal, or a NaN: no evidence for the copilot.
            _ => 0.0,
        })
        .sum();
    sum / n as f32
}

/// Whether the proposal replaces the pilot's action under `test`. Never when they are the
/// same action, nor when there is no goal to judge by.
pub fn intervenes(test: Test, rows: &[f32], actions: usize, pilot: usize, proposal: usize) -> bool {
    if proposal == pilot || rows.len() < actions {
        return false;
    }
    match test {
        Test::AllGoals => rows.chunks_exact(actions).all(|q| q[proposal] > q[pilot]),
        Test::MeanAdvantage => {
            let n = (rows.len() / actions) as f64;
            let mean: f64 = rows
                .chunks_exact(actions)
                .map(|q| f64::from(q[proposal]) - f64::from(q[pilot]))
                .sum::<f64>()
                / n;
            mean > 0.0
        }
    }
}

/// The action whose value averaged over the goals is highest (the first of equals).
pub fn goal_average_best(rows: &[f32], actions: usize) -> usize {
    let n = rows.len() / actions;
    let mut mean = vec![0.0f32; actions];
    for q in rows.chunks_exact(actions) {
        for (m, &v) in mean.iter_mut().zip(q) {
            *m += v;
        }
    }
    if n > 0 {
        mean.iter_mut().for_each(|m| *m /= n as f32);
    }
    argmax(&mean)
}

/// The action with the largest worst-case margin over `pilot` across the goals (the first
/// of equals; `pilot` itself, margin 0, when no action beats it under every goal).
pub fn most_dominant(rows: &[f32], actions: usize, pilot: usize) -> usize {
    let mut best = (pilot, 0.0f32);
    for a in 0..actions {
        let worst = rows
            .chunks_exact(actions)
            .map(|q| q[a] - q[pilot])
            .fold(f32::INFINITY, f32::min);
        if worst > best.1 {
            best = (a, worst);
        }
    }
    best.0
}

/// The judge: a goal-conditioned network `[observation; goal] -> Q per action` and the scene
/// whose goal candidates it weighs.
#[derive(Clone, Debug)]
pub struct GoalValue {
    model: Mlp,
    scene: SceneKind,
    obs_dim: usize,
    /// What the judge is, for records ("the shipped optimal pilot, paper preset").
    pub source: String,
    ws: Workspace,
    batch: Vec<f32>,
    rows: Vec<f32>,
}

impl GoalValue {
    /// `None` when the network does not take `[observation; goal]` for this scene.
    pub fn new(model: Mlp, scene: SceneKind, source: String) -> Option<GoalValue> {
        let spec = scene.spec();
        (model.input_size() == spec.obs_dim + spec.goal_dim
            && model.output_size() == spec.actions.len())
        .then(|| GoalValue {
            model,
            scene,
            obs_dim: spec.obs_dim,
            source,
            ws: Workspace::default(),
            batch: Vec::new(),
            rows: Vec::new(),
        })
    }

    pub fn actions(&self) -> usize {
        self.model.output_size()
    }

    /// `Q(s, . | g)` for every goal candidate at `obs`, one row per goal.
    pub fn rows(&mut self, obs: &[f32]) -> &[f32] {
        let obs = &obs[..self.obs_dim];
        let goals = self.scene.goal_candidates(obs);
        self.batch.clear();
        for g in &goals {
            self.batch.extend_from_slice(obs);
            self.batch.extend_from_slice(g);
        }
        let q = self.model.forward(&self.batch, goals.len(), &mut self.ws);
        self.rows.clear();
        self.rows.extend_from_slice(q);
        &self.rows
    }

    /// The executed action: the proposal (the judge's own, per `rule.proposal`, when
    /// `proposal` is `None`) if `rule` says it replaces the pilot's, else the pilot's.
    /// Returns it and whether the copilot intervened.
    pub fn decide(
        &mut self,
        rule: Intervention,
        obs: &[f32],
        pilot: usize,
        proposal: Option<usize>,
    ) -> (usize, bool) {
        let actions = self.actions();
        let rows = self.rows(obs);
        let proposal = proposal.unwrap_or_else(|| match rule.proposal {
            Proposal::Dominant => most_dominant(rows, actions, pilot),
            _ => goal_average_best(rows, actions),
        });
        if intervenes(rule.test, rows, actions, pilot, proposal) {
            (proposal, true)
        } else {
            (pilot, false)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // Three goals, four actions: rows are goals.
    const DOMINATED: [f32; 12] = [
        1.0, 2.0, 0.0, 5.0, //
        1.0, 3.0, 0.5, 0.0, //
        0.0, 4.0, 0.1, 9.0,
    ];

    #[test]
    fn a_pilot_action_worse_under_every_goal_is_replaced() {
        // Action 1 beats action 0 under all three goals.
        assert!(intervenes(Test::AllGoals, &DOMINATED, 4, 0, 1));
        assert_eq!(copilot_advantage(&DOMINATED, 4, 0, 1), 1.0);
    }

    #[test]
    fn a_pilot_action_best_for_some_goal_stands() {
        // Action 3 is the best of all under goals 0 and 2 but the worst under goal 1: a
        // pilot who wants goal 1 is not overruled by a copilot proposing 3, and a pilot
        // choosing 3 is not overruled by 1.
        assert!(!intervenes(Test::AllGoals, &DOMINATED, 4, 1, 3));
        assert!(!intervenes(Test::AllGoals, &DOMINATED, 4, 3, 1));
        assert!(copilot_advantage(&DOMINATED, 4, 1, 3) < 1.0);
    }

    #[test]
    fn ties_keep_the_pilots_action() {
        // Equal under one goal, better under the others: not better under every goal.
        let q = [1.0, 2.0, 3.0, 3.0, 0.0, 1.0];
        assert!(!intervenes(Test::AllGoals, &q, 2, 0, 1));
        // Equal under every goal.
        let q = [2.0, 2.0, 7.0, 7.0];
        assert!(!intervenes(Test::AllGoals, &q, 2, 0, 1));
        assert!(!intervenes(Test::MeanAdvantage, &q, 2, 0, 1));
        assert_eq!(copilot_advantage(&q, 2, 0, 1), 0.0);
    }

    #[test]
    fn the_same_action_or_no_goal_never_intervenes() {
        assert!(!intervenes(Test::AllGoals, &DOMINATED, 4, 2, 2));
        assert!(!intervenes(Test::AllGoals, &[], 4, 0, 1));
        assert!(!intervenes(Test::MeanAdvantage, &[], 4, 0, 1));
    }

    #[test]
    fn the_mean_advantage_variant_weighs_the_size_of_the_differences() {
        // Action 3 against action 1: +3, -3, +5 over the goals: positive on average, though
        // worse under goal 1.
        assert!(intervenes(Test::MeanAdvantage, &DOMINATED, 4, 1, 3));
        assert!(!intervenes(Test::AllGoals, &DOMINATED, 4, 1, 3));
        // Action 2 against action 1 is worse on average.
        assert!(!intervenes(Test::MeanAdvantage, &DOMINATED, 4, 1, 2));
    }

    #[test]
    fn the_advantage_counts_goals_not_magnitudes() {
        // 2 goals for the copilot by a hair, one against by a mile: (1 + 1 - 1) / 3.
        let q = [0.0, 0.001, 0.0, 0.001, 100.0, 0.0];
        assert!((copilot_advantage(&q, 2, 0, 1) - 1.0 / 3.0).abs() < 1e-6);
    }

    #[test]
    fn the_goal_average_best_is_the_best_mean_column() {
        // Means: 0.67, 3.0, 0.2, 4.67.
        assert_eq!(goal_average_best(&DOMINATED, 4), 3);
        assert_eq!(goal_average_best(&[1.0, 1.0], 2), 0);
    }
}
