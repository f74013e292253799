//! A small dense network in plain f32, the same on every platform.
//!
//! Contract: all weights and biases live in one contiguous `params` vector (layer by layer,
//! each layer's `in x out` weights row-major by input, then its `out` biases), so an optimizer
//! walks one slice and a file stores one tensor per layer without copying. Hidden layers use
//! ReLU, the last layer is linear. Forward and backward work on whole minibatches and reuse
//! the buffers of a [`Workspace`], so a training step allocates nothing.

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
}

/// Register blocks of the matrix kernels. The blocking decides only which outputs are
/// accumulated together, never the order of any one output's sum, so every choice gives the
/// same bits; it is tuned per target to the registers there: sixteen 256-bit registers on
/// x86-64 with AVX2 hold a 4 x 16 block of accumulators plus operands, wasm32's 128-bit
/// lanes are best at 4 x 8.
const ROWS: usize = 4;
#[cfg(target_arch = "x86_64")]
const COLS: usize = 16;
#[cfg(not(target_arch = "x86_64"))]
const COLS: usize = 8;

/// `Y = b + X W` for a minibatch, `W` row-major by input. A block of `ROWS x COLS` outputs is
/// accumulated in registers while the inputs stream past, so each loaded weight serves
/// `ROWS` rows; every output is `b + x_0 w_0 + x_1 w_1 + ...` summed in input order.
#[inline(always)]
fn affine_body(
    x: &[f32],
    w: &[f32],
    b: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    y: &mut [f32],
) {
    assert!(x.len() >= batch * n_in && w.len() >= n_in * n_out && y.len() >= batch * n_out);
    let mut r0 = 0;
    while r0 < batch {
        let rows = ROWS.min(batch - r0);
        let mut j = 0;
        while j < n_out {
            let cols = COLS.min(n_out - j);
            if rows == ROWS && cols == COLS {
                affine_block::<ROWS, COLS>(x, w, b, n_in, n_out, r0, j, y);
            } else if rows == ROWS && cols >= 8 {
                affine_block::<ROWS, 8>(x, w, b, n_in, n_out, r0, j, y);
                j += 8;
                continue;
            } else if rows == ROWS {
                affine_tail::<ROWS>(x, w, b, n_in, n_out, r0, j, cols, y);
            } else {
                // The last rows of a minibatch, and the single row the policy evaluates
                // every tick: one row at a time, still a vector of columns.
                for r in r0..r0 + rows {
                    let mut c0 = j;
                    while c0 < j + cols {
                        let left = j + cols - c0;
                        if left >= COLS {
                            affine_block::<1, COLS>(x, w, b, n_in, n_out, r, c0, y);
                            c0 += COLS;
                        } else if left >= 8 {
                            affine_block::<1, 8>(x, w, b, n_in, n_out, r, c0, y);
                            c0 += 8;
                        } else {
                            affine_tail::<1>(x, w, b, n_in, n_out, r, c0, left, y);
                            c0 += left;
                        }
                    }
                }
            }
            j += cols;
        }
        r0 += rows;
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn affine_block<const R: usize, const C: usize>(
    x: &[f32],
    w: &[f32],
    b: &[f32],
    n_in: usize,
    n_out: usize,
    r0: usize,
    j: usize,
    y: &mut [f32],
) {
    let bj: [f32; C] = b[j..j + C].try_into().unwrap();
    let mut acc = [bj; R];
    let xs: [&[f32]; R] = std::array::from_fn(|k| &x[(r0 + k) * n_in..(r0 + k + 1) * n_in]);
    for i in 0..n_in {
        let wr: &[f32; C] = w[i * n_out + j..i * n_out + j + C].try_into().unwrap();
        for k in 0..R {
            let xi = xs[k][i];
            for c in 0..C {
                acc[k][c] += xi * wr[c];
            }
        }
    }
    for (k, row) in acc.iter().enumerate() {
        y[(r0 + k) * n_out + j..(r0 + k) * n_out + j + C].copy_from_slice(row);
    }
}

/// The last `cols < 8` columns for `R` rows: the weights are copied into a zero-padded
/// vector so the arithmetic stays eight lanes wide; the padding lanes are never stored.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn affine_tail<const R: usize>(
    x: &[f32],
    w: &[f32],
    b: &[f32],
    n_in: usize,
    n_out: usize,
    r0: usize,
    j: usize,
    cols: usize,
    y: &mut [f32],
) {
    let mut bj = [0.0f32; 8];
    bj[..cols].copy_from_slice(&b[j..j + cols]);
    let mut acc = [bj; R];
    let xs: [&[f32]; R] = std::array::from_fn(|k| &x[(r0 + k) * n_in..(r0 + k + 1) * n_in]);
    let mut wr = [0.0f32; 8];
    for i in 0..n_in {
        wr[..cols].copy_from_slice(&w[i * n_out + j..i * n_out + j + cols]);
        for k in 0..R {
            let xi = xs[k][i];
            for c in 0..8 {
                acc[k][c] += xi * wr[c];
            }
        }
    }
    for (k, row) in acc.iter().enumerate() {
        y[(r0 + k) * n_out + j..(r0 + k) * n_out + j + cols].copy_from_slice(&row[..cols]);
    }
}

/// `gW += X^T dY` over a minibatch, a `ROWS x COLS` block of `gW` in registers; each entry
/// adds the minibatch rows in order.
#[inline(always)]
fn outer_accumulate_body(
    x: &[f32],
    dy: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    gw: &mut [f32],
) {
    assert!(x.len() >= batch * n_in && dy.len() >= batch * n_out && gw.len() >= n_in * n_out);
    let mut i0 = 0;
    while i0 < n_in {
        let rows = ROWS.min(n_in - i0);
        let mut j = 0;
        while j < n_out {
            let cols = COLS.min(n_out - j);
            if rows == ROWS && cols == COLS {
                outer_block::<ROWS, COLS>(x, dy, batch, n_in, n_out, i0, j, gw);
            } else if rows == ROWS && cols >= 8 {
                outer_block::<ROWS, 8>(x, dy, batch, n_in, n_out, i0, j, gw);
                j += 8;
                continue;
            } else if rows == ROWS {
                outer_tail::<ROWS>(x, dy, batch, n_in, n_out, i0, j, cols, gw);
            } else {
                for i in i0..i0 + rows {
                    for c in j..j + cols {
                        let mut acc = gw[i * n_out + c];
                        for r in 0..batch {
                            acc += x[r * n_in + i] * dy[r * n_out + c];
                        }
                        gw[i * n_out + c] = acc;
                    }
                }
            }
            j += cols;
        }
        i0 += rows;
    }
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn outer_block<const R: usize, const C: usize>(
    x: &[f32],
    dy: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    i0: usize,
    j: usize,
    gw: &mut [f32],
) {
    let mut acc: [[f32; C]; R] = std::array::from_fn(|k| {
        gw[(i0 + k) * n_out + j..(i0 + k) * n_out + j + C]
            .try_into()
            .unwrap()
    });
    for r in 0..batch {
        let d: &[f32; C] = dy[r * n_out + j..r * n_out + j + C].try_into().unwrap();
        let xr: &[f32; R] = x[r * n_in + i0..r * n_in + i0 + R].try_into().unwrap();
        for k in 0..R {
            let xi = xr[k];
            for c in 0..C {
                acc[k][c] += xi * d[c];
            }
        }
    }
    for (k, row) in acc.iter().enumerate() {
        gw[(i0 + k) * n_out + j..(i0 + k) * n_out + j + C].copy_from_slice(row);
    }
}

/// The last `cols < 8` columns of `R` inputs, eight lanes wide with zero padding (see
/// [`affine_tail`]).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn outer_tail<const R: usize>(
    x: &[f32],
    dy: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    i0: usize,
    j: usize,
    cols: usize,
    gw: &mut [f32],
) {
    let mut acc = [[0.0f32; 8]; R];
    for (k, row) in acc.iter_mut().enumerate() {
        row[..cols].copy_from_slice(&gw[(i0 + k) * n_out + j..(i0 + k) * n_out + j + cols]);
    }
    let mut d = [0.0f32; 8];
    for r in 0..batch {
        d[..cols].copy_from_slice(&dy[r * n_out + j..r * n_out + j + cols]);
        let xr: &[f32; R] = x[r * n_in + i0..r * n_in + i0 + R].try_into().unwrap();
        for k in 0..R {
            let xi = xr[k];
            for c in 0..8 {
                acc[k][c] += xi * d[c];
            }
        }
    }
    for (k, row) in acc.iter().enumerate() {
        gw[(i0 + k) * n_out + j..(i0 + k) * n_out + j + cols].copy_from_slice(&row[..cols]);
    }
}

/// `dX = dY W^T`, zero where the layer's input (a ReLU output) was not positive; `wt` is
/// `W` transposed (row-major by output). Each entry is a dot product summed as
/// (eight partial sums over strided outputs, then the tail), computed for eight inputs at
/// once: the partial sums become eight vector accumulators and every weight load serves a
/// full vector, with the same additions in the same order as the scalar definition.
#[inline(always)]
fn input_grad_body(
    dy: &[f32],
    x: &[f32],
    wt: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    dx: &mut [f32],
) {
    const V: usize = 8;
    assert!(dy.len() >= batch * n_out && x.len() >= batch * n_in && wt.len() >= n_in * n_out);
    let chunks = n_out / 8;
    for r in 0..batch {
        let dyr = &dy[r * n_out..(r + 1) * n_out];
        let xr = &x[r * n_in..(r + 1) * n_in];
        let dxr = &mut dx[r * n_in..(r + 1) * n_in];
        let mut i0 = 0;
        while i0 + V <= n_in {
            let mut part = [[0.0f32; V]; 8];
            for c in 0..chunks {
                for (l, p) in part.iter_mut().enumerate() {
                    let j = c * 8 + l;
                    let d = dyr[j];
                    let wr: &[f32; V] = wt[j * n_in + i0..j * n_in + i0 + V].try_into().unwrap();
                    for v in 0..V {
                        p[v] += wr[v] * d;
                    }
                }
            }
            let mut tail = [0.0f32; V];
            for j in chunks * 8..n_out {
                let d = dyr[j];
                let wr: &[f32; V] = wt[j * n_in + i0..j * n_in + i0 + V].try_into().unwrap();
                for v in 0..V {
                    tail[v] += wr[v] * d;
                }
            }
            for v in 0..V {
                let sum = ((part[0][v] + part[1][v]) + (part[2][v] + part[3][v]))
                    + ((part[4][v] + part[5][v]) + (part[6][v] + part[7][v]))
                    + tail[v];
                if xr[i0 + v] > 0.0 {
                    dxr[i0 + v] = sum;
                }
            }
            i0 += V;
        }
        for i in i0..n_in {
            if xr[i] > 0.0 {
                let mut acc = [0.0f32; 8];
                for c in 0..chunks {
                    for (l, a) in acc.iter_mut().enumerate() {
                        let j = c * 8 + l;
                        *a += wt[j * n_in + i] * dyr[j];
                    }
                }
                let mut tail = 0.0;
                for j in chunks * 8..n_out {
                    tail += wt[j * n_in + i] * dyr[j];
                }
                dxr[i] = reduce8(&acc) + tail;
            }
        }
    }
}

#[inline(always)]
fn reduce8(acc: &[f32; 8]) -> f32 {
    ((acc[0] + acc[1]) + (acc[2] + acc[3])) + ((acc[4] + acc[5]) + (acc[6] + acc[7]))
}

// The kernels are compiled twice on x86-64: for the baseline and for AVX2, picked once per
// call by runtime detection. AVX2 only widens the registers; without FMA (never enabled) and
// with the summation order written out above, both give bit-identical results, equal to
// wasm32's.
#[cfg(target_arch = "x86_64")]
mod wide {
    #[target_feature(enable = "avx2")]
    pub(super) fn affine(
        x: &[f32],
        w: &[f32],
        b: &[f32],
        batch: usize,
        n_in: usize,
        n_out: usize,
        y: &mut [f32],
    ) {
        super::affine_body(x, w, b, batch, n_in, n_out, y)
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn outer_accumulate(
        x: &[f32],
        dy: &[f32],
        batch: usize,
        n_in: usize,
        n_out: usize,
        gw: &mut [f32],
    ) {
        super::outer_accumulate_body(x, dy, batch, n_in, n_out, gw)
    }

    #[target_feature(enable = "avx2")]
    pub(super) fn input_grad(
        dy: &[f32],
        x: &[f32],
        wt: &[f32],
        batch: usize,
        n_in: usize,
        n_out: usize,
        dx: &mut [f32],
    ) {
        super::input_grad_body(dy, x, wt, batch, n_in, n_out, dx)
    }

    pub(super) fn available() -> bool {
        std::is_x86_feature_detected!("avx2")
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod wide {
    pub(super) fn available() -> bool {
        false
    }
    pub(super) use super::{
        affine_body as affine, input_grad_body as input_grad,
        outer_accumulate_body as outer_accumulate,
    };
}

fn affine(x: &[f32], w: &[f32], b: &[f32], batch: usize, n_in: usize, n_out: usize, y: &mut [f32]) {
    if wide::available() {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unused_unsafe)]
        unsafe {
            wide::affine(x, w, b, batch, n_in, n_out, y)
        }
    } else {
        affine_body(x, w, b, batch, n_in, n_out, y)
    }
}

fn outer_accumulate(
    x: &[f32],
    dy: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    gw: &mut [f32],
) {
    if wide::available() {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unused_unsafe)]
        unsafe {
            wide::outer_accumulate(x, dy, batch, n_in, n_out, gw)
        }
    } else {
        outer_accumulate_body(x, dy, batch, n_in, n_out, gw)
    }
}

fn input_grad(
    dy: &[f32],
    x: &[f32],
    wt: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    dx: &mut [f32],
) {
    if wide::available() {
        // SAFETY: the CPU has AVX2, checked just above.
        #[allow(unused_unsafe)]
        unsafe {
            wide::input_grad(dy, x, wt, batch, n_in, n_out, dx)
        }
    } else {
        input_grad_body(dy, x, wt, batch, n_in, n_out, dx)
    }
}

fn param_count(sizes: &[usize]) -> usize {
    sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::SimRng;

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
    fn wrong_parameter_count_is_refused() {
        assert!(Mlp::from_params(&[3, 2], vec![0.0; 7]).is_none());
        assert!(Mlp::from_params(&[3, 2], vec![0.0; 8]).is_some());
    }
}
