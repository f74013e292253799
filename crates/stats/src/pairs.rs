//! Paired comparisons between two conditions: the paired t-test with the 95% interval of the
//! mean difference (pingouin's `ttest(paired=True)`), Cohen's d_z with pingouin's interval
//! (`compute_esci(paired=True)`: d_z ± t(0.975, n - 1) · sqrt(1/n + d_z² / 2n)), and Holm's
//! step-down adjustment (pingouin's `multicomp(method="holm")`).
//!
//! Contract: `a[i]` and `b[i]` are one subject's two measurements. `None` with fewer than two
//! pairs or when every difference is the same (no variance: no t).

use statrs::distribution::{ContinuousCDF, StudentsT};

#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PairedT {
    /// Mean of a - b.
    pub mean_diff: f64,
    pub t: f64,
    pub df: f64,
    /// Two-sided.
    pub p: f64,
    /// The 95% interval of the mean difference.
    pub ci: [f64; 2],
    /// Cohen's d_z: the mean difference over the differences' standard deviation.
    pub dz: f64,
    pub dz_ci: [f64; 2],
}

fn t_dist(df: f64) -> Option<StudentsT> {
    StudentsT::new(0.0, 1.0, df).ok()
}

/// The paired t-test of `a` against `b` (see the module's contract).
pub fn paired_t(a: &[f64], b: &[f64]) -> Option<PairedT> {
    let n = a.len();
    if n < 2 || b.len() != n {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let mean = super::mean(&d);
    let sd = super::std_dev(&d);
    if sd <= 1e-12 * mean.abs().max(1e-300) || sd == 0.0 {
        return None;
    }
    let nf = n as f64;
    let df = nf - 1.0;
    let se = sd / nf.sqrt();
    let t = mean / se;
    let dist = t_dist(df)?;
    let crit = dist.inverse_cdf(0.975);
    let dz = mean / sd;
    let dz_se = (1.0 / nf + dz * dz / (2.0 * nf)).sqrt();
    Some(PairedT {
        mean_diff: mean,
        t,
        df,
        p: (2.0 * dist.sf(t.abs())).min(1.0),
        ci: [mean - crit * se, mean + crit * se],
        dz,
        dz_ci: [dz - crit * dz_se, dz + crit * dz_se],
    })
}

/// Holm's adjustment of `p` (in its order); NaN stays NaN and does not count as a test.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let mut order: Vec<usize> = (0..p.len()).filter(|&i| !p[i].is_nan()).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let m = order.len();
    let mut out = vec![f64::NAN; p.len()];
    let mut running: f64 = 0.0;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max((m - rank) as f64 * p[i]);
        out[i] = running.min(1.0);
    }
    out
}
