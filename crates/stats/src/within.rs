//! The one-way repeated-measures ANOVA over any number of conditions, as pingouin's
//! `rm_anova(correction=True, effsize="np2")` reports it: F with its uncorrected p, Mauchly's
//! test of sphericity, the Greenhouse-Geisser and Huynh-Feldt epsilons and their corrected
//! p-values, and the partial eta squared with a 95% interval.
//!
//! Hand-written because no crate has a repeated-measures ANOVA. Mauchly's test and the
//! epsilons are computed on the covariance of orthonormal (Helmert) contrasts, which gives
//! the same determinant and traces as pingouin's contrasts; the chi-square p-value carries
//! the second-order term with the number of conditions, as R's `mauchly.test` and pingouin
//! do. The interval of the partial eta squared inverts the noncentral F (no library pins
//! it: the reference script finds the same noncentrality with SciPy's root finder).
//!
//! Contract: `y[subject][condition]`, every subject measured in every condition. `None` with
//! fewer than two subjects or conditions, rows of unequal length, or no error variance.

use super::{f_sf, ncf_sf, rm_anova};

/// Mauchly's test of sphericity (only with three conditions or more).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Sphericity {
    /// Mauchly's W (0 when the contrasts' covariance is singular: fewer subjects than
    /// contrasts).
    pub w: f64,
    pub chi2: f64,
    pub df: f64,
    pub p: f64,
}

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct RmAnovaK {
    pub f: f64,
    pub df1: f64,
    pub df2: f64,
    /// Uncorrected (sphericity assumed).
    pub p: f64,
    pub epsilon_gg: f64,
    pub epsilon_hf: f64,
    /// The p-value with both degrees of freedom scaled by the Greenhouse-Geisser epsilon.
    pub p_gg: f64,
    pub p_hf: f64,
    /// `None` with two conditions, where sphericity always holds.
    pub sphericity: Option<Sphericity>,
    /// Partial eta squared: SS_effect / (SS_effect + SS_error); its interval is
    /// [`np2_interval`]'s (apart, since it costs a root search on the noncentral F).
    pub np2: f64,
}

/// The 95% interval of `a`'s partial eta squared: the noncentralities that put the observed
/// F at the 97.5th and 2.5th percentiles, each mapped as the estimate is
/// (lambda / (lambda + df2)).
pub fn np2_interval(a: &RmAnovaK) -> [f64; 2] {
    let lambda = |tail| noncentrality_for(a.f, a.df1, a.df2, tail);
    let np2_of = |l: f64| l / (l + a.df2);
    [np2_of(lambda(0.025)), np2_of(lambda(0.975))]
}

/// Helmert contrasts, orthonormal: column j compares condition j + 1 with the mean of the
/// ones before it.
fn helmert(k: usize) -> Vec<Vec<f64>> {
    (1..k)
        .map(|j| {
            let norm = ((j * (j + 1)) as f64).sqrt();
            (0..k)
                .map(|i| match i.cmp(&j) {
                    std::cmp::Ordering::Less => 1.0 / norm,
                    std::cmp::Ordering::Equal => -(j as f64) / norm,
                    std::cmp::Ordering::Greater => 0.0,
                })
                .collect()
        })
        .collect()
}

/// The (d, d) covariance of the subjects' contrast scores (d = k - 1).
fn contrast_cov(y: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let c = helmert(y[0].len());
    let scores: Vec<Vec<f64>> = y
        .iter()
        .map(|row| {
            c.iter()
                .map(|col| col.iter().zip(row).map(|(a, b)| a * b).sum())
                .collect()
        })
        .collect();
    let n = y.len() as f64;
    let d = c.len();
    let means: Vec<f64> = (0..d)
        .map(|j| scores.iter().map(|s| s[j]).sum::<f64>() / n)
        .collect();
    (0..d)
        .map(|a| {
            (0..d)
                .map(|b| {
                    scores
                        .iter()
                        .map(|s| (s[a] - means[a]) * (s[b] - means[b]))
                        .sum::<f64>()
                        / (n - 1.0)
                })
                .collect()
        })
        .collect()
}

/// ln det of a symmetric matrix by Cholesky; `None` when it is not positive definite.
pub(crate) fn ln_det_spd(m: &[Vec<f64>]) -> Option<f64> {
    let d = m.len();
    let mut l = vec![vec![0.0; d]; d];
    let mut ln_det = 0.0;
    for i in 0..d {
        for j in 0..=i {
            let s = m[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if s <= 1e-300 {
                    return None;
                }
                l[i][i] = s.sqrt();
                ln_det += 2.0 * l[i][i].ln();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    Some(ln_det)
}

/// P(X > x) for the chi-square distribution (statrs's; 0 for an infinite x).
pub fn chi2_sf(x: f64, df: f64) -> f64 {
    use statrs::distribution::{ChiSquared, ContinuousCDF};
    if x.is_infinite() {
        return 0.0;
    }
    ChiSquared::new(df).map_or(f64::NAN, |c| c.sf(x.max(0.0)))
}

/// Mauchly's test on the contrasts' covariance `m` from `n` subjects over `k` conditions.
fn mauchly(m: &[Vec<f64>], n: usize, k: usize) -> Sphericity {
    let d = m.len() as f64;
    let df_resid = n as f64 - 1.0;
    let trace: f64 = (0..m.len()).map(|i| m[i][i]).sum();
    let ln_w = ln_det_spd(m).map_or(f64::NEG_INFINITY, |ld| ld - d * (trace / d).ln());
    let ddof = d * (d + 1.0) / 2.0 - 1.0;
    let f = 1.0 - (2.0 * d * d + d + 2.0) / (6.0 * d * df_resid);
    let w2 =
        (d + 2.0) * (d - 1.0) * (d - 2.0) * (2.0 * d.powi(3) + 6.0 * d * d + 3.0 * k as f64 + 2.0)
            / (288.0 * (df_resid * d * f).powi(2));
    let chi2 = -df_resid * f * ln_w;
    let (p1, p2) = (chi2_sf(chi2, ddof), chi2_sf(chi2, ddof + 4.0));
    Sphericity {
        w: ln_w.exp(),
        chi2,
        df: ddof,
        p: (p1 + w2 * (p2 - p1)).clamp(0.0, 1.0),
    }
}

/// The noncentrality at which P(F' > f) = `tail`, 0 when even the central F is past it.
fn noncentrality_for(f: f64, d1: f64, d2: f64, tail: f64) -> f64 {
    if ncf_sf(f, d1, d2, 0.0) >= tail {
        return 0.0;
    }
    let mut hi = 1.0;
    while ncf_sf(f, d1, d2, hi) < tail && hi < 1e6 {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    while hi - lo > 1e-12 * hi {
        let mid = 0.5 * (lo + hi);
        if ncf_sf(f, d1, d2, mid) < tail {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The one-way repeated-measures ANOVA with its corrections (see the module's contract).
pub fn rm_anova_k(y: &[Vec<f64>]) -> Option<RmAnovaK> {
    let a = rm_anova(y)?;
    let (n, k) = (y.len(), y[0].len());
    let (df1, df2) = (a.df_effect, a.df_error);
    let m = contrast_cov(y);
    let d = m.len() as f64;
    let (epsilon_gg, epsilon_hf, sphericity) = if k <= 2 {
        (1.0, 1.0, None)
    } else {
        let trace: f64 = (0..m.len()).map(|i| m[i][i]).sum();
        let trace_sq: f64 = (0..m.len())
            .flat_map(|i| (0..m.len()).map(move |j| (i, j)))
            .map(|(i, j)| m[i][j] * m[j][i])
            .sum();
        let gg = (trace * trace / (d * trace_sq)).min(1.0);
        let hf = ((n as f64 * d * gg - 2.0) / (d * (n as f64 - 1.0 - d * gg))).min(1.0);
        (gg, hf, Some(mauchly(&m, n, k)))
    };
    Some(RmAnovaK {
        f: a.f,
        df1,
        df2,
        p: a.p,
        epsilon_gg,
        epsilon_hf,
        p_gg: f_sf(a.f, df1 * epsilon_gg, df2 * epsilon_gg),
        p_hf: f_sf(a.f, df1 * epsilon_hf, df2 * epsilon_hf),
        sphericity,
        np2: a.f * df1 / (a.f * df1 + df2),
    })
}
