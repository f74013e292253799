//! The network's tuned loops: `Y = b + X W`, the weight gradient `X^T dY` and the input
//! gradient `dY W^T`, register-blocked, with AVX2 copies chosen at run time on x86-64 and
//! simd128 on wasm32.
//!
//! Contract: every output is summed in the same order on every path (plain, AVX2, simd128),
//! so the blocking and the vector width change speed only, never a bit of the result; the
//! golden learner hash (`crates/episode/src/golden.rs`) pins that natively and on wasm32.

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

/// The kernels' one blocking: `rows x n_out` outputs walked in `ROWS x COLS` blocks, then
/// `ROWS x 8`, then a `ROWS`-row tail of fewer than 8 columns, and the last rows one at a
/// time. A kernel says what one block computes ([`Blocks`]); which outputs share a block is
/// all this decides, never the order of any output's sum.
#[inline(always)]
fn tiled(k: &mut impl Blocks, rows_total: usize, n_out: usize) {
    let mut r0 = 0;
    while r0 < rows_total {
        let rows = ROWS.min(rows_total - r0);
        let mut j = 0;
        while j < n_out {
            let cols = COLS.min(n_out - j);
            if rows == ROWS && cols == COLS {
                k.block::<ROWS, COLS>(r0, j);
            } else if rows == ROWS && cols >= 8 {
                k.block::<ROWS, 8>(r0, j);
                j += 8;
                continue;
            } else if rows == ROWS {
                k.tail::<ROWS>(r0, j, cols);
            } else {
                for r in r0..r0 + rows {
                    k.row(r, j, cols);
                }
            }
            j += cols;
        }
        r0 += rows;
    }
}

/// One matrix kernel's blocks, walked by [`tiled`].
trait Blocks {
    /// An `R x C` block of outputs from row `r0` and column `j`.
    fn block<const R: usize, const C: usize>(&mut self, r0: usize, j: usize);
    /// `R` rows of the last `cols < 8` columns from column `j`.
    fn tail<const R: usize>(&mut self, r0: usize, j: usize, cols: usize);
    /// One row of `cols` columns from column `j` (the rows past the last full block).
    fn row(&mut self, r: usize, j: usize, cols: usize);
}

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
    tiled(
        &mut Affine {
            x,
            w,
            b,
            n_in,
            n_out,
            y,
        },
        batch,
        n_out,
    );
}

struct Affine<'a> {
    x: &'a [f32],
    w: &'a [f32],
    b: &'a [f32],
    n_in: usize,
    n_out: usize,
    y: &'a mut [f32],
}

impl Blocks for Affine<'_> {
    #[inline(always)]
    fn block<const R: usize, const C: usize>(&mut self, r0: usize, j: usize) {
        affine_block::<R, C>(self.x, self.w, self.b, self.n_in, self.n_out, r0, j, self.y);
    }

    #[inline(always)]
    fn tail<const R: usize>(&mut self, r0: usize, j: usize, cols: usize) {
        affine_tail::<R>(
            self.x, self.w, self.b, self.n_in, self.n_out, r0, j, cols, self.y,
        );
    }

    /// The last rows of a minibatch, and the single row the policy evaluates every tick:
    /// still a vector of columns.
    #[inline(always)]
    fn row(&mut self, r: usize, j: usize, cols: usize) {
        let mut c0 = j;
        while c0 < j + cols {
            let left = j + cols - c0;
            if left >= COLS {
                self.block::<1, COLS>(r, c0);
                c0 += COLS;
            } else if left >= 8 {
                self.block::<1, 8>(r, c0);
                c0 += 8;
            } else {
                self.tail::<1>(r, c0, left);
                c0 += left;
            }
        }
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
    tiled(
        &mut Outer {
            x,
            dy,
            batch,
            n_in,
            n_out,
            gw,
        },
        n_in,
        n_out,
    );
}

struct Outer<'a> {
    x: &'a [f32],
    dy: &'a [f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    gw: &'a mut [f32],
}

impl Blocks for Outer<'_> {
    #[inline(always)]
    fn block<const R: usize, const C: usize>(&mut self, i0: usize, j: usize) {
        let (x, dy, batch, n_in, n_out) = (self.x, self.dy, self.batch, self.n_in, self.n_out);
        outer_block::<R, C>(x, dy, batch, n_in, n_out, i0, j, self.gw);
    }

    #[inline(always)]
    fn tail<const R: usize>(&mut self, i0: usize, j: usize, cols: usize) {
        let (x, dy, batch, n_in, n_out) = (self.x, self.dy, self.batch, self.n_in, self.n_out);
        outer_tail::<R>(x, dy, batch, n_in, n_out, i0, j, cols, self.gw);
    }

    #[inline(always)]
    fn row(&mut self, i: usize, j: usize, cols: usize) {
        let (n_in, n_out) = (self.n_in, self.n_out);
        for c in j..j + cols {
            let mut acc = self.gw[i * n_out + c];
            for r in 0..self.batch {
                acc += self.x[r * n_in + i] * self.dy[r * n_out + c];
            }
            self.gw[i * n_out + c] = acc;
        }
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

pub(super) fn affine(
    x: &[f32],
    w: &[f32],
    b: &[f32],
    batch: usize,
    n_in: usize,
    n_out: usize,
    y: &mut [f32],
) {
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

pub(super) fn outer_accumulate(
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

pub(super) fn input_grad(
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
