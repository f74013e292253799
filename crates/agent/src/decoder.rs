//! Goal decoders: what the copilot sees in place of the pilot's raw action when more is known
//! about the pilot than its actions (the paper's section 4).
//!
//! Contract: a decoder is reset at the start of every episode, then shown each tick's
//! observation and pilot action once, before the copilot decides; [`GoalDecoder::estimate`]
//! is then its guess at the goal (`dim` values, the scene's goal layout), which the copilot's
//! input carries instead of a one-hot. A decoder never sees the true goal. Deterministic:
//! no randomness, and the transcendental functions come from `libm`, so a posterior is the
//! same bit for bit natively and in the browser.

use super::lstm::{Lstm, LstmState};
use super::mlp::{Mlp, Workspace};

/// The copilot's source of a goal estimate (see the module contract).
pub trait GoalDecoder: Send {
    /// Forgets the episode: back to the prior.
    fn reset(&mut self);
    /// Takes in one tick: the observation the pilot acted on and the pilot's action.
    fn observe(&mut self, obs: &[f32], pilot_action: usize);
    /// The current estimate of the goal.
    fn estimate(&self) -> &[f32];
    /// The belief over candidate goals, when the decoder keeps one (for display).
    fn belief(&self) -> Option<(&[Vec<f32>], Vec<f64>)> {
        None
    }
    /// The name saved with results and weight records.
    fn name(&self) -> &'static str;
}

/// Bayesian goal inference with a known pilot model (maximum-entropy IRL): the pilot picks
/// action `a` in state `s` with goal `g` with probability proportional to
/// `exp(beta * Q(s, a; g))`, `Q` being a goal-conditioned network (the optimal pilot's); the
/// posterior over a finite set of candidate goals starts uniform and is updated every tick;
/// the estimate is the most probable candidate (the first of equals).
#[derive(Clone, Debug)]
pub struct BayesGoalDecoder {
    model: Mlp,
    ws: Workspace,
    obs_dim: usize,
    candidates: Vec<Vec<f32>>,
    beta: f32,
    /// Log posterior, up to a constant (its largest entry is kept at 0).
    log_post: Vec<f64>,
    map: usize,
    batch: Vec<f32>,
}

impl BayesGoalDecoder {
    /// `model` takes `[observation; goal]` (`obs_dim + goal dim` inputs) and returns one Q
    /// value per action; `candidates` are goals of that dim. `None` if the sizes disagree or
    /// there is no candidate.
    pub fn new(model: Mlp, obs_dim: usize, candidates: Vec<Vec<f32>>, beta: f32) -> Option<Self> {
        let dim = candidates.first()?.len();
        if dim == 0
            || candidates.iter().any(|c| c.len() != dim)
            || model.input_size() != obs_dim + dim
            || !beta.is_finite()
            || beta < 0.0
        {
            return None;
        }
        let n = candidates.len();
        Some(BayesGoalDecoder {
            model,
            ws: Workspace::default(),
            obs_dim,
            candidates,
            beta,
            log_post: vec![0.0; n],
            map: 0,
            batch: Vec::new(),
        })
    }

    pub fn beta(&self) -> f32 {
        self.beta
    }

    pub fn candidates(&self) -> &[Vec<f32>] {
        &self.candidates
    }

    /// The normalised posterior over the candidates.
    pub fn posterior(&self) -> Vec<f64> {
        let z: f64 = self.log_post.iter().map(|&l| libm::exp(l)).sum();
        self.log_post.iter().map(|&l| libm::exp(l) / z).collect()
    }
}

impl GoalDecoder for BayesGoalDecoder {
    fn reset(&mut self) {
        self.log_post.iter_mut().for_each(|l| *l = 0.0);
        self.map = 0;
    }

    fn observe(&mut self, obs: &[f32], pilot_action: usize) {
        debug_assert_eq!(obs.len(), self.obs_dim);
        let n = self.candidates.len();
        self.batch.clear();
        for c in &self.candidates {
            self.batch.extend_from_slice(obs);
            self.batch.extend_from_slice(c);
        }
        let q = self.model.forward(&self.batch, n, &mut self.ws);
        let actions = self.model.output_size();
        if pilot_action >= actions {
            return;
        }
        for (g, row) in q.chunks_exact(actions).enumerate() {
            // log softmax of beta * Q at the pilot's action, shifted by the row's largest
            // value so exp never overflows whatever beta is.
            let scaled = |v: f32| f64::from(self.beta) * f64::from(v);
            let top = row
                .iter()
                .copied()
                .map(scaled)
                .fold(f64::NEG_INFINITY, f64::max);
            let z: f64 = row.iter().map(|&v| libm::exp(scaled(v) - top)).sum();
            self.log_post[g] += scaled(row[pilot_action]) - top - libm::log(z);
        }
        let best = self
            .log_post
            .iter()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        if best.is_finite() {
            self.log_post.iter_mut().for_each(|l| *l -= best);
        } else {
            // Every candidate ruled out (cannot happen with finite Q): start again.
            self.log_post.iter_mut().for_each(|l| *l = 0.0);
        }
        let mut map = 0;
        for (g, &l) in self.log_post.iter().enumerate() {
            if l > self.log_post[map] {
                map = g;
            }
        }
        self.map = map;
    }

    fn estimate(&self) -> &[f32] {
        &self.candidates[self.map]
    }

    fn belief(&self) -> Option<(&[Vec<f32>], Vec<f64>)> {
        Some((&self.candidates, self.posterior()))
    }

    fn name(&self) -> &'static str {
        "bayes"
    }
}

/// Supervised goal prediction with a known goal space: an LSTM over the sequence of
/// (observation, one-hot of the pilot's action) whose read-out at every step is its estimate
/// of the goal, trained beforehand on pilot rollouts (`sa train-goal-decoder`).
#[derive(Clone, Debug)]
pub struct LstmGoalDecoder {
    net: Lstm,
    obs_dim: usize,
    n_actions: usize,
    state: LstmState,
    x: Vec<f32>,
    estimate: Vec<f32>,
}

impl LstmGoalDecoder {
    /// `None` unless the network's input is `obs_dim + n_actions` wide.
    pub fn new(net: Lstm, obs_dim: usize, n_actions: usize) -> Option<Self> {
        let (input, _, _) = net.sizes();
        if input != obs_dim + n_actions {
            return None;
        }
        let state = net.zero_state();
        let mut estimate = Vec::new();
        net.read_out(&state.h, &mut estimate);
        Some(LstmGoalDecoder {
            net,
            obs_dim,
            n_actions,
            state,
            x: Vec::with_capacity(input),
            estimate,
        })
    }

    /// The network's input at one step: the observation and the action's one-hot.
    pub fn features(obs: &[f32], action: usize, n_actions: usize, out: &mut Vec<f32>) {
        out.clear();
        out.extend_from_slice(obs);
        out.extend((0..n_actions).map(|a| if a == action { 1.0 } else { 0.0 }));
    }

    pub fn network(&self) -> &Lstm {
        &self.net
    }
}

impl GoalDecoder for LstmGoalDecoder {
    fn reset(&mut self) {
        self.state = self.net.zero_state();
        self.net.read_out(&self.state.h, &mut self.estimate);
    }

    fn observe(&mut self, obs: &[f32], pilot_action: usize) {
        debug_assert_eq!(obs.len(), self.obs_dim);
        Self::features(obs, pilot_action, self.n_actions, &mut self.x);
        self.net.step(&self.x, &mut self.state, &mut self.estimate);
    }

    fn estimate(&self) -> &[f32] {
        &self.estimate
    }

    fn name(&self) -> &'static str {
        "lstm"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A linear model on `[obs; goal]` whose action `a` scores `w_a * goal`, with
    /// w = (-1, 0, 1, 2): goal 1 prefers action 3, goal -1 action 0, goal 0 none.
    fn model() -> Mlp {
        let sizes = [2, 4];
        let mut params = vec![0.0; 2 * 4 + 4];
        // Row-major by input: params[i * 4 + j] is input i -> output j.
        for (j, w) in [-1.0f32, 0.0, 1.0, 2.0].iter().enumerate() {
            params[4 + j] = *w;
        }
        Mlp::from_params(&sizes, params).unwrap()
    }

    fn decoder(beta: f32) -> BayesGoalDecoder {
        BayesGoalDecoder::new(model(), 1, vec![vec![-1.0], vec![0.0], vec![1.0]], beta).unwrap()
    }

    #[test]
    fn the_posterior_moves_to_the_goal_the_actions_prefer() {
        let mut d = decoder(1.0);
        let p0 = d.posterior();
        assert!(p0.iter().all(|p| (p - 1.0 / 3.0).abs() < 1e-12), "{p0:?}");
        for _ in 0..5 {
            d.observe(&[0.3], 3);
        }
        assert_eq!(d.estimate(), &[1.0]);
        let p = d.posterior();
        assert!(p[2] > 0.99 && p[0] < p[1], "{p:?}");
        // Evidence the other way brings it back.
        for _ in 0..20 {
            d.observe(&[0.3], 0);
        }
        assert_eq!(d.estimate(), &[-1.0]);
        d.reset();
        assert_eq!(d.estimate(), &[-1.0]);
        assert!(d.posterior().iter().all(|p| (p - 1.0 / 3.0).abs() < 1e-12));
    }

    #[test]
    fn a_larger_beta_is_more_certain_from_the_same_evidence() {
        let (mut a, mut b) = (decoder(0.5), decoder(5.0));
        a.observe(&[0.0], 3);
        b.observe(&[0.0], 3);
        assert!(b.posterior()[2] > a.posterior()[2]);
        // beta 0 ignores the pilot entirely.
        let mut z = decoder(0.0);
        z.observe(&[0.0], 3);
        assert!(z.posterior().iter().all(|p| (p - 1.0 / 3.0).abs() < 1e-12));
    }

    #[test]
    fn a_huge_beta_stays_finite() {
        let mut d = decoder(1e6);
        for a in [3, 3, 0, 1, 2] {
            d.observe(&[5.0], a);
            assert!(d.posterior().iter().all(|p| p.is_finite()));
        }
    }

    #[test]
    fn the_lstm_decoder_steps_its_network_and_forgets_on_reset() {
        let mut rng = sa_sim::rng::SimRng::new(2);
        let net = Lstm::new(3, 5, 1, || rng.unit());
        let mut d = LstmGoalDecoder::new(net.clone(), 1, 2).unwrap();
        let prior = d.estimate().to_vec();
        let obs = [[0.5f32], [-0.2], [0.9]];
        let actions = [1, 0, 1];
        let mut xs = Vec::new();
        let mut x = Vec::new();
        for (o, &a) in obs.iter().zip(&actions) {
            d.observe(o, a);
            LstmGoalDecoder::features(o, a, 2, &mut x);
            xs.extend_from_slice(&x);
        }
        assert_eq!(d.estimate(), &net.outputs(&xs)[2..3]);
        d.reset();
        assert_eq!(d.estimate(), &prior[..]);
        assert!(LstmGoalDecoder::new(net, 2, 2).is_none());
    }

    #[test]
    fn mismatched_sizes_are_refused() {
        assert!(BayesGoalDecoder::new(model(), 2, vec![vec![0.0]], 1.0).is_none());
        assert!(BayesGoalDecoder::new(model(), 1, vec![], 1.0).is_none());
        assert!(BayesGoalDecoder::new(model(), 1, vec![vec![0.0, 1.0]], 1.0).is_none());
        assert!(BayesGoalDecoder::new(model(), 1, vec![vec![0.0]], f32::NAN).is_none());
    }
}
