//! The copilot: a double-DQN on `[observation; embedding of the pilot's action]` that shares
//! control with the pilot through equation 3, the authors' cascade, or intervention.
//!
//! Contract: `act` returns the executed action at the alpha the caller passes (the copilot
//! owns no alpha: the page lowers it to 0 while no key is held, evaluations use the
//! evaluating pilot's); with alpha = 0 the copilot explores epsilon-greedily (control sharing
//! does not explore there), with alpha > 0 the sharing rule itself is the exploration. Under
//! intervention alpha is never read: the pilot's action stands unless the judge finds the
//! copilot's proposal better under every goal. `record` stores the step in replay;
//! `train_after_episode` runs the NFQI updates (as many as the episode had steps).

use super::decoder::GoalDecoder;
use super::diffusion::DiffusionPolicy;
use super::dqn::{
    ActingState, CheckpointError, Dqn, DqnConfig, Experience, LearnerSpec, SplitError,
};
use super::history::History;
use super::intervention::{GoalValue, Intervention, Proposal};
use super::mlp::Mlp;
use super::replay::Transition;
use super::sharing::{DiffusionRule, SharingRule};
use sa_sim::{ActionSpace, Preset};

/// What the copilot sees of the pilot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PilotInput {
    /// The raw action embedding: a one-hot of the pilot's action (the paper's default).
    OneHot,
    /// Nothing: the solo copilot.
    None,
    /// The private goal itself instead of the pilot's action: what the optimal pilot is
    /// trained on.
    Goal { dim: usize },
    /// A goal decoder's estimate instead of the pilot's action (paper section 4): the same
    /// slot as `Goal`, so a pilot's network can warm-start this copilot, but filled by the
    /// copilot's [`GoalDecoder`], never by the true goal, and trained without the goal's
    /// shaping.
    Decoded { dim: usize },
}

impl PilotInput {
    /// The name saved in weight records.
    pub fn name(self) -> &'static str {
        match self {
            PilotInput::OneHot => "one_hot",
            PilotInput::None => "none",
            PilotInput::Goal { .. } => "goal",
            PilotInput::Decoded { .. } => "decoded",
        }
    }

    /// Values appended to the observation.
    pub fn width(self, n_actions: usize) -> usize {
        match self {
            PilotInput::OneHot => n_actions,
            PilotInput::None => 0,
            PilotInput::Goal { dim } | PilotInput::Decoded { dim } => dim,
        }
    }

    /// Whether the network sees the goal, and so may learn from the goal's shaping reward.
    pub fn sees_goal(self) -> bool {
        matches!(self, PilotInput::Goal { .. })
    }
}

pub struct Copilot {
    /// The learner; read from outside `agent/` through the methods below, so nothing
    /// outside touches a network's parameters.
    pub(crate) dqn: Dqn,
    pub space: &'static ActionSpace,
    pub input_mode: PilotInput,
    /// How control is shared (equation 3 unless a preset says otherwise), with intervention's
    /// judge inside its variant.
    sharing: Sharing,
    /// What fills a [`PilotInput::Decoded`] input; a decoded copilot without one sees the
    /// zero goal (attach one with [`Copilot::with_decoder`]).
    pub decoder: Option<Box<dyn GoalDecoder>>,
    /// Whether a decoded copilot adds the shaping of the goal it believes in to its reward
    /// (see [`Copilot::shaping_goal`]).
    pub shape_decoded: bool,
    /// A recurrent copilot's window of this episode's past inputs (`DqnConfig::recurrent`).
    history: Option<History>,
    obs_dim: usize,
    /// The transitions stored since the last [`Copilot::take_experience`], kept while this
    /// copilot acts for a [`crate::dqn::Learner`] elsewhere (see `dqn::split`).
    journal: Option<Vec<Transition>>,
}

/// How a copilot shares control. Intervention holds its judge, so no copilot intervenes
/// without one (the rule would otherwise keep the pilot's every action, silently).
#[derive(Clone)]
enum Sharing {
    /// Equation 3 or the authors' cascade, at the alpha `act` is given.
    ByAlpha(SharingRule),
    /// Intervention assistance, judged by the goal-conditioned value `judge` (boxed: a judge
    /// is a network and its buffers, the other variant a byte).
    Intervention {
        rule: Intervention,
        judge: Box<GoalValue>,
    },
    /// The diffusion copilot's action, and for IDA the judge that must find it better under
    /// every goal. The Q network is not used.
    Diffusion {
        rule: DiffusionRule,
        model: Box<DiffusionPolicy>,
        judge: Option<Box<GoalValue>>,
    },
}

/// Intervention asked for through [`Copilot::with_sharing`], which has no judge to give it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error(
    "intervention and the diffusion rules need their networks: attach them with Copilot::with_intervention or Copilot::with_diffusion (pilots::decoding::share_by does)"
)]
pub struct NeedsJudge;

/// A network whose layers do not fit this copilot's, refused as a warm start.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("cannot start from a network of sizes {theirs:?}: this copilot's are {ours:?}")]
pub struct WarmStartError {
    pub theirs: Vec<usize>,
    pub ours: Vec<usize>,
}

impl Copilot {
    pub fn new(
        obs_dim: usize,
        space: &'static ActionSpace,
        input_mode: PilotInput,
        cfg: DqnConfig,
        seed: u64,
    ) -> Self {
        let base = obs_dim + input_mode.width(space.len());
        let history = cfg
            .recurrent
            .map(|r| History::new(base, r.window, r.stride));
        let input_dim = cfg.recurrent.map_or(base, |r| r.input_dim(base));
        Copilot {
            history,
            dqn: Dqn::new(input_dim, space.len(), cfg, seed),
            space,
            input_mode,
            sharing: Sharing::ByAlpha(SharingRule::Equation3),
            decoder: None,
            shape_decoded: false,
            obs_dim,
            journal: None,
        }
    }

    /// The goal whose shaping this copilot learns with, beside the general and feedback
    /// rewards: its decoder's current estimate, when it has one and `shape_decoded` is set.
    /// The optimal pilot's network was trained with the true goal's shaping; a copilot
    /// warm-started from it keeps the same targets where its estimate is right, instead of
    /// relearning every value without the shaping (which, measured, decays its help to
    /// hovering within 100 episodes). It never sees the true goal.
    pub fn shaping_goal(&self) -> Option<&[f32]> {
        match (self.input_mode, &self.decoder) {
            (PilotInput::Decoded { .. }, Some(d)) if self.shape_decoded => Some(d.estimate()),
            _ => None,
        }
    }

    /// The same copilot reading its goal slot from `decoder`.
    pub fn with_decoder(mut self, decoder: Box<dyn GoalDecoder>) -> Self {
        self.decoder = Some(decoder);
        self
    }

    /// Starts from another network's weights (both Q and target; the optimizer starts
    /// afresh): a decoded copilot from the optimal pilot's goal-conditioned network, whose
    /// input has the same layout. A recurrent copilot's head reads the encoder's hidden
    /// state after that same input: it takes the other network's weights for the input it
    /// shares and zero weights from the hidden state, so it starts acting exactly as the
    /// network it starts from, and learns to use its memory from there. Refused when the
    /// layer sizes differ otherwise.
    pub fn warm_start_from(&mut self, other: &Copilot) -> Result<(), WarmStartError> {
        let (ours, theirs) = (self.dqn.q.sizes().to_vec(), other.dqn.q.sizes().to_vec());
        let memory = self.dqn.cfg.recurrent.map_or(0, |r| r.hidden);
        let fits = ours.len() == theirs.len()
            && ours[1..] == theirs[1..]
            && ours[0] == theirs[0] + memory
            && !other.dqn.is_recurrent();
        if !fits {
            return Err(WarmStartError { theirs, ours });
        }
        let mut params = vec![0.0f32; self.dqn.q.params().len()];
        let src = other.dqn.q.params();
        // Layer 0 is row-major by input: the shared inputs' rows come first, the hidden
        // state's rows (the head's last inputs) stay zero. Every later layer is the same.
        let n_out = ours[1];
        let (_, b_theirs) = other.dqn.q.layer_offsets(0);
        let (_, b_ours) = self.dqn.q.layer_offsets(0);
        params[..theirs[0] * n_out].copy_from_slice(&src[..theirs[0] * n_out]);
        params[b_ours..].copy_from_slice(&src[b_theirs..]);
        self.dqn.q.params_mut().copy_from_slice(&params);
        self.dqn.target.params_mut().copy_from_slice(&params);
        Ok(())
    }

    /// A new episode: the decoder and the history forget the last one.
    pub fn begin_episode(&mut self) {
        if let Some(d) = self.decoder.as_mut() {
            d.reset();
        }
        if let Some(h) = self.history.as_mut() {
            h.clear();
        }
    }

    /// Shows the decoder the pilot's action on this observation, and adds this tick's input
    /// to a recurrent copilot's history (once per tick, before the copilot's input for it is
    /// built, so that input's window ends with this tick).
    pub fn observe_pilot(&mut self, obs: &[f32], pilot: usize, goal: &[f32]) {
        if let Some(d) = self.decoder.as_mut() {
            d.observe(obs, pilot);
        }
        if self.history.is_some() {
            let tick = self.base_input(obs, pilot, goal);
            if let Some(h) = self.history.as_mut() {
                h.push(&tick);
            }
        }
    }

    /// The rule this copilot shares control by.
    pub fn sharing(&self) -> SharingRule {
        match &self.sharing {
            Sharing::ByAlpha(r) => *r,
            Sharing::Intervention { rule, .. } => SharingRule::Intervention(*rule),
            Sharing::Diffusion { rule, .. } => SharingRule::Diffusion(*rule),
        }
    }

    /// The same copilot sharing control by a rule that takes an alpha. Intervention is
    /// refused: it needs its judge ([`Copilot::with_intervention`]).
    pub fn with_sharing(mut self, rule: SharingRule) -> Result<Self, NeedsJudge> {
        if let SharingRule::Intervention(_) | SharingRule::Diffusion(_) = rule {
            return Err(NeedsJudge);
        }
        self.sharing = Sharing::ByAlpha(rule);
        Ok(self)
    }

    /// The same copilot sharing control by its preset's rule (equation 3 for the paper's,
    /// the cascade for the authors'), neither of which needs a judge.
    pub fn with_preset_sharing(self, preset: Preset) -> Self {
        let rule = SharingRule::of(preset);
        Copilot {
            sharing: Sharing::ByAlpha(rule),
            ..self
        }
    }

    /// The same copilot sharing control by intervention assistance, judged by `judge`.
    pub fn with_intervention(mut self, rule: Intervention, judge: GoalValue) -> Self {
        self.sharing = Sharing::Intervention {
            rule,
            judge: Box::new(judge),
        };
        self
    }

    /// The same copilot sharing control by the diffusion copilot `model` (and, for IDA, its
    /// `judge`; refused without one, as intervention is).
    pub fn with_diffusion(
        mut self,
        rule: DiffusionRule,
        model: DiffusionPolicy,
        judge: Option<GoalValue>,
    ) -> Result<Self, NeedsJudge> {
        if rule.ida && judge.is_none() {
            return Err(NeedsJudge);
        }
        self.sharing = Sharing::Diffusion {
            rule,
            model: Box::new(model),
            judge: judge.map(Box::new),
        };
        Ok(self)
    }

    /// The diffusion copilot this copilot shares control with, if it does.
    pub fn diffusion_model(&self) -> Option<&DiffusionPolicy> {
        match &self.sharing {
            Sharing::Diffusion { model, .. } => Some(model),
            _ => None,
        }
    }

    /// The continuous lander's executed throttle under the diffusion rule (the denoised point
    /// itself); `None` for any other rule (IDA's judge weighs discrete actions only).
    pub fn act_throttle(
        &mut self,
        obs: &[f32],
        pilot: sa_sim::Throttle,
    ) -> Option<sa_sim::Throttle> {
        match &mut self.sharing {
            Sharing::Diffusion { rule, model, .. } if !rule.ida => {
                Some(model.act_throttle(&obs[..self.obs_dim], pilot, rule.gamma()))
            }
            _ => None,
        }
    }

    /// The same copilot sharing control as `other` does (its rule, and its judge when it
    /// intervenes): a copilot loaded or reset in a page keeps the page's rule.
    pub fn with_sharing_of(mut self, other: &Copilot) -> Self {
        self.sharing = other.sharing.clone();
        self
    }

    /// What judges this copilot's interventions, when it intervenes.
    pub fn judge(&self) -> Option<&GoalValue> {
        match &self.sharing {
            Sharing::Intervention { judge, .. } => Some(judge),
            Sharing::Diffusion { judge, .. } => judge.as_deref(),
            Sharing::ByAlpha(_) => None,
        }
    }

    /// Intervention's executed action: the proposal (`explore`: the copilot's, perhaps
    /// replaced by sharing's exploration draw) if the judge finds it better under every goal.
    /// The diffusion rules' executed action: the model's denoised action, and for IDA only
    /// where intervention's test passes (with the paper's test: better under every goal).
    fn diffuse(&mut self, input: &[f32], pilot: usize) -> usize {
        let Sharing::Diffusion { rule, model, judge } = &mut self.sharing else {
            unreachable!("called only for a diffusing copilot")
        };
        let obs = &input[..self.obs_dim];
        let proposal = model.act(obs, pilot, rule.gamma());
        match judge {
            Some(j) if rule.ida => {
                j.decide(Intervention::default(), obs, pilot, Some(proposal))
                    .0
            }
            _ => proposal,
        }
    }

    fn intervene(&mut self, input: &[f32], pilot: usize, explore: bool) -> usize {
        let Sharing::Intervention { rule, judge } = &mut self.sharing else {
            unreachable!("called only for an intervening copilot")
        };
        let proposal = match rule.proposal {
            Proposal::GoalAverage | Proposal::Dominant => None,
            Proposal::Copilot => Some(
                match explore.then(|| self.dqn.sharing_exploration()).flatten() {
                    Some(a) => a,
                    None => super::argmax(&self.dqn.q_values(input)),
                },
            ),
        };
        judge
            .decide(*rule, &input[..self.obs_dim], pilot, proposal)
            .0
    }

    /// The network's input for this observation, pilot action and goal (the goal is read
    /// only in [`PilotInput::Goal`] mode; a decoded input holds the decoder's current
    /// estimate); a recurrent copilot's is followed by its window of past ticks, which ends
    /// with the last tick [`Copilot::observe_pilot`] saw.
    pub fn input(&self, obs: &[f32], pilot: usize, goal: &[f32]) -> Vec<f32> {
        let mut v = self.base_input(obs, pilot, goal);
        if let Some(h) = &self.history {
            h.write(&mut v);
        }
        v
    }

    /// One tick's input: the observation and what the copilot sees of the pilot.
    fn base_input(&self, obs: &[f32], pilot: usize, goal: &[f32]) -> Vec<f32> {
        debug_assert_eq!(obs.len(), self.obs_dim);
        let mut v = obs.to_vec();
        match self.input_mode {
            PilotInput::OneHot => {
                v.extend((0..self.space.len()).map(|a| if a == pilot { 1.0 } else { 0.0 }))
            }
            PilotInput::None => {}
            PilotInput::Goal { dim } => {
                debug_assert_eq!(goal.len(), dim);
                v.extend_from_slice(goal)
            }
            PilotInput::Decoded { dim } => match self.decoder.as_ref() {
                Some(d) => {
                    debug_assert_eq!(d.estimate().len(), dim);
                    v.extend_from_slice(d.estimate())
                }
                None => v.extend(std::iter::repeat_n(0.0, dim)),
            },
        }
        v
    }

    pub fn obs_dim(&self) -> usize {
        self.obs_dim
    }

    /// The action to execute while learning, control shared at `alpha`.
    pub fn act(&mut self, input: &[f32], pilot: usize, alpha: f32) -> usize {
        let rule = match &self.sharing {
            // No alpha: the rule decides alone, its proposal exploring as equation 3's does.
            Sharing::Intervention { .. } => return self.intervene(input, pilot, true),
            Sharing::Diffusion { .. } => return self.diffuse(input, pilot),
            Sharing::ByAlpha(rule) => *rule,
        };
        if alpha <= 0.0 {
            self.dqn.act_epsilon_greedy(input)
        } else if let Some(a) = self.dqn.sharing_exploration() {
            a
        } else {
            let q = self.dqn.q_values(input);
            rule.choose(&q, pilot, alpha, self.space)
        }
    }

    /// The action without exploration, for evaluation.
    pub fn act_greedy(&mut self, input: &[f32], pilot: usize, alpha: f32) -> usize {
        let rule = match &self.sharing {
            Sharing::Intervention { .. } => return self.intervene(input, pilot, false),
            Sharing::Diffusion { .. } => return self.diffuse(input, pilot),
            Sharing::ByAlpha(rule) => *rule,
        };
        let q = self.dqn.q_values(input);
        rule.choose(&q, pilot, alpha, self.space)
    }

    pub fn record(
        &mut self,
        input: Vec<f32>,
        action: usize,
        reward: f32,
        next: Vec<f32>,
        done: bool,
    ) {
        let t = Transition {
            input,
            action: action as u32,
            reward,
            next_input: next,
            done,
        };
        if let Some(j) = self.journal.as_mut() {
            j.push(t.clone());
        }
        self.dqn.observe(t);
    }

    /// From now on, this copilot acts for a learner elsewhere: what it stores is kept for
    /// [`Copilot::take_experience`], and its training is the learner's
    /// ([`Copilot::take_acting_state`]); see `dqn::split`.
    pub fn act_for_learner(&mut self) {
        self.journal.get_or_insert_with(Vec::new);
    }

    /// What to build the learner this copilot acts for: its shape and its whole state.
    pub fn learner_parts(&self) -> (LearnerSpec, Vec<u8>) {
        (self.dqn.spec(), self.dqn.checkpoint())
    }

    /// The transitions stored since the last call and the generator as acting left it, for
    /// the learner ([`crate::dqn::Learner::train`]). Empty unless
    /// [`Copilot::act_for_learner`] was called.
    pub fn take_experience(&mut self) -> Experience {
        let transitions = self
            .journal
            .as_mut()
            .map(std::mem::take)
            .unwrap_or_default();
        self.dqn.experience(transitions)
    }

    /// The learner's answer: this copilot acts from now on as the learner would, all or
    /// nothing.
    pub fn take_acting_state(&mut self, s: ActingState) -> Result<(), SplitError> {
        self.dqn.take_acting_state(s)
    }

    /// The learner's whole state (networks, optimizer, replay, generator, counters), so a
    /// study page that reloads continues bit for bit (see `dqn::checkpoint`). The decoder and
    /// the history are not in it: both start afresh with every episode.
    pub fn checkpoint(&self) -> Vec<u8> {
        self.dqn.checkpoint()
    }

    /// Takes a [`Copilot::checkpoint`] of a copilot built the same way, all or nothing.
    pub fn restore(&mut self, bytes: &[u8]) -> Result<(), CheckpointError> {
        self.dqn.restore(bytes)
    }

    pub fn train_after_episode(&mut self, episode_steps: usize) -> Option<f32> {
        self.dqn.train(episode_steps)
    }
}

/// What code outside `agent/` reads of the learner: counters, the replay, Q values and
/// read-only views of the online network. The only ways to change its weights are learning
/// ([`Copilot::train_after_episode`]), a warm start, a checkpoint and [`Copilot::return_to`].
impl Copilot {
    /// Minibatch updates made.
    pub fn updates(&self) -> u64 {
        self.dqn.updates
    }

    /// Environment steps observed.
    pub fn env_steps(&self) -> u64 {
        self.dqn.env_steps
    }

    pub fn replay_len(&self) -> usize {
        self.dqn.replay_len()
    }

    /// The transition in replay slot `i` (0..replay_len, in no particular age order).
    pub fn replay_transition(&self, i: usize) -> &super::replay::Transition {
        self.dqn.replay_transition(i)
    }

    pub fn replay_summary(&self) -> super::dqn::ReplaySummary {
        self.dqn.replay_summary()
    }

    /// The divergence figures of the updates since the last call.
    pub fn take_stats(&mut self) -> super::dqn::LearnStats {
        self.dqn.take_stats()
    }

    /// The online network's Q values for one input of [`Copilot::input_dim`] values.
    pub fn q_values(&mut self, input: &[f32]) -> Vec<f32> {
        self.dqn.q_values(input)
    }

    pub fn input_dim(&self) -> usize {
        self.dqn.input_dim()
    }

    /// Whether the learner reads a window of past inputs (`DqnConfig::recurrent`).
    pub fn is_recurrent(&self) -> bool {
        self.dqn.is_recurrent()
    }

    pub fn config(&self) -> &DqnConfig {
        &self.dqn.cfg
    }

    /// The online Q network's weights, read-only (equality and finiteness checks).
    pub fn q_params(&self) -> &[f32] {
        self.dqn.q.params()
    }

    /// Whether every weight and optimizer moment is finite.
    pub fn is_finite(&self) -> bool {
        let finite = |xs: &[f32]| xs.iter().all(|x| x.is_finite());
        finite(self.dqn.q.params())
            && finite(self.dqn.target.params())
            && finite(&self.dqn.adam.m)
            && finite(&self.dqn.adam.v)
    }

    /// A frozen copy of the online Q network, for a rule that weighs actions by it
    /// (intervention's judge, a decoder's model of the pilot).
    pub fn q_network(&self) -> Mlp {
        self.dqn.q.clone()
    }

    /// Sets the online and target networks to `params`, a copy of [`Copilot::q_params`]
    /// taken earlier from this copilot (a checkpoint to return to, as the optimal pilot's
    /// selection keeps the best network it saw). The optimizer and replay go on as they are.
    pub fn return_to(&mut self, params: &[f32]) {
        assert_eq!(
            params.len(),
            self.dqn.q.params().len(),
            "weights of this copilot"
        );
        self.dqn.q.params_mut().copy_from_slice(params);
        self.dqn.target.params_mut().copy_from_slice(params);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::SceneKind;

    fn copilot() -> Copilot {
        let spec = SceneKind::Lander.spec();
        Copilot::new(
            spec.obs_dim,
            spec.actions,
            PilotInput::OneHot,
            DqnConfig::default(),
            0,
        )
    }

    /// `with_sharing(Intervention)` used to be accepted without a judge, and such a copilot
    /// silently kept the pilot's every action.
    #[test]
    fn intervention_without_a_judge_is_refused() {
        let rule = SharingRule::Intervention(Intervention::default());
        assert_eq!(copilot().with_sharing(rule).err(), Some(NeedsJudge));
        let c = copilot()
            .with_sharing(SharingRule::AuthorsCascade)
            .expect("the cascade takes an alpha");
        assert_eq!(c.sharing(), SharingRule::AuthorsCascade);
        assert!(c.judge().is_none());
    }

    #[test]
    fn an_intervening_copilot_carries_its_judge_and_passes_it_on() {
        let spec = SceneKind::Lander.spec();
        let mut units = 0.0f32;
        let net = Mlp::new(
            &[spec.obs_dim + spec.goal_dim, 8, spec.actions.len()],
            || {
                units += 0.01;
                units.sin()
            },
        );
        let judge = GoalValue::new(net, SceneKind::Lander, "a test network".into()).unwrap();
        let rule = Intervention::default();
        let c = copilot().with_intervention(rule, judge);
        assert_eq!(c.sharing(), SharingRule::Intervention(rule));
        let copy = copilot().with_sharing_of(&c);
        assert_eq!(copy.sharing(), SharingRule::Intervention(rule));
        assert_eq!(
            copy.judge().map(|j| j.source.as_str()),
            Some("a test network")
        );
        // And back to a rule with an alpha, which leaves no judge behind.
        let plain = copy.with_preset_sharing(Preset::Paper);
        assert_eq!(plain.sharing(), SharingRule::Equation3);
        assert!(plain.judge().is_none());
    }
}
