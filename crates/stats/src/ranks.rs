//! Rank tests beside the ANOVA and the t-tests: Friedman's test over k conditions
//! (pingouin's `friedman`, with its correction for ties) and the Wilcoxon signed-rank test
//! of two (pingouin's `wilcoxon`, which is SciPy's `wilcoxon` with the continuity correction).
//!
//! Hand-written because no crate has either. SciPy chooses the p-value's method from the
//! data, and so does [`wilcoxon`]: exact when there are no ties and no zero differences
//! (and at most 50 pairs); with ties or zeros, the exact permutation distribution of the
//! signed ranks when there are at most 13 pairs (2^13 sign flips, SciPy's
//! `PermutationMethod` enumerates them all); otherwise the normal approximation with the
//! tie-corrected variance and the continuity correction. Zero differences are dropped
//! (Wilcoxon's rule) but still count towards the 13.
//!
//! Contract: `y[subject][condition]` for Friedman, `a[i]`, `b[i]` one subject's pair for
//! Wilcoxon. `None` with too few subjects or nothing to rank (every row constant, every
//! difference zero).

use statrs::distribution::{ContinuousCDF, Normal};

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Friedman {
    pub q: f64,
    pub df: f64,
    pub p: f64,
    /// Kendall's W, corrected for ties.
    pub w: f64,
}

/// Average ranks (1-based) of `xs`, with the tie groups' sizes.
fn ranks(xs: &[f64]) -> (Vec<f64>, Vec<usize>) {
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&i, &j| xs[i].total_cmp(&xs[j]));
    let mut r = vec![0.0; xs.len()];
    let mut groups = Vec::new();
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && xs[order[j + 1]] == xs[order[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &o in &order[i..=j] {
            r[o] = avg;
        }
        groups.push(j - i + 1);
        i = j + 1;
    }
    (r, groups)
}

/// Friedman's test (see the module's contract); needs three subjects, as pingouin does.
pub fn friedman(y: &[Vec<f64>]) -> Option<Friedman> {
    let n = y.len();
    let k = y.first()?.len();
    if n < 3 || k < 2 || y.iter().any(|r| r.len() != k) {
        return None;
    }
    let mut sums = vec![0.0; k];
    let mut ties = 0.0;
    for row in y {
        let (r, groups) = ranks(row);
        for (s, v) in sums.iter_mut().zip(r) {
            *s += v;
        }
        ties += groups
            .iter()
            .map(|&t| (t * (t * t - 1)) as f64)
            .sum::<f64>();
    }
    let (nf, kf) = (n as f64, k as f64);
    let ssbn: f64 = sums.iter().map(|s| s * s).sum();
    let den = nf * nf * kf * (kf - 1.0) * (kf + 1.0) - nf * ties;
    if den <= 0.0 {
        return None;
    }
    let w = (12.0 * ssbn - 3.0 * nf * nf * kf * (kf + 1.0).powi(2)) / den;
    let q = nf * (kf - 1.0) * w;
    Some(Friedman {
        q,
        df: kf - 1.0,
        p: super::within::chi2_sf(q, kf - 1.0),
        w,
    })
}

/// How [`wilcoxon`] found its p-value (SciPy's choice for the same data).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum WilcoxonMethod {
    Exact,
    Permutation,
    Normal,
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Wilcoxon {
    /// The smaller of the two signed-rank sums.
    pub w: f64,
    pub p: f64,
    /// Pairs with a nonzero difference.
    pub n: usize,
    pub method: WilcoxonMethod,
}

/// Counts of each rank sum 0..=n(n+1)/2 over the 2^n sign assignments of ranks 1..=n.
fn signed_rank_counts(n: usize) -> Vec<f64> {
    let top = n * (n + 1) / 2;
    let mut c = vec![0.0; top + 1];
    c[0] = 1.0;
    for r in 1..=n {
        for s in (r..=top).rev() {
            c[s] += c[s - r];
        }
    }
    c
}

/// The two-sided Wilcoxon signed-rank test of `a` against `b` (see the module's contract).
pub fn wilcoxon(a: &[f64], b: &[f64]) -> Option<Wilcoxon> {
    if a.len() != b.len() || a.is_empty() {
        return None;
    }
    let all = a.len();
    let d: Vec<f64> = a
        .iter()
        .zip(b)
        .map(|(x, y)| x - y)
        .filter(|v| *v != 0.0)
        .collect();
    let zeros = all - d.len();
    let n = d.len();
    if n == 0 {
        return None;
    }
    let abs: Vec<f64> = d.iter().map(|v| v.abs()).collect();
    let (r, groups) = ranks(&abs);
    // `+ 0.0`: an empty sum is -0.0, which would print as "-0".
    let r_plus: f64 = d
        .iter()
        .zip(&r)
        .filter(|(v, _)| **v > 0.0)
        .map(|(_, r)| r)
        .sum::<f64>()
        + 0.0;
    let total = (n * (n + 1)) as f64 / 2.0;
    let w = r_plus.min(total - r_plus);
    let ties = groups.iter().any(|&g| g > 1);
    let (p, method) = if !ties && zeros == 0 && all <= 50 {
        let c = signed_rank_counts(n);
        let scale = 2f64.powi(n as i32);
        let k = r_plus.round() as usize;
        let cdf: f64 = c[..=k].iter().sum::<f64>() / scale;
        let sf: f64 = c[k..].iter().sum::<f64>() / scale;
        ((2.0 * cdf.min(sf)).min(1.0), WilcoxonMethod::Exact)
    } else if all <= 13 {
        // Every sign flip of the nonzero differences (zeros flip to themselves).
        let gamma = (f64::EPSILON * 100.0 * r_plus).abs();
        let (mut le, mut ge) = (0u64, 0u64);
        for mask in 0u32..(1 << n) {
            let s: f64 = (0..n).filter(|i| mask >> i & 1 == 1).map(|i| r[i]).sum();
            le += u64::from(s <= r_plus + gamma);
            ge += u64::from(s >= r_plus - gamma);
        }
        let count = f64::from(1u32 << n);
        let p = 2.0 * (le as f64 / count).min(ge as f64 / count);
        (p.min(1.0), WilcoxonMethod::Permutation)
    } else {
        let nf = n as f64;
        let tie_correct: f64 = groups.iter().map(|&t| (t * t * t - t) as f64).sum();
        let se = ((nf * (nf + 1.0) * (2.0 * nf + 1.0) - tie_correct / 2.0) / 24.0).sqrt();
        let z = (r_plus - nf * (nf + 1.0) / 4.0) / se;
        // NumPy's sign: no correction at z = 0.
        let z = if z == 0.0 {
            z
        } else {
            z - z.signum() * 0.5 / se
        };
        let normal = Normal::new(0.0, 1.0).expect("the standard normal");
        ((2.0 * normal.sf(z.abs())).min(1.0), WilcoxonMethod::Normal)
    };
    Some(Wilcoxon { w, p, n, method })
}
