//! Double deep Q-learning with a target network, trained NFQI-style.
//!
//! Contract: `observe` stores transitions and counts environment steps; nothing is learned
//! until the caller asks with `train(k)`, which runs `k` minibatch updates (the paper's
//! schedule calls it once per episode with the episode's length; the browser may call it in
//! slices, with the same result, since all state carries over between calls). Every random
//! number (initial weights, exploration, minibatches) comes from the seed given to `new`.

mod checkpoint;
mod config;
mod input;
mod sampler;
mod split;
mod stats;

pub use checkpoint::CheckpointError;
pub use config::{ConfigError, DqnConfig, TargetPeriod};
pub use split::{ActingState, Experience, Learner, LearnerSpec, SplitError};
use stats::StatSums;
pub use stats::{LearnStats, ReplaySummary};

use super::adam::{Adam, clip_grad_norm};
use super::argmax;
use super::encoder::Encoder;
use super::mlp::{Mlp, Workspace};
use super::replay::{Ring, Transition};
use input::{InputStage, StageScratch};
use sa_sim::rng::SimRng;
use sampler::Sampler;

/// Buffers reused by every update so training allocates nothing per step.
#[derive(Default)]
struct Scratch {
    idx: Vec<usize>,
    inputs: Vec<f32>,
    next_inputs: Vec<f32>,
    stage: StageScratch,
    next_online: Vec<f32>,
    d_out: Vec<f32>,
    grad: Vec<f32>,
    ws: Workspace,
    ws_next: Workspace,
    /// Importance-sampling weights and TD errors of the batch (prioritised replay only).
    is_weights: Vec<f32>,
    td: Vec<f32>,
}

pub struct Dqn {
    pub cfg: DqnConfig,
    pub q: Mlp,
    pub target: Mlp,
    pub adam: Adam,
    replay: Ring<Transition>,
    sampler: Sampler,
    /// What `q` reads: the input itself, or a recurrent encoder's reading of it; `q` is
    /// then the encoder's head.
    stage: InputStage,
    rng: SimRng,
    /// Environment steps observed.
    pub env_steps: u64,
    /// Minibatch updates made.
    pub updates: u64,
    scratch: Scratch,
    single: Workspace,
    sums: StatSums,
}

impl Dqn {
    /// A learner for inputs of `input_dim` values; with `cfg.recurrent`, that is the current
    /// input and its window (`Recurrence::input_dim`).
    pub fn new(input_dim: usize, n_actions: usize, cfg: DqnConfig, seed: u64) -> Self {
        let mut rng = SimRng::new(seed);
        let mut sizes = vec![InputStage::head_dim(&cfg, input_dim)];
        sizes.extend(&cfg.hidden);
        sizes.push(n_actions);
        let q = Mlp::new(&sizes, || rng.unit());
        let adam = Adam::new(q.params().len(), cfg.lr);
        // Drawn after the head's weights, so a feed-forward learner's stream is unchanged.
        let stage = InputStage::new(&cfg, input_dim, || rng.unit());
        Dqn {
            stage,
            target: q.clone(),
            replay: Ring::new(cfg.buffer_size),
            sampler: Sampler::new(&cfg),
            q,
            adam,
            rng,
            env_steps: 0,
            updates: 0,
            cfg,
            scratch: Scratch::default(),
            single: Workspace::default(),
            sums: StatSums::default(),
        }
    }

    pub fn input_dim(&self) -> usize {
        self.stage.input_dim(&self.q)
    }

    /// Whether this learner reads a window of past inputs (`DqnConfig::recurrent`).
    pub fn is_recurrent(&self) -> bool {
        self.stage.encoder().is_some()
    }

    /// A recurrent learner's encoder (its networks and optimizer), for saving and loading.
    pub fn encoder(&self) -> Option<&Encoder> {
        self.stage.encoder()
    }

    pub fn encoder_mut(&mut self) -> Option<&mut Encoder> {
        self.stage.encoder_mut()
    }

    /// A recurrent learner's online encoder weights.
    pub fn encoder_params(&self) -> Option<&[f32]> {
        self.stage.encoder().map(|e| e.online.params())
    }

    pub fn n_actions(&self) -> usize {
        self.q.output_size()
    }

    /// The transition in replay slot `i` (0..replay_len, in no particular age order).
    pub fn replay_transition(&self, i: usize) -> &Transition {
        self.replay.get(i)
    }

    pub fn replay_len(&self) -> usize {
        self.replay.len()
    }

    /// Q values of one input.
    pub fn q_values(&mut self, input: &[f32]) -> Vec<f32> {
        let head = self.stage.one(input, &mut self.scratch.stage);
        self.q.forward(head, 1, &mut self.single).to_vec()
    }

    /// Copies the online networks into the target networks.
    fn sync_target(&mut self) {
        self.target.params_mut().copy_from_slice(self.q.params());
        self.stage.sync_target();
    }

    /// The exploration rate at the current step.
    pub fn epsilon(&self) -> f32 {
        let horizon = (self.cfg.eps_fraction * self.cfg.total_steps as f32).max(1.0);
        let frac = (self.env_steps as f32 / horizon).min(1.0);
        self.cfg.eps_start + frac * (self.cfg.eps_end - self.cfg.eps_start)
    }

    /// A uniformly random action with probability `sharing_epsilon` (drawn only when it is
    /// above 0, so the paper's runs draw nothing extra).
    pub fn sharing_exploration(&mut self) -> Option<usize> {
        let eps = self.cfg.sharing_epsilon;
        (eps > 0.0 && self.rng.unit() < eps)
            .then(|| self.rng.int_inclusive(0, self.n_actions() as i64 - 1) as usize)
    }

    /// Epsilon-greedy action (used when alpha = 0, where control sharing does not explore).
    pub fn act_epsilon_greedy(&mut self, input: &[f32]) -> usize {
        if self.rng.unit() < self.epsilon() {
            self.rng.int_inclusive(0, self.n_actions() as i64 - 1) as usize
        } else {
            argmax(&self.q_values(input))
        }
    }

    /// What the replay holds now: terminal transitions with a negative, zero and positive
    /// reward as shares of all, and the mean reward.
    pub fn replay_summary(&self) -> ReplaySummary {
        ReplaySummary::of(&self.replay)
    }

    /// The figures of the updates since the last call, and a fresh start.
    pub fn take_stats(&mut self) -> LearnStats {
        std::mem::take(&mut self.sums).stats()
    }

    pub fn observe(&mut self, t: Transition) {
        debug_assert_eq!(t.input.len(), self.input_dim());
        // Once the ring is full, the oldest transition's buffers are refilled in place: a
        // long run then frees and allocates no replay memory, so the heap cannot fragment
        // (freshly allocated buffers replacing old ones grew the process by half its size
        // over a few thousand episodes; the soak checks it).
        if let Some(slot) = self.replay.recycle_oldest() {
            slot.input.clone_from(&t.input);
            slot.next_input.clone_from(&t.next_input);
            slot.action = t.action;
            slot.reward = t.reward;
            slot.done = t.done;
        } else {
            self.replay.push(t);
        }
        self.sampler.stored(self.replay.last_slot());
        self.env_steps += 1;
        if self.cfg.target_period == TargetPeriod::EnvSteps
            && self.env_steps > self.cfg.learning_starts as u64
            && self.env_steps.is_multiple_of(self.cfg.target_update.max(1))
        {
            self.sync_target();
        }
    }

    /// The learning rate for the current step (see `DqnConfig::lr_end`).
    pub fn learning_rate(&self) -> f32 {
        match self.cfg.lr_end {
            None => self.cfg.lr,
            Some(end) => {
                let frac = (self.env_steps as f32 / self.cfg.total_steps.max(1) as f32).min(1.0);
                self.cfg.lr + frac * (end - self.cfg.lr)
            }
        }
    }

    /// Runs up to `k` minibatch updates; returns the mean loss, or `None` if learning has not
    /// started yet (too few transitions).
    pub fn train(&mut self, k: usize) -> Option<f32> {
        if self.replay.len() < self.cfg.learning_starts.max(1) || k == 0 {
            return None;
        }
        let mut total = 0.0;
        for _ in 0..k {
            total += self.update();
        }
        Some(total / k as f32)
    }

    fn update(&mut self) -> f32 {
        if self.cfg.lr_end.is_some() {
            self.adam.lr = self.learning_rate();
            self.stage.set_learning_rate(self.adam.lr);
        }
        let b = self.cfg.batch_size;
        let s = &mut self.scratch;
        let progress = (self.env_steps as f32 / self.cfg.total_steps.max(1) as f32).min(1.0);
        self.sampler.sample(
            self.replay.len(),
            b,
            progress,
            &mut self.rng,
            &mut s.idx,
            &mut s.is_weights,
        );
        let loss = self.batch_loss_and_grad();
        let s = &mut self.scratch;
        let n_head = self.q.params().len();
        // One norm over the head and the encoder, as if they were one network.
        let norm = clip_grad_norm(&mut s.grad, self.cfg.grad_clip);
        let st = &mut self.sums;
        st.updates += 1;
        st.sum_grad += f64::from(norm);
        st.max_grad = st.max_grad.max(norm);
        st.clipped += u64::from(norm > self.cfg.grad_clip);
        if self.cfg.anchor > 0.0 {
            let k = self.cfg.anchor;
            for ((g, w), w0) in s
                .grad
                .iter_mut()
                .zip(self.q.params())
                .zip(self.target.params())
            {
                *g += k * (w - w0);
            }
            self.stage.anchor(k, &mut s.grad[n_head..]);
        }
        self.adam.step(self.q.params_mut(), &s.grad[..n_head]);
        self.stage.step(&s.grad[n_head..]);
        self.updates += 1;
        if self.cfg.target_period == TargetPeriod::Updates
            && self.updates.is_multiple_of(self.cfg.target_update.max(1))
        {
            self.sync_target();
        }
        loss / b as f32
    }

    /// The loss of the minibatch in `scratch.idx` (with the importance weights in
    /// `scratch.is_weights`, if any) and its gradient in `scratch.grad`, head first, then the
    /// encoder's, before clipping; returns the loss over the batch's size. Moves no
    /// weight (prioritised replay's priorities are updated from the batch's TD errors).
    fn batch_loss_and_grad(&mut self) -> f32 {
        let b = self.cfg.batch_size;
        let n_act = self.n_actions();
        let s = &mut self.scratch;
        s.td.clear();
        s.inputs.clear();
        s.next_inputs.clear();
        for &i in &s.idx {
            let t = self.replay.get(i);
            s.inputs.extend_from_slice(&t.input);
            s.next_inputs.extend_from_slice(&t.next_input);
        }
        let (inputs, next_online, next_target) =
            self.stage.batch(&s.inputs, &s.next_inputs, b, &mut s.stage);
        // Double Q-learning: the online network picks the next action, the target values it.
        s.next_online.clear();
        s.next_online
            .extend_from_slice(self.q.forward(next_online, b, &mut s.ws_next));
        let next_target = self.target.forward(next_target, b, &mut s.ws_next);
        let q = self.q.forward(inputs, b, &mut s.ws);
        s.d_out.clear();
        s.d_out.resize(b * n_act, 0.0);
        let mut loss = 0.0;
        let delta = self.cfg.huber_delta;
        for (r, &i) in s.idx.iter().enumerate() {
            let t = self.replay.get(i);
            let row = r * n_act..(r + 1) * n_act;
            let a_next = argmax(&s.next_online[row.clone()]);
            let bootstrap = if t.done {
                0.0
            } else {
                self.cfg.gamma * next_target[r * n_act + a_next]
            };
            let y = t.reward + bootstrap;
            let q_sa = q[r * n_act + t.action as usize];
            let err = q_sa - y;
            let st = &mut self.sums;
            if st.samples == 0 {
                (st.max_q, st.min_q) = (q_sa, q_sa);
            }
            st.max_q = st.max_q.max(q_sa);
            st.min_q = st.min_q.min(q_sa);
            st.sum_abs_q += f64::from(q_sa.abs());
            st.max_abs_target = st.max_abs_target.max(y.abs());
            st.sum_abs_td += f64::from(err.abs());
            st.terminal += u64::from(t.done);
            st.samples += 1;
            let (l, g) = if err.abs() <= delta {
                (0.5 * err * err, err)
            } else {
                (delta * (err.abs() - 0.5 * delta), delta * err.signum())
            };
            let (l, g) = match s.is_weights.get(r) {
                Some(&w) => {
                    s.td.push(err);
                    (l * w, g * w)
                }
                None => (l, g),
            };
            loss += l;
            s.d_out[r * n_act + t.action as usize] = g / b as f32;
        }
        self.sampler.learned(&s.idx, &s.td);
        let n_head = self.q.params().len();
        s.grad.clear();
        s.grad.resize(n_head + self.stage.n_params(), 0.0);
        let (head_grad, own_grad) = s.grad.split_at_mut(n_head);
        self.stage.backward(
            &self.q,
            &s.d_out,
            b,
            &mut s.ws,
            head_grad,
            own_grad,
            &mut s.stage,
        );
        loss / b as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encoder::Recurrence;

    /// A two-state chain: in state A, action 1 moves to B (reward 0), action 0 ends with 0.1;
    /// in B, action 0 ends with 1, action 1 ends with 0. The optimal values are
    /// Q(A) = (0.1, gamma), Q(B) = (1, 0).
    fn chain_transitions(rng: &mut SimRng) -> Transition {
        let a_state = rng.unit() < 0.5;
        let action = rng.int_inclusive(0, 1) as u32;
        let (input, next, reward, done) = match (a_state, action) {
            (true, 0) => (vec![1.0, 0.0], vec![0.0, 0.0], 0.1, true),
            (true, _) => (vec![1.0, 0.0], vec![0.0, 1.0], 0.0, false),
            (false, 0) => (vec![0.0, 1.0], vec![0.0, 0.0], 1.0, true),
            (false, _) => (vec![0.0, 1.0], vec![0.0, 0.0], 0.0, true),
        };
        Transition {
            input,
            action,
            reward,
            next_input: next,
            done,
        }
    }

    fn small_cfg() -> DqnConfig {
        DqnConfig {
            hidden: vec![16],
            learning_starts: 64,
            target_update: 50,
            lr: 5e-3,
            gamma: 0.9,
            ..DqnConfig::default()
        }
    }

    /// Trains a learner with `cfg` on 500 chain transitions (4,000 updates) and checks it
    /// found the chain's values.
    fn learn_the_chain(cfg: DqnConfig) -> Dqn {
        let mut dqn = Dqn::new(2, 2, cfg, 1);
        let mut rng = SimRng::new(2);
        assert_eq!(dqn.train(10), None, "no learning before learning_starts");
        for _ in 0..500 {
            dqn.observe(chain_transitions(&mut rng));
        }
        for _ in 0..40 {
            dqn.train(100);
        }
        let qa = dqn.q_values(&[1.0, 0.0]);
        let qb = dqn.q_values(&[0.0, 1.0]);
        assert!(
            (qa[0] - 0.1).abs() < 0.05 && (qa[1] - 0.9).abs() < 0.05,
            "{qa:?}"
        );
        assert!((qb[0] - 1.0).abs() < 0.05 && qb[1].abs() < 0.05, "{qb:?}");
        assert_eq!(dqn.updates, 4000);
        dqn
    }

    #[test]
    fn learns_the_values_of_a_two_state_chain() {
        learn_the_chain(small_cfg());
    }

    /// Prioritised replay must converge to the same values: the importance-sampling weights
    /// undo the bias of sampling large errors more often (at beta 1, fully).
    #[test]
    fn prioritised_replay_learns_the_same_chain_values() {
        let cfg = DqnConfig {
            priority_exponent: 0.6,
            priority_beta: 1.0,
            ..small_cfg()
        };
        let dqn = learn_the_chain(cfg);
        let tree = dqn.sampler.state().expect("prioritised").0;
        assert!(tree.total() > 0.0 && tree.total().is_finite());
    }

    /// Transitions with a large TD error are replayed more often: after learning, a
    /// transition whose reward was flipped (so its error stays large) holds a priority above
    /// the median slot's.
    #[test]
    fn a_surprising_transition_gets_a_high_priority() {
        let cfg = DqnConfig {
            priority_exponent: 0.6,
            ..small_cfg()
        };
        let mut dqn = Dqn::new(2, 2, cfg, 3);
        let mut rng = SimRng::new(2);
        for _ in 0..299 {
            dqn.observe(chain_transitions(&mut rng));
        }
        dqn.observe(Transition {
            input: vec![0.0, 1.0],
            action: 0,
            reward: -50.0,
            next_input: vec![0.0, 0.0],
            done: true,
        });
        let odd = dqn.replay.last_slot();
        for _ in 0..20 {
            dqn.train(100);
        }
        let tree = dqn.sampler.state().expect("prioritised").0;
        let mut all: Vec<f64> = (0..dqn.replay_len()).map(|i| tree.priority(i)).collect();
        all.sort_by(f64::total_cmp);
        let median = all[all.len() / 2];
        assert!(
            tree.priority(odd) > 10.0 * median,
            "odd {} median {median}",
            tree.priority(odd)
        );
    }

    /// The anchor keeps a fine-tuned network near the weights its fixed target holds; off, the
    /// same updates move it further.
    #[test]
    fn the_anchor_keeps_weights_near_a_fixed_target() {
        let drift = |anchor: f32| {
            let cfg = DqnConfig {
                target_period: TargetPeriod::Never,
                anchor,
                ..small_cfg()
            };
            let mut dqn = Dqn::new(2, 2, cfg, 5);
            let start = dqn.q.params().to_vec();
            let mut rng = SimRng::new(4);
            for _ in 0..300 {
                dqn.observe(chain_transitions(&mut rng));
            }
            for _ in 0..10 {
                dqn.train(100);
            }
            let d: f32 = dqn
                .q
                .params()
                .iter()
                .zip(&start)
                .map(|(a, b)| (a - b) * (a - b))
                .sum();
            d.sqrt()
        };
        let (free, held) = (drift(0.0), drift(10.0));
        assert!(held < 0.5 * free, "anchored {held}, free {free}");
    }

    #[test]
    fn training_in_slices_equals_training_at_once() {
        let run = |slices: &[usize]| {
            let mut dqn = Dqn::new(2, 2, small_cfg(), 7);
            let mut rng = SimRng::new(3);
            for _ in 0..200 {
                dqn.observe(chain_transitions(&mut rng));
            }
            for &k in slices {
                dqn.train(k);
            }
            dqn.q.params().to_vec()
        };
        assert_eq!(run(&[120]), run(&[1, 19, 50, 50]));
    }

    #[test]
    fn reading_the_stats_changes_nothing_and_they_describe_the_updates() {
        let run = |read: bool| {
            let mut dqn = Dqn::new(2, 2, small_cfg(), 7);
            let mut rng = SimRng::new(3);
            for _ in 0..200 {
                dqn.observe(chain_transitions(&mut rng));
            }
            let mut stats = Vec::new();
            for _ in 0..5 {
                dqn.train(40);
                if read {
                    stats.push(dqn.take_stats());
                }
            }
            (dqn.q.params().to_vec(), stats)
        };
        let (quiet, _) = run(false);
        let (read, stats) = run(true);
        assert_eq!(quiet, read);
        let last = stats.last().unwrap();
        assert_eq!(last.updates, 40);
        // Rewards are at most 1 and gamma 0.9: learned values stay near [0, 1].
        assert!(last.max_q > 0.0 && last.max_q < 2.0, "{last:?}");
        assert!(last.min_q > -1.0 && last.min_q <= last.max_q, "{last:?}");
        assert!(last.terminal > 0.5 && last.terminal <= 1.0, "{last:?}");
        assert!(last.mean_grad_norm > 0.0 && last.max_grad_norm >= last.mean_grad_norm);
    }

    #[test]
    fn a_target_period_in_environment_steps_copies_on_their_multiples() {
        let cfg = DqnConfig {
            target_update: 100,
            target_period: TargetPeriod::EnvSteps,
            ..small_cfg()
        };
        let mut dqn = Dqn::new(2, 2, cfg, 1);
        let mut rng = SimRng::new(2);
        for _ in 0..150 {
            dqn.observe(chain_transitions(&mut rng));
        }
        dqn.train(30);
        assert_ne!(
            dqn.target.params(),
            dqn.q.params(),
            "no copy at update counts"
        );
        for _ in 0..50 {
            dqn.observe(chain_transitions(&mut rng));
        }
        assert_eq!(dqn.target.params(), dqn.q.params(), "copied at step 200");
    }

    #[test]
    fn the_learning_rate_decays_linearly_to_its_end_then_holds() {
        let cfg = DqnConfig {
            lr: 1e-3,
            lr_end: Some(1e-4),
            total_steps: 1000,
            ..small_cfg()
        };
        let mut dqn = Dqn::new(2, 2, cfg, 1);
        let mut rng = SimRng::new(2);
        assert_eq!(dqn.learning_rate(), 1e-3);
        for _ in 0..500 {
            dqn.observe(chain_transitions(&mut rng));
        }
        assert!((dqn.learning_rate() - 5.5e-4).abs() < 1e-7);
        dqn.train(1);
        assert!((dqn.adam.lr - 5.5e-4).abs() < 1e-7);
        for _ in 0..1000 {
            dqn.observe(chain_transitions(&mut rng));
        }
        assert!((dqn.learning_rate() - 1e-4).abs() < 1e-9);
    }

    #[test]
    fn epsilon_decays_linearly_then_holds() {
        let cfg = DqnConfig {
            total_steps: 1000,
            ..DqnConfig::default()
        };
        let mut dqn = Dqn::new(2, 2, cfg, 0);
        assert_eq!(dqn.epsilon(), 1.0);
        let t = Transition {
            input: vec![0.0; 2],
            action: 0,
            reward: 0.0,
            next_input: vec![0.0; 2],
            done: true,
        };
        for _ in 0..50 {
            dqn.observe(t.clone());
        }
        assert!((dqn.epsilon() - 0.51).abs() < 1e-5);
        for _ in 0..100 {
            dqn.observe(t.clone());
        }
        assert!((dqn.epsilon() - 0.02).abs() < 1e-6);
    }

    /// A task only memory solves: an episode shows a cue (+1 or -1) on its first tick and
    /// blanks after it; on the third tick action 0 pays 1 after +1 and action 1 pays 1 after
    /// -1. The current input is the same blank in both cases, so a feed-forward learner can
    /// value both actions at best 0.5; the recurrent learner must carry the cue through its
    /// encoder (the head's gradient reaching the LSTM through time) to value them 1 and 0.
    fn cue_episode(dqn: &mut Dqn, cue: f32, rng: &mut SimRng) {
        use super::super::history::History;
        let mut history = History::new(2, 3, 1);
        let chunks = [[cue, 1.0], [0.0, 0.0], [0.0, 0.0]];
        let input = |h: &mut History, t: usize| {
            h.push(&chunks[t]);
            let mut v = chunks[t].to_vec();
            h.write(&mut v);
            v
        };
        let mut now = input(&mut history, 0);
        for t in 0..3 {
            let action = rng.int_inclusive(0, 1) as u32;
            let done = t == 2;
            let next = if done {
                now.clone()
            } else {
                input(&mut history, t + 1)
            };
            let reward = match (done, cue > 0.0, action) {
                (true, true, 0) | (true, false, 1) => 1.0,
                _ => 0.0,
            };
            dqn.observe(Transition {
                input: now.clone(),
                action,
                reward,
                next_input: next.clone(),
                done,
            });
            now = next;
        }
    }

    fn decision_input(cue: f32) -> Vec<f32> {
        // The third tick's input: the blank, then the window (cue, blank, blank).
        vec![0.0, 0.0, cue, 1.0, 0.0, 0.0, 0.0, 0.0]
    }

    fn recurrent_cfg() -> DqnConfig {
        DqnConfig {
            recurrent: Some(Recurrence {
                hidden: 8,
                window: 3,
                stride: 1,
            }),
            ..small_cfg()
        }
    }

    #[test]
    fn a_recurrent_learner_remembers_a_cue_the_current_input_lacks() {
        let mut dqn = Dqn::new(8, 2, recurrent_cfg(), 3);
        assert!(dqn.is_recurrent());
        assert_eq!(dqn.input_dim(), 8);
        assert_eq!(
            dqn.q.input_size(),
            2 + 8,
            "the head sees the current input and h"
        );
        let mut rng = SimRng::new(4);
        for e in 0..200 {
            cue_episode(&mut dqn, if e % 2 == 0 { 1.0 } else { -1.0 }, &mut rng);
        }
        for _ in 0..40 {
            dqn.train(100);
        }
        let plus = dqn.q_values(&decision_input(1.0));
        let minus = dqn.q_values(&decision_input(-1.0));
        assert!(
            (plus[0] - 1.0).abs() < 0.15 && plus[1].abs() < 0.15,
            "after +1: {plus:?}"
        );
        assert!(
            (minus[1] - 1.0).abs() < 0.15 && minus[0].abs() < 0.15,
            "after -1: {minus:?}"
        );
        // The first tick sees the cue itself; its value is gamma times the best payoff.
        let first = dqn.q_values(&[1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]);
        assert!(first.iter().all(|q| (q - 0.81).abs() < 0.15), "{first:?}");
    }

    #[test]
    fn a_recurrent_learner_trains_the_same_in_slices() {
        let run = |slices: &[usize]| {
            let mut dqn = Dqn::new(8, 2, recurrent_cfg(), 7);
            let mut rng = SimRng::new(3);
            for e in 0..60 {
                cue_episode(&mut dqn, if e % 3 == 0 { 1.0 } else { -1.0 }, &mut rng);
            }
            for &k in slices {
                dqn.train(k);
            }
            (
                dqn.q.params().to_vec(),
                dqn.encoder_params().unwrap().to_vec(),
            )
        };
        let (head, encoder) = run(&[60]);
        assert_eq!((head.clone(), encoder.clone()), run(&[1, 29, 30]));
        let fresh = Dqn::new(8, 2, recurrent_cfg(), 7);
        assert_ne!(
            encoder,
            fresh.encoder_params().unwrap(),
            "the encoder learned"
        );
    }

    /// The minibatch gradient that reaches the encoder (through the head's input, then back
    /// through time) against finite differences of the same minibatch's loss, for every
    /// encoder weight; the targets stay fixed, as in the update itself.
    #[test]
    fn a_recurrent_learners_encoder_gradient_matches_finite_differences() {
        let mut dqn = Dqn::new(8, 2, recurrent_cfg(), 11);
        let mut rng = SimRng::new(12);
        for e in 0..40 {
            cue_episode(&mut dqn, if e % 2 == 0 { 1.0 } else { -1.0 }, &mut rng);
        }
        // Some learning first, so the head's weights carry gradient to every encoder unit.
        dqn.train(200);
        crate::replay::sample_indices(dqn.replay_len(), 32, &mut rng, &mut dqn.scratch.idx);
        dqn.scratch.is_weights.clear();
        dqn.batch_loss_and_grad();
        let n_head = dqn.q.params().len();
        let grad = dqn.scratch.grad[n_head..].to_vec();
        let scale = grad.iter().fold(0.0f32, |m, g| m.max(g.abs()));
        assert!(scale > 0.0, "the encoder gets a gradient");
        // A ReLU of the head that turns on or off within +-eps bends the loss: such weights
        // are skipped (detected by the second difference), as in the MLP's own check.
        let eps = 3e-3;
        let (mut checked, mut moved) = (0, 0);
        for (i, &g) in grad.iter().enumerate() {
            let p0 = dqn.encoder().unwrap().online.params()[i];
            let mut at = |v: f32| {
                dqn.encoder_mut().unwrap().online.params_mut()[i] = v;
                dqn.batch_loss_and_grad()
            };
            let (up, down, here) = (at(p0 + eps), at(p0 - eps), at(p0));
            moved += usize::from(g != 0.0);
            if (up - 2.0 * here + down).abs() > 1e-6 {
                continue;
            }
            let numeric = (up - down) / (2.0 * eps);
            assert!(
                (numeric - g).abs() <= 0.02 * scale + 2e-5,
                "encoder weight {i}: backprop {g} against finite differences {numeric}"
            );
            checked += 1;
        }
        // The read-out (the last 9 weights) is unused and gets none.
        assert!(grad[grad.len() - 9..].iter().all(|&g| g == 0.0));
        assert!(moved >= grad.len() / 2, "{moved} weights had a gradient");
        assert!(
            checked >= grad.len() * 9 / 10,
            "{checked} of {} checked",
            grad.len()
        );
    }

    /// Turning recurrence on draws the encoder's weights after the head's: the head starts
    /// from the same weights as a feed-forward learner of the same head size.
    #[test]
    fn a_recurrent_learners_head_starts_as_a_feed_forward_one() {
        let rec = Dqn::new(8, 2, recurrent_cfg(), 9);
        let ff = Dqn::new(10, 2, small_cfg(), 9);
        assert_eq!(rec.q.params(), ff.q.params());
    }

    #[test]
    fn a_never_period_keeps_the_starting_target() {
        let cfg = DqnConfig {
            hidden: vec![8],
            learning_starts: 20,
            target_update: 1,
            ..DqnConfig::fine_tuning()
        };
        let mut dqn = Dqn::new(3, 2, cfg, 4);
        let start = dqn.target.params().to_vec();
        let mut rng = SimRng::new(1);
        for _ in 0..200 {
            dqn.observe(Transition {
                input: vec![rng.unit(), rng.unit(), rng.unit()],
                action: rng.int_inclusive(0, 1) as u32,
                reward: rng.unit(),
                next_input: vec![rng.unit(), rng.unit(), rng.unit()],
                done: rng.unit() < 0.1,
            });
        }
        dqn.train(200);
        assert_ne!(dqn.q.params(), &start[..], "the online network learned");
        assert_eq!(dqn.target.params(), &start[..], "the target never moved");
    }
}
