//! The recurrent copilot's encoder: an LSTM over a window of past inputs, whose final hidden
//! state joins the current input at the Q network's first layer.
//!
//! Contract: a recurrent learner's input is `[current; window]`, where the window is
//! `window` inputs of the current input's size (see [`super::history::History`]); the Q
//! network (the head) sees `[current; h]`, `h` the LSTM's hidden state after reading the
//! window from the zero state. Because the window is a fixed function of the episode, the
//! same input gives the same `h` when acting and when replayed: no stored recurrent state
//! goes stale and no burn-in is needed, at the price of a memory `window * stride` ticks
//! long. The encoder has its own target copy and optimiser state; the learner clips the
//! head's and the encoder's gradients together.

use super::adam::Adam;
use super::kernels::{affine, input_grad, outer_accumulate};
use super::lstm::Lstm;

/// How a recurrent copilot reads its past (`DqnConfig::recurrent`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Recurrence {
    /// LSTM units.
    pub hidden: usize,
    /// Past inputs the encoder reads, the current one included.
    pub window: usize,
    /// Ticks between two of them.
    pub stride: usize,
}

impl Recurrence {
    /// The learner's input size for a per-tick input of `chunk` values.
    pub fn input_dim(&self, chunk: usize) -> usize {
        chunk * (1 + self.window)
    }
}

/// Which copy of the encoder.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Net {
    Online,
    Target,
}

pub struct Encoder {
    pub chunk: usize,
    pub window: usize,
    pub online: Lstm,
    pub target: Lstm,
    pub adam: Adam,
    /// The online pass over a minibatch's current inputs, kept for [`Encoder::backward`].
    kept: BatchTape,
    /// Any other pass.
    scratch: BatchTape,
    work: Work,
}

/// What a batched pass keeps, step after step: each row's `[x_t; h_(t-1)]`, its gates, cell
/// and `tanh` of the cell, and its hidden state.
#[derive(Default)]
struct BatchTape {
    batch: usize,
    xh: Vec<f32>,
    gates: Vec<f32>,
    cells: Vec<f32>,
    tanh_c: Vec<f32>,
    hiddens: Vec<f32>,
}

/// Buffers of the batched passes, reused.
#[derive(Default)]
struct Work {
    /// The cell's weights as one `[x; h] -> 4H` matrix, row-major by input (the kernels'
    /// layout), and the two biases summed.
    w_by_input: Vec<f32>,
    bias: Vec<f32>,
    ones: Vec<f32>,
    g_w: Vec<f32>,
    g_b: Vec<f32>,
    dz: Vec<f32>,
    dh: Vec<f32>,
    dc: Vec<f32>,
}

impl Encoder {
    pub fn new(chunk: usize, r: Recurrence, lr: f32, next_unit: impl FnMut() -> f32) -> Self {
        // The read-out of `Lstm` is unused (one output, never trained).
        let online = Lstm::new(chunk, r.hidden, 1, next_unit);
        Encoder {
            chunk,
            window: r.window,
            target: online.clone(),
            adam: Adam::new(online.params().len(), lr),
            online,
            kept: BatchTape::default(),
            scratch: BatchTape::default(),
            work: Work::default(),
        }
    }

    pub fn hidden(&self) -> usize {
        self.online.sizes().1
    }

    /// The learner's input size.
    pub fn input_dim(&self) -> usize {
        self.chunk * (1 + self.window)
    }

    /// The head's input size.
    pub fn head_dim(&self) -> usize {
        self.chunk + self.hidden()
    }

    /// The head's inputs for `batch` learner inputs (row after row), written to `out`: each
    /// row's current input, then the chosen encoder's reading of its window. A row's values
    /// do not depend on the other rows (the kernels sum every output in one order whatever
    /// the batch), so acting on one input (`batch` 1) and replaying it in a minibatch give the
    /// same bits. With `keep`, the online pass is kept for [`Encoder::backward`].
    pub fn head_inputs(
        &mut self,
        net: Net,
        inputs: &[f32],
        batch: usize,
        keep: bool,
        out: &mut Vec<f32>,
    ) {
        let (d, h) = (self.input_dim(), self.hidden());
        assert_eq!(inputs.len(), batch * d, "a minibatch of recurrent inputs");
        let lstm = match net {
            Net::Online => &self.online,
            Net::Target => &self.target,
        };
        let tape = if keep {
            assert_eq!(net, Net::Online, "only the online pass is differentiated");
            &mut self.kept
        } else {
            &mut self.scratch
        };
        run_batch(
            lstm,
            inputs,
            batch,
            self.chunk,
            self.window,
            &mut self.work,
            tape,
        );
        let last = &tape.hiddens[(self.window - 1) * batch * h..self.window * batch * h];
        out.clear();
        for r in 0..batch {
            out.extend_from_slice(&inputs[r * d..r * d + self.chunk]);
            out.extend_from_slice(&last[r * h..(r + 1) * h]);
        }
    }

    /// Backpropagation through time for the kept pass, given the loss's gradient with respect
    /// to each row's final hidden state (`batch x hidden`): adds the online cell's parameter
    /// gradients into `grad` (the online `Lstm`'s layout; its read-out's entries stay).
    pub fn backward(&mut self, d_h: &[f32], grad: &mut [f32]) {
        backward_batch(
            &self.online,
            self.chunk,
            self.window,
            &self.kept,
            d_h,
            &mut self.work,
            grad,
        );
    }
}

/// `e^x` for the gates: range reduction to `2^k e^r`, `|r| <= ln 2 / 2`, and a degree-6
/// Taylor polynomial (relative error about 1e-7). Plain f32 arithmetic without branches, so
/// it is the same on every platform and the compiler can vectorise the gate loops, which
/// with `libm`'s `expf` and `tanhf` took a third of a recurrent learner's time.
#[inline(always)]
fn exp(x: f32) -> f32 {
    const LOG2_E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    // Adding and taking away 1.5 * 2^23 rounds to the nearest integer (ties to even).
    const ROUND: f32 = 12_582_912.0;
    let x = x.clamp(-87.0, 88.0);
    let k = (x * LOG2_E + ROUND) - ROUND;
    let r = (x - k * LN2_HI) - k * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    p * f32::from_bits(((k as i32 + 127) as u32) << 23)
}

#[inline(always)]
fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + exp(-x))
}

#[inline(always)]
fn tanh(x: f32) -> f32 {
    1.0 - 2.0 / (exp(2.0 * x) + 1.0)
}

/// The batched forward pass over `batch` windows of `window` steps from the zero state.
fn run_batch(
    lstm: &Lstm,
    inputs: &[f32],
    batch: usize,
    chunk: usize,
    window: usize,
    work: &mut Work,
    tape: &mut BatchTape,
) {
    let h = lstm.sizes().1;
    let (g4, n_in, d) = (4 * h, chunk + h, chunk * (1 + window));
    let p = lstm.params();
    let [w_ih, w_hh, b_ih, b_hh] = lstm.cell_offsets();
    work.w_by_input.clear();
    work.w_by_input.resize(n_in * g4, 0.0);
    for g in 0..g4 {
        for i in 0..chunk {
            work.w_by_input[i * g4 + g] = p[w_ih + g * chunk + i];
        }
        for j in 0..h {
            work.w_by_input[(chunk + j) * g4 + g] = p[w_hh + g * h + j];
        }
    }
    work.bias.clear();
    work.bias.extend((0..g4).map(|g| p[b_ih + g] + p[b_hh + g]));
    tape.batch = batch;
    tape.xh.clear();
    tape.xh.resize(window * batch * n_in, 0.0);
    tape.gates.clear();
    tape.gates.resize(window * batch * g4, 0.0);
    tape.cells.clear();
    tape.cells.resize(window * batch * h, 0.0);
    tape.tanh_c.clear();
    tape.tanh_c.resize(window * batch * h, 0.0);
    tape.hiddens.clear();
    tape.hiddens.resize(window * batch * h, 0.0);
    for t in 0..window {
        for r in 0..batch {
            let row = (t * batch + r) * n_in;
            let x = &inputs[r * d + chunk * (1 + t)..r * d + chunk * (2 + t)];
            tape.xh[row..row + chunk].copy_from_slice(x);
            if t > 0 {
                let prev = ((t - 1) * batch + r) * h;
                tape.xh[row + chunk..row + n_in].copy_from_slice(&tape.hiddens[prev..prev + h]);
            }
        }
        let xh = &tape.xh[t * batch * n_in..(t + 1) * batch * n_in];
        let z = &mut tape.gates[t * batch * g4..(t + 1) * batch * g4];
        affine(xh, &work.w_by_input, &work.bias, batch, n_in, g4, z);
        for r in 0..batch {
            let gates = &mut z[r * g4..(r + 1) * g4];
            let (sig, rest) = gates.split_at_mut(2 * h);
            let (cell, out) = rest.split_at_mut(h);
            sig.iter_mut().for_each(|v| *v = sigmoid(*v));
            cell.iter_mut().for_each(|v| *v = tanh(*v));
            out.iter_mut().for_each(|v| *v = sigmoid(*v));
            let at = (t * batch + r) * h;
            for k in 0..h {
                let (ig, fg, gg) = (gates[k], gates[h + k], gates[2 * h + k]);
                let c_prev = if t > 0 {
                    tape.cells[at - batch * h + k]
                } else {
                    0.0
                };
                tape.cells[at + k] = fg * c_prev + ig * gg;
            }
            for k in 0..h {
                let tc = tanh(tape.cells[at + k]);
                tape.tanh_c[at + k] = tc;
                tape.hiddens[at + k] = gates[3 * h + k] * tc;
            }
        }
    }
}

/// Backpropagation through time for a batched pass, the gradient entering at the last step.
fn backward_batch(
    lstm: &Lstm,
    chunk: usize,
    window: usize,
    tape: &BatchTape,
    d_h: &[f32],
    work: &mut Work,
    grad: &mut [f32],
) {
    let h = lstm.sizes().1;
    let (g4, n_in, batch) = (4 * h, chunk + h, tape.batch);
    assert_eq!(d_h.len(), batch * h);
    assert_eq!(grad.len(), lstm.params().len());
    let p = lstm.params();
    let [w_ih, w_hh, b_ih, b_hh] = lstm.cell_offsets();
    // `input_grad` masks by its `x > 0` (a ReLU's); the hidden state has no ReLU.
    work.ones.clear();
    work.ones.resize(batch * h, 1.0);
    work.g_w.clear();
    work.g_w.resize(n_in * g4, 0.0);
    work.g_b.clear();
    work.g_b.resize(g4, 0.0);
    work.dz.clear();
    work.dz.resize(batch * g4, 0.0);
    work.dh.clear();
    work.dh.extend_from_slice(d_h);
    work.dc.clear();
    work.dc.resize(batch * h, 0.0);
    for t in (0..window).rev() {
        for r in 0..batch {
            let at = (t * batch + r) * h;
            let gates = &tape.gates[(t * batch + r) * g4..(t * batch + r + 1) * g4];
            let dz = &mut work.dz[r * g4..(r + 1) * g4];
            for k in 0..h {
                let (ig, fg, gg, og) = (gates[k], gates[h + k], gates[2 * h + k], gates[3 * h + k]);
                let tc = tape.tanh_c[at + k];
                let c_prev = if t > 0 {
                    tape.cells[at - batch * h + k]
                } else {
                    0.0
                };
                let dh = work.dh[r * h + k];
                let dc = dh * og * (1.0 - tc * tc) + work.dc[r * h + k];
                dz[k] = dc * gg * ig * (1.0 - ig);
                dz[h + k] = dc * c_prev * fg * (1.0 - fg);
                dz[2 * h + k] = dc * ig * (1.0 - gg * gg);
                dz[3 * h + k] = dh * tc * og * (1.0 - og);
                work.dc[r * h + k] = dc * fg;
            }
            for (gb, &d) in work.g_b.iter_mut().zip(dz.iter()) {
                *gb += d;
            }
        }
        let xh = &tape.xh[t * batch * n_in..(t + 1) * batch * n_in];
        outer_accumulate(xh, &work.dz, batch, n_in, g4, &mut work.g_w);
        if t > 0 {
            // dh_(t-1) = dz W_hh: `weight_hh` is already by gate, as `input_grad` wants it.
            input_grad(
                &work.dz,
                &work.ones,
                &p[w_hh..w_hh + g4 * h],
                batch,
                h,
                g4,
                &mut work.dh,
            );
        }
    }
    for g in 0..g4 {
        for i in 0..chunk {
            grad[w_ih + g * chunk + i] += work.g_w[i * g4 + g];
        }
        for j in 0..h {
            grad[w_hh + g * h + j] += work.g_w[(chunk + j) * g4 + g];
        }
        grad[b_ih + g] += work.g_b[g];
        grad[b_hh + g] += work.g_b[g];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::rng::SimRng;

    fn encoder(seed: u64) -> (Encoder, Vec<f32>) {
        let mut rng = SimRng::new(seed);
        let r = Recurrence {
            hidden: 5,
            window: 4,
            stride: 1,
        };
        let e = Encoder::new(3, r, 1e-3, || rng.unit());
        let inputs = (0..6 * e.input_dim())
            .map(|_| rng.uniform(-1.0, 1.0))
            .collect();
        (e, inputs)
    }

    #[test]
    fn the_gates_exponential_is_close_to_the_true_one() {
        let mut x = -90.0f32;
        while x < 90.0 {
            let (ours, true_) = (exp(x), libm::expf(x.clamp(-87.0, 88.0)));
            assert!(
                (ours - true_).abs() <= 3e-7 * true_,
                "exp({x}): {ours} against {true_}"
            );
            assert!((tanh(x) - libm::tanhf(x)).abs() <= 1e-6, "tanh({x})");
            assert!(
                (sigmoid(x) - 1.0 / (1.0 + libm::expf(-x))).abs() <= 1e-6,
                "sigmoid({x})"
            );
            x += 0.0137;
        }
    }

    /// Acting reads one window, training a minibatch of them: a row must give the same hidden
    /// state to the last bit either way, or a replayed state would not be the state the
    /// copilot acted in.
    #[test]
    fn a_minibatch_row_equals_the_same_input_alone_bit_for_bit() {
        let (mut e, inputs) = encoder(1);
        let d = e.input_dim();
        let mut batched = Vec::new();
        e.head_inputs(Net::Online, &inputs, 6, false, &mut batched);
        assert_eq!(batched.len(), 6 * e.head_dim());
        for r in 0..6 {
            let mut one = Vec::new();
            e.head_inputs(Net::Online, &inputs[r * d..(r + 1) * d], 1, false, &mut one);
            assert_eq!(one, batched[r * e.head_dim()..(r + 1) * e.head_dim()]);
        }
        assert_eq!(&batched[..3], &inputs[..3], "the current input comes first");
    }

    /// Backpropagation through time over the minibatch against central finite differences of
    /// a fixed linear function of every row's final hidden state, for every cell weight.
    #[test]
    fn the_batched_gradient_matches_finite_differences() {
        let (mut e, inputs) = encoder(2);
        let h = e.hidden();
        let mut rng = SimRng::new(3);
        let d_h: Vec<f32> = (0..6 * h).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let loss = |e: &mut Encoder| -> f64 {
            let mut out = Vec::new();
            e.head_inputs(Net::Online, &inputs, 6, false, &mut out);
            (0..6)
                .flat_map(|r| (0..h).map(move |k| (r, k)))
                .map(|(r, k)| f64::from(out[r * e.head_dim() + e.chunk + k] * d_h[r * h + k]))
                .sum()
        };
        let mut out = Vec::new();
        e.head_inputs(Net::Online, &inputs, 6, true, &mut out);
        let mut grad = vec![0.0; e.online.params().len()];
        e.backward(&d_h, &mut grad);
        let scale = grad.iter().fold(0.0f32, |m, g| m.max(g.abs()));
        assert!(scale > 0.0);
        let cell = grad.len() - (h + 1);
        assert!(
            grad[cell..].iter().all(|&g| g == 0.0),
            "the read-out is unused"
        );
        let eps = 1e-2;
        for (i, &g) in grad.iter().enumerate().take(cell) {
            let p0 = e.online.params()[i];
            e.online.params_mut()[i] = p0 + eps;
            let up = loss(&mut e);
            e.online.params_mut()[i] = p0 - eps;
            let down = loss(&mut e);
            e.online.params_mut()[i] = p0;
            let numeric = ((up - down) / (2.0 * f64::from(eps))) as f32;
            assert!(
                (numeric - g).abs() <= 0.01 * scale + 1e-4,
                "weight {i}: backprop {g} against finite differences {numeric}"
            );
        }
    }
}
