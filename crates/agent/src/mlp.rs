//! A small dense network in plain f32, the same on every platform.
//!
//! Contract: all weights and biases live in one contiguous `params` vector (layer by layer,
//! each layer's `in x out` weights row-major by input, then its `out` biases), so an optimizer
//! walks one slice and a file stores one tensor per layer without copying. Hidden layers use
//! ReLU, the last layer is linear. Forward and backward work on whole minibatches and reuse
//! the buffers of a [`Workspace`], so a training step allocates nothing.

use super::kernels::{affine, input_grad, outer_accumulate};

/// Layer sizes and parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    params: Vec<f32>,
}

/// Activations kept from the last forward pass, reused across calls.
#[derive(Clone, Debug, Default)]
pub struct Workspace {
    batch: usize,
    /// `acts[0]` is the input; `acts[l + 1]` the output of layer `l` (after ReLU if hidden).
    acts: Vec<Vec<f32>>,
    /// Gradient with respect to each layer's output, reused by `backward`.
    grads: Vec<Vec<f32>>,
    /// One layer's weights transposed (by output), so `backward` streams them along inputs.
    wt: Vec<f32>,
}

impl Mlp {
    /// A network with the given layer sizes (input first, output last), initialised like
    /// PyTorch's `nn.Linear` default (uniform in +-1/sqrt(fan_in)) from `next_unit`, a source
    /// of uniform numbers in [0, 1).
    pub fn new(sizes: &[usize], mut next_unit: impl FnMut() -> f32) -> Self {
        assert!(
            sizes.len() >= 2,
            "a network needs an input and an output size"
        );
        let n = param_count(sizes);
        let mut params = Vec::with_capacity(n);
        for w in sizes.windows(2) {
            let bound = 1.0 / (w[0] as f32).sqrt();
            for _ in 0..w[0] * w[1] + w[1] {
                params.push((2.0 * next_unit() - 1.0) * bound);
            }
        }
        Mlp {
            sizes: sizes.to_vec(),
            params,
        }
    }

    /// A network with the given sizes and parameters; `None` if the count does not match.
    pub fn from_params(sizes: &[usize], params: Vec<f32>) -> Option<Self> {
        (sizes.len() >= 2 && params.len() == param_count(sizes)).then(|| Mlp {
            sizes: sizes.to_vec(),
            params,
        })
    }

    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    pub fn params(&self) -> &[f32] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    pub fn input_size(&self) -> usize {
        self.sizes[0]
    }

    pub fn output_size(&self) -> usize {
        *self.sizes.last().unwrap()
    }

    /// Offsets of layer `l`'s weights and biases in `params`.
    pub fn layer_offsets(&self, l: usize) -> (usize, usize) {
        let mut off = 0;
        for w in self.sizes.windows(2).take(l) {
            off += w[0] * w[1] + w[1];
        }
        (off, off + self.sizes[l] * self.sizes[l + 1])
    }

    /// Forward pass over `batch` rows of `input` (row-major); returns the outputs, row-major.
    pub fn forward<'w>(&self, input: &[f32], batch: usize, ws: &'w mut Workspace) -> &'w [f32] {
        assert_eq!(input.len(), batch * self.sizes[0], "input shape");
        let layers = self.sizes.len() - 1;
        ws.batch = batch;
        ws.acts.resize_with(layers + 1, Vec::new);
        ws.acts[0].clear();
        ws.acts[0].extend_from_slice(input);
        for l in 0..layers {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w_off, b_off) = self.layer_offsets(l);
            let w = &self.params[w_off..b_off];
            let b = &self.params[b_off..b_off + n_out];
            let (prev, rest) = ws.acts.split_at_mut(l + 1);
            let x = &prev[l];
            let y = &mut rest[0];
            y.clear();
            y.resize(batch * n_out, 0.0);
            affine(x, w, b, batch, n_in, n_out, y);
            if l + 1 < layers {
                for v in y.iter_mut() {
                    *v = v.max(0.0);
                }
            }
        }
        &ws.acts[layers]
    }

    /// Backward pass for the last `forward` on `ws`: given the loss gradient with respect to
    /// the outputs, adds the parameter gradients into `grad` (same layout as `params`).
    pub fn backward(&self, d_out: &[f32], ws: &mut Workspace, grad: &mut [f32]) {
        let layers = self.sizes.len() - 1;
        let batch = ws.batch;
        assert_eq!(
            d_out.len(),
            batch * self.output_size(),
            "output gradient shape"
        );
        assert_eq!(grad.len(), self.params.len(), "gradient buffer shape");
        ws.grads.resize_with(layers + 1, Vec::new);
        ws.grads[layers].clear();
        ws.grads[layers].extend_from_slice(d_out);
        for l in (0..layers).rev() {
            let (n_in, n_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w_off, b_off) = self.layer_offsets(l);
            let w = &self.params[w_off..b_off];
            let (g_lo, g_hi) = ws.grads.split_at_mut(l + 1);
            let dy = &g_hi[0];
            let x = &ws.acts[l];
            {
                let (gw, gb) = grad[w_off..b_off + n_out].split_at_mut(n_in * n_out);
                for r in 0..batch {
                    for (gbj, &d) in gb.iter_mut().zip(&dy[r * n_out..(r + 1) * n_out]) {
                        *gbj += d;
                    }
                }
                outer_accumulate(x, dy, batch, n_in, n_out, gw);
            }
            if l == 0 {
                break;
            }
            // Gradient with respect to this layer's input, through the previous ReLU.
            let dx = &mut g_lo[l];
            dx.clear();
            dx.resize(batch * n_in, 0.0);
            ws.wt.clear();
            ws.wt.resize(n_in * n_out, 0.0);
            for (i, row) in w.chunks_exact(n_out).enumerate() {
                for (j, &v) in row.iter().enumerate() {
                    ws.wt[j * n_in + i] = v;
                }
            }
            input_grad(dy, x, &ws.wt, batch, n_in, n_out, dx);
        }
    }

    /// [`Mlp::backward`], and the loss's gradient with respect to the network's input,
    /// written to `d_input` (`batch x input`): what an encoder feeding this network's input
    /// backpropagates from.
    pub fn backward_to_input(
        &self,
        d_out: &[f32],
        ws: &mut Workspace,
        grad: &mut [f32],
        d_input: &mut Vec<f32>,
    ) {
        self.backward(d_out, ws, grad);
        let (n_in, n_out) = (self.sizes[0], self.sizes[1]);
        let batch = ws.batch;
        // The gradient with respect to the first layer's output (before its ReLU's mask,
        // which `backward` applied when it went on to the layer below).
        let dy: &[f32] = if self.sizes.len() == 2 {
            d_out
        } else {
            &ws.grads[1]
        };
        let (w_off, b_off) = self.layer_offsets(0);
        let w = &self.params[w_off..b_off];
        d_input.clear();
        d_input.resize(batch * n_in, 0.0);
        for r in 0..batch {
            let dyr = &dy[r * n_out..(r + 1) * n_out];
            for (i, row) in w.chunks_exact(n_out).enumerate() {
                d_input[r * n_in + i] = row.iter().zip(dyr).map(|(a, b)| a * b).sum();
            }
        }
    }
}

fn param_count(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use sa_sim::rng::SimRng;

    fn net(sizes: &[usize], seed: u64) -> Mlp {
        let mut rng = SimRng::new(seed);
        Mlp::new(sizes, || rng.unit())
    }

    #[test]
    fn forward_matches_a_hand_computed_network() {
        // 2 -> 2 (ReLU) -> 1
        let params = vec![
            1.0, -1.0, 2.0, 0.5, // W0: rows are inputs
            0.0, 0.1, // b0
            1.0, -2.0, // W1
            0.5,  // b1
        ];
        let m = Mlp::from_params(&[2, 2, 1], params).unwrap();
        let mut ws = Workspace::default();
        // x = (1, 2): h = relu(1*1 + 2*2 + 0, 1*-1 + 2*0.5 + 0.1) = (5, 0.1)
        let y = m.forward(&[1.0, 2.0], 1, &mut ws);
        assert!((y[0] - (5.0 - 0.2 + 0.5)).abs() < 1e-6, "{y:?}");
    }

    #[test]
    fn gradients_match_finite_differences() {
        let m = net(&[5, 7, 6, 3], 1);
        let mut rng = SimRng::new(2);
        let batch = 4;
        let x: Vec<f32> = (0..batch * 5).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let c: Vec<f32> = (0..batch * 3).map(|_| rng.uniform(-1.0, 1.0)).collect();
        // Loss: sum of c * y, so dL/dy = c.
        let loss = |m: &Mlp| -> f64 {
            let mut ws = Workspace::default();
            let y = m.forward(&x, batch, &mut ws);
            y.iter()
                .zip(&c)
                .map(|(a, b)| (*a as f64) * (*b as f64))
                .sum()
        };
        let mut ws = Workspace::default();
        m.forward(&x, batch, &mut ws);
        let mut grad = vec![0.0; m.params().len()];
        m.backward(&c, &mut ws, &mut grad);
        let eps = 1e-2f32;
        let mut checked = 0;
        for (k, &analytic) in grad.iter().enumerate() {
            let mut plus = m.clone();
            plus.params_mut()[k] += eps;
            let mut minus = m.clone();
            minus.params_mut()[k] -= eps;
            let numeric = (loss(&plus) - loss(&minus)) / (2.0 * eps as f64);
            let analytic = analytic as f64;
            // ReLU kinks make a few finite differences meaningless; skip parameters whose
            // perturbation flips a unit (the loss is then not smooth over +-eps).
            let (lp, l0, lm) = (loss(&plus), loss(&m), loss(&minus));
            let curvature = (lp - 2.0 * l0 + lm).abs();
            if curvature > 1e-4 {
                continue;
            }
            assert!(
                (numeric - analytic).abs() <= 1e-3 + 1e-2 * analytic.abs(),
                "param {k}: numeric {numeric}, analytic {analytic}"
            );
            checked += 1;
        }
        assert!(checked > m.params().len() * 9 / 10, "checked {checked}");
    }

    #[test]
    fn input_gradients_match_finite_differences() {
        let m = net(&[4, 6, 3], 3);
        let mut rng = SimRng::new(4);
        let batch = 2;
        let x: Vec<f32> = (0..batch * 4).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let c: Vec<f32> = (0..batch * 3).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let loss = |x: &[f32]| -> f64 {
            let mut ws = Workspace::default();
            let y = m.forward(x, batch, &mut ws);
            y.iter()
                .zip(&c)
                .map(|(a, b)| f64::from(*a) * f64::from(*b))
                .sum()
        };
        let mut ws = Workspace::default();
        m.forward(&x, batch, &mut ws);
        let mut grad = vec![0.0; m.params().len()];
        let mut dx = Vec::new();
        m.backward_to_input(&c, &mut ws, &mut grad, &mut dx);
        assert_eq!(dx.len(), x.len());
        for i in 0..x.len() {
            let eps = 1e-3;
            let (mut up, mut down) = (x.clone(), x.clone());
            up[i] += eps;
            down[i] -= eps;
            let numeric = (loss(&up) - loss(&down)) / (2.0 * f64::from(eps));
            assert!(
                (numeric - f64::from(dx[i])).abs() <= 1e-3,
                "input {i}: backprop {} against finite differences {numeric}",
                dx[i]
            );
        }
    }

    #[test]
    fn wrong_parameter_count_is_refused() {
        assert!(Mlp::from_params(&[3, 2], vec![0.0; 7]).is_none());
        assert!(Mlp::from_params(&[3, 2], vec![0.0; 8]).is_some());
    }
}
