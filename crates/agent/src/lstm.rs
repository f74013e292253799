//! A one-layer LSTM with a linear read-out at every step, trained by backpropagation through
//! time on whole sequences: the supervised goal predictor of the paper's section 4.
//!
//! Contract: the parameters live in one vector in PyTorch's layout, tensor after tensor:
//! `weight_ih_l0` `[4H, I]`, `weight_hh_l0` `[4H, H]`, `bias_ih_l0` `[4H]`, `bias_hh_l0`
//! `[4H]` (gates in PyTorch's order: input, forget, cell, output), then the head's `weight`
//! `[O, H]` and `bias` `[O]` as `nn.Linear` has them, so a file maps onto `nn.LSTM` +
//! `nn.Linear` without reordering. The sigmoid and tanh come from `libm`, so a sequence's
//! outputs and gradients are the same bit for bit natively and on wasm32.

/// The six tensors, in storage order, with their shapes for input `i`, hidden `h`, output
/// `o`.
pub fn tensor_shapes(i: usize, h: usize, o: usize) -> [(&'static str, Vec<usize>); 6] {
    [
        ("lstm.weight_ih_l0", vec![4 * h, i]),
        ("lstm.weight_hh_l0", vec![4 * h, h]),
        ("lstm.bias_ih_l0", vec![4 * h]),
        ("lstm.bias_hh_l0", vec![4 * h]),
        ("head.weight", vec![o, h]),
        ("head.bias", vec![o]),
    ]
}

#[derive(Clone, Debug, PartialEq)]
pub struct Lstm {
    input: usize,
    hidden: usize,
    output: usize,
    params: Vec<f32>,
}

/// The recurrent state between steps.
#[derive(Clone, Debug, PartialEq)]
pub struct LstmState {
    pub h: Vec<f32>,
    pub c: Vec<f32>,
}

fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + libm::expf(-x))
}

/// Offsets of the six tensors in `params`.
struct Layout {
    w_ih: usize,
    w_hh: usize,
    b_ih: usize,
    b_hh: usize,
    w_out: usize,
    b_out: usize,
    len: usize,
}

fn layout(i: usize, h: usize, o: usize) -> Layout {
    let w_ih = 0;
    let w_hh = w_ih + 4 * h * i;
    let b_ih = w_hh + 4 * h * h;
    let b_hh = b_ih + 4 * h;
    let w_out = b_hh + 4 * h;
    let b_out = w_out + o * h;
    Layout {
        w_ih,
        w_hh,
        b_ih,
        b_hh,
        w_out,
        b_out,
        len: b_out + o,
    }
}

/// What a forward pass over a sequence keeps for the backward pass.
#[derive(Default)]
struct Tape {
    /// Per step: gates i, f, g, o (4H), cell c (H), tanh(c) (H), hidden h (H).
    gates: Vec<f32>,
    cells: Vec<f32>,
    tanh_c: Vec<f32>,
    hiddens: Vec<f32>,
    outputs: Vec<f32>,
}

impl Lstm {
    /// Sizes and PyTorch's initialisation (every tensor uniform in +-1/sqrt(hidden)) from
    /// `next_unit`, a source of uniform numbers in [0, 1).
    pub fn new(
        input: usize,
        hidden: usize,
        output: usize,
        mut next_unit: impl FnMut() -> f32,
    ) -> Self {
        assert!(input > 0 && hidden > 0 && output > 0, "an LSTM needs sizes");
        let bound = 1.0 / (hidden as f32).sqrt();
        let n = layout(input, hidden, output).len;
        let params = (0..n).map(|_| (2.0 * next_unit() - 1.0) * bound).collect();
        Lstm {
            input,
            hidden,
            output,
            params,
        }
    }

    /// From sizes and parameters in the layout above; `None` if the count is wrong.
    pub fn from_params(
        input: usize,
        hidden: usize,
        output: usize,
        params: Vec<f32>,
    ) -> Option<Self> {
        (input > 0 && hidden > 0 && output > 0 && params.len() == layout(input, hidden, output).len)
            .then_some(Lstm {
                input,
                hidden,
                output,
                params,
            })
    }

    pub fn sizes(&self) -> (usize, usize, usize) {
        (self.input, self.hidden, self.output)
    }

    pub fn params(&self) -> &[f32] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Where the cell's four tensors start in `params`: `weight_ih`, `weight_hh`, `bias_ih`,
    /// `bias_hh` (PyTorch's order; see the module contract).
    pub fn cell_offsets(&self) -> [usize; 4] {
        let l = layout(self.input, self.hidden, self.output);
        [l.w_ih, l.w_hh, l.b_ih, l.b_hh]
    }

    pub fn zero_state(&self) -> LstmState {
        LstmState {
            h: vec![0.0; self.hidden],
            c: vec![0.0; self.hidden],
        }
    }

    /// The read-out of a hidden state.
    pub fn read_out(&self, h: &[f32], out: &mut Vec<f32>) {
        let l = layout(self.input, self.hidden, self.output);
        out.clear();
        for k in 0..self.output {
            let row = &self.params[l.w_out + k * self.hidden..l.w_out + (k + 1) * self.hidden];
            let mut y = self.params[l.b_out + k];
            for (w, x) in row.iter().zip(h) {
                y += w * x;
            }
            out.push(y);
        }
    }

    /// One step: updates `state` from input `x`; the gates go to `gates` (4H).
    fn cell(&self, x: &[f32], state: &mut LstmState, gates: &mut [f32], tanh_c: &mut [f32]) {
        let (i_n, h_n) = (self.input, self.hidden);
        let l = layout(i_n, h_n, self.output);
        let p = &self.params;
        for r in 0..4 * h_n {
            let mut z = p[l.b_ih + r] + p[l.b_hh + r];
            let wi = &p[l.w_ih + r * i_n..l.w_ih + (r + 1) * i_n];
            for (w, v) in wi.iter().zip(x) {
                z += w * v;
            }
            let wh = &p[l.w_hh + r * h_n..l.w_hh + (r + 1) * h_n];
            for (w, v) in wh.iter().zip(&state.h) {
                z += w * v;
            }
            gates[r] = if (2 * h_n..3 * h_n).contains(&r) {
                libm::tanhf(z)
            } else {
                sigmoid(z)
            };
        }
        for k in 0..h_n {
            let (ig, fg, gg, og) = (
                gates[k],
                gates[h_n + k],
                gates[2 * h_n + k],
                gates[3 * h_n + k],
            );
            state.c[k] = fg * state.c[k] + ig * gg;
            tanh_c[k] = libm::tanhf(state.c[k]);
            state.h[k] = og * tanh_c[k];
        }
    }

    /// One step of a running sequence: `state` advances, the step's output goes to `out`.
    pub fn step(&self, x: &[f32], state: &mut LstmState, out: &mut Vec<f32>) {
        debug_assert_eq!(x.len(), self.input);
        let mut gates = vec![0.0; 4 * self.hidden];
        let mut tanh_c = vec![0.0; self.hidden];
        self.cell(x, state, &mut gates, &mut tanh_c);
        self.read_out(&state.h, out);
    }

    fn forward(&self, xs: &[f32], tape: &mut Tape) {
        let (i_n, h_n, o_n) = (self.input, self.hidden, self.output);
        let t_n = xs.len() / i_n;
        tape.gates.resize(t_n * 4 * h_n, 0.0);
        tape.cells.resize(t_n * h_n, 0.0);
        tape.tanh_c.resize(t_n * h_n, 0.0);
        tape.hiddens.resize(t_n * h_n, 0.0);
        tape.outputs.clear();
        let mut state = self.zero_state();
        let mut y = Vec::with_capacity(o_n);
        for t in 0..t_n {
            let x = &xs[t * i_n..(t + 1) * i_n];
            let (g, tc) = (
                &mut tape.gates[t * 4 * h_n..(t + 1) * 4 * h_n],
                &mut tape.tanh_c[t * h_n..(t + 1) * h_n],
            );
            self.cell(x, &mut state, g, tc);
            tape.cells[t * h_n..(t + 1) * h_n].copy_from_slice(&state.c);
            tape.hiddens[t * h_n..(t + 1) * h_n].copy_from_slice(&state.h);
            self.read_out(&state.h, &mut y);
            tape.outputs.extend_from_slice(&y);
        }
    }

    /// Outputs at every step of a sequence (`xs` is `T x input`, row by row).
    pub fn outputs(&self, xs: &[f32]) -> Vec<f32> {
        let mut tape = Tape::default();
        self.forward(xs, &mut tape);
        tape.outputs
    }

    /// Mean squared error of the outputs against `targets` (`T x output`) over every step
    /// and value, and its gradient, added to `grad` (the parameters' layout).
    pub fn loss_and_grad(&self, xs: &[f32], targets: &[f32], grad: &mut [f32]) -> f32 {
        let (i_n, h_n, o_n) = (self.input, self.hidden, self.output);
        assert_eq!(xs.len() % i_n, 0, "a whole number of steps");
        let t_n = xs.len() / i_n;
        assert_eq!(targets.len(), t_n * o_n, "one target per step");
        assert_eq!(grad.len(), self.params.len());
        if t_n == 0 {
            return 0.0;
        }
        let l = layout(i_n, h_n, o_n);
        let p = &self.params;
        let mut tape = Tape::default();
        self.forward(xs, &mut tape);
        let n = (t_n * o_n) as f32;
        let mut loss = 0.0f32;
        let (mut dh_next, mut dc_next) = (vec![0.0f32; h_n], vec![0.0f32; h_n]);
        let mut dz = vec![0.0f32; 4 * h_n];
        let mut dh = vec![0.0f32; h_n];
        for t in (0..t_n).rev() {
            let h_t = &tape.hiddens[t * h_n..(t + 1) * h_n];
            // Read-out.
            dh.copy_from_slice(&dh_next);
            for k in 0..o_n {
                let e = tape.outputs[t * o_n + k] - targets[t * o_n + k];
                loss += e * e;
                let dy = 2.0 * e / n;
                grad[l.b_out + k] += dy;
                for j in 0..h_n {
                    grad[l.w_out + k * h_n + j] += dy * h_t[j];
                    dh[j] += dy * p[l.w_out + k * h_n + j];
                }
            }
            // The cell.
            let g = &tape.gates[t * 4 * h_n..(t + 1) * 4 * h_n];
            let tc = &tape.tanh_c[t * h_n..(t + 1) * h_n];
            for k in 0..h_n {
                let (ig, fg, gg, og) = (g[k], g[h_n + k], g[2 * h_n + k], g[3 * h_n + k]);
                let c_prev = if t > 0 {
                    tape.cells[(t - 1) * h_n + k]
                } else {
                    0.0
                };
                let d_o = dh[k] * tc[k];
                let dc = dh[k] * og * (1.0 - tc[k] * tc[k]) + dc_next[k];
                dz[k] = dc * gg * ig * (1.0 - ig);
                dz[h_n + k] = dc * c_prev * fg * (1.0 - fg);
                dz[2 * h_n + k] = dc * ig * (1.0 - gg * gg);
                dz[3 * h_n + k] = d_o * og * (1.0 - og);
                dc_next[k] = dc * fg;
            }
            let x = &xs[t * i_n..(t + 1) * i_n];
            dh_next.iter_mut().for_each(|v| *v = 0.0);
            for r in 0..4 * h_n {
                let d = dz[r];
                grad[l.b_ih + r] += d;
                grad[l.b_hh + r] += d;
                for (j, &v) in x.iter().enumerate() {
                    grad[l.w_ih + r * i_n + j] += d * v;
                }
                if t > 0 {
                    let h_prev = &tape.hiddens[(t - 1) * h_n..t * h_n];
                    for j in 0..h_n {
                        grad[l.w_hh + r * h_n + j] += d * h_prev[j];
                        dh_next[j] += d * p[l.w_hh + r * h_n + j];
                    }
                }
            }
        }
        loss / n
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::rng::SimRng;

    fn net(seed: u64) -> Lstm {
        let mut rng = SimRng::new(seed);
        Lstm::new(3, 4, 2, || rng.unit())
    }

    fn sequence(seed: u64, t: usize) -> (Vec<f32>, Vec<f32>) {
        let mut rng = SimRng::new(seed);
        let xs = (0..t * 3).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let ys = (0..t * 2).map(|_| rng.uniform(-1.0, 1.0)).collect();
        (xs, ys)
    }

    /// Backpropagation through time against central finite differences of the loss, for
    /// every parameter, over a 7-step sequence (so gradients flow back through the cell and
    /// the hidden state). In f64 the two would agree to many digits; in f32 a step of 1e-2
    /// and a tolerance of 2% of the gradient's scale (plus 2e-4) is what the rounding allows.
    #[test]
    fn gradients_match_finite_differences_through_time() {
        let mut lstm = net(1);
        let (xs, ys) = sequence(2, 7);
        let mut grad = vec![0.0; lstm.params().len()];
        lstm.loss_and_grad(&xs, &ys, &mut grad);
        let scale = grad.iter().fold(0.0f32, |m, g| m.max(g.abs()));
        let eps = 1e-2;
        let mut scratch = vec![0.0; grad.len()];
        for (i, &g) in grad.iter().enumerate() {
            let p0 = lstm.params()[i];
            lstm.params_mut()[i] = p0 + eps;
            let up = lstm.loss_and_grad(&xs, &ys, &mut scratch);
            lstm.params_mut()[i] = p0 - eps;
            let down = lstm.loss_and_grad(&xs, &ys, &mut scratch);
            lstm.params_mut()[i] = p0;
            let numeric = (up - down) / (2.0 * eps);
            assert!(
                (numeric - g).abs() <= 0.02 * scale + 2e-4,
                "parameter {i}: backprop {g} against finite differences {numeric}"
            );
        }
    }

    #[test]
    fn stepping_one_at_a_time_gives_the_sequence_outputs() {
        let lstm = net(3);
        let (xs, _) = sequence(4, 5);
        let all = lstm.outputs(&xs);
        let mut state = lstm.zero_state();
        let mut y = Vec::new();
        for t in 0..5 {
            lstm.step(&xs[t * 3..(t + 1) * 3], &mut state, &mut y);
            assert_eq!(&y[..], &all[t * 2..(t + 1) * 2]);
        }
    }

    #[test]
    fn training_on_a_sequence_lowers_its_loss() {
        let mut lstm = net(5);
        let (xs, ys) = sequence(6, 20);
        let mut adam = crate::adam::Adam::new(lstm.params().len(), 1e-2);
        let mut grad = vec![0.0; lstm.params().len()];
        let first = lstm.loss_and_grad(&xs, &ys, &mut grad);
        for _ in 0..200 {
            grad.iter_mut().for_each(|g| *g = 0.0);
            lstm.loss_and_grad(&xs, &ys, &mut grad);
            adam.step(lstm.params_mut(), &grad);
        }
        let last = lstm.loss_and_grad(&xs, &ys, &mut grad);
        assert!(last < 0.5 * first, "{first} -> {last}");
        assert!(Lstm::from_params(3, 4, 2, vec![0.0; 3]).is_none());
    }
}
