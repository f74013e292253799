//! Double deep Q-learning with a target network, trained NFQI-style.
//!
//! Contract: `observe` stores transitions and counts environment steps; nothing is learned
//! until the caller asks with `train(k)`, which runs `k` minibatch updates (the paper's
//! schedule calls it once per episode with the episode's length; the browser may call it in
//! slices, with the same result, since all state carries over between calls). Every random
//! number (initial weights, exploration, minibatches) comes from the seed given to `new`.

use super::adam::{Adam, clip_grad_norm};
use super::argmax;
use super::mlp::{Mlp, Workspace};
use super::replay::{Ring, Transition, sample_indices};
use crate::sim::rng::SimRng;

/// Hyperparameters; the defaults are the authors' (reference section 3).
#[derive(Clone, Debug, PartialEq)]
pub struct DqnConfig {
    pub hidden: Vec<usize>,
    pub lr: f32,
    pub gamma: f32,
    pub buffer_size: usize,
    pub batch_size: usize,
    /// No update before the replay holds this many transitions.
    pub learning_starts: usize,
    /// Copy the online network into the target network every this many updates.
    pub target_update: u64,
    pub grad_clip: f32,
    pub huber_delta: f32,
    /// Epsilon-greedy exploration: from `eps_start` to `eps_end` linearly over the first
    /// `eps_fraction` of `total_steps` environment steps.
    pub eps_start: f32,
    pub eps_end: f32,
    pub eps_fraction: f32,
    pub total_steps: u64,
}

impl Default for DqnConfig {
    fn default() -> Self {
        DqnConfig {
            hidden: vec![64, 64],
            lr: 1e-3,
            gamma: 0.99,
            buffer_size: 50_000,
            batch_size: 32,
            learning_starts: 1000,
            target_update: 1500,
            grad_clip: 10.0,
            huber_delta: 1.0,
            eps_start: 1.0,
            eps_end: 0.02,
            eps_fraction: 0.1,
            total_steps: 500_000,
        }
    }
}

/// Buffers reused by every update so training allocates nothing per step.
#[derive(Default)]
struct Scratch {
    idx: Vec<usize>,
    inputs: Vec<f32>,
    next_inputs: Vec<f32>,
    next_online: Vec<f32>,
    d_out: Vec<f32>,
    grad: Vec<f32>,
    ws: Workspace,
    ws_next: Workspace,
}

pub struct Dqn {
    pub cfg: DqnConfig,
    pub q: Mlp,
    pub target: Mlp,
    pub adam: Adam,
    replay: Ring<Transition>,
    rng: SimRng,
    /// Environment steps observed.
    pub env_steps: u64,
    /// Minibatch updates made.
    pub updates: u64,
    scratch: Scratch,
    single: Workspace,
}

impl Dqn {
    pub fn new(input_dim: usize, n_actions: usize, cfg: DqnConfig, seed: u64) -> Self {
        let mut rng = SimRng::new(seed);
        let mut sizes = vec![input_dim];
        sizes.extend(&cfg.hidden);
        sizes.push(n_actions);
        let q = Mlp::new(&sizes, || rng.unit());
        let adam = Adam::new(q.params().len(), cfg.lr);
        Dqn {
            target: q.clone(),
            replay: Ring::new(cfg.buffer_size),
            q,
            adam,
            rng,
            env_steps: 0,
            updates: 0,
            cfg,
            scratch: Scratch::default(),
            single: Workspace::default(),
        }
    }

    pub fn input_dim(&self) -> usize {
        self.q.input_size()
    }

    pub fn n_actions(&self) -> usize {
        self.q.output_size()
    }

    pub fn replay_len(&self) -> usize {
        self.replay.len()
    }

    /// Q values of one input.
    pub fn q_values(&mut self, input: &[f32]) -> Vec<f32> {
        self.q.forward(input, 1, &mut self.single).to_vec()
    }

    /// The exploration rate at the current step.
    pub fn epsilon(&self) -> f32 {
        let horizon = (self.cfg.eps_fraction * self.cfg.total_steps as f32).max(1.0);
        let frac = (self.env_steps as f32 / horizon).min(1.0);
        self.cfg.eps_start + frac * (self.cfg.eps_end - self.cfg.eps_start)
    }

    /// Epsilon-greedy action (used when alpha = 0, where control sharing does not explore).
    pub fn act_epsilon_greedy(&mut self, input: &[f32]) -> usize {
        if self.rng.unit() < self.epsilon() {
            self.rng.int_inclusive(0, self.n_actions() as i64 - 1) as usize
        } else {
            argmax(&self.q_values(input))
        }
    }

    pub fn observe(&mut self, t: Transition) {
        debug_assert_eq!(t.input.len(), self.input_dim());
        self.replay.push(t);
        self.env_steps += 1;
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
        let b = self.cfg.batch_size;
        let n_act = self.n_actions();
        let s = &mut self.scratch;
        sample_indices(self.replay.len(), b, &mut self.rng, &mut s.idx);
        s.inputs.clear();
        s.next_inputs.clear();
        for &i in &s.idx {
            let t = self.replay.get(i);
            s.inputs.extend_from_slice(&t.input);
            s.next_inputs.extend_from_slice(&t.next_input);
        }
        // Double Q-learning: the online network picks the next action, the target values it.
        s.next_online.clear();
        s.next_online
            .extend_from_slice(self.q.forward(&s.next_inputs, b, &mut s.ws_next));
        let next_target = self.target.forward(&s.next_inputs, b, &mut s.ws_next);
        let q = self.q.forward(&s.inputs, b, &mut s.ws);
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
            let err = q[r * n_act + t.action as usize] - y;
            let (l, g) = if err.abs() <= delta {
                (0.5 * err * err, err)
            } else {
                (delta * (err.abs() - 0.5 * delta), delta * err.signum())
            };
            loss += l;
            s.d_out[r * n_act + t.action as usize] = g / b as f32;
        }
        s.grad.clear();
        s.grad.resize(self.q.params().len(), 0.0);
        self.q.backward(&s.d_out, &mut s.ws, &mut s.grad);
        clip_grad_norm(&mut s.grad, self.cfg.grad_clip);
        self.adam.step(self.q.params_mut(), &s.grad);
        self.updates += 1;
        if self.updates.is_multiple_of(self.cfg.target_update.max(1)) {
            self.target.params_mut().copy_from_slice(self.q.params());
        }
        loss / b as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn learns_the_values_of_a_two_state_chain() {
        let mut dqn = Dqn::new(2, 2, small_cfg(), 1);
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
}
