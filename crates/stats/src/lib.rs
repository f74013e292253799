//! The statistics the project reports, in plain f64: summaries over seeds and episodes
//! (means, standard errors, moving averages) for the experiments, and the user study's tests
//! (the F distribution's tail for the repeated-measures ANOVA, the exact two-sided binomial
//! test).
//!
//! The special functions and the central F and binomial distributions are statrs's. What
//! is hand-written here, and why: the noncentral F's tail ([`ncf_sf`]; statrs has none), the
//! two-sided binomial test's rule for ties (SciPy's `binomtest`, which statrs does not
//! define), the repeated-measures ANOVA and its power (statrs has no ANOVA), each pinned to
//! SciPy or statsmodels below.
//!
//! Contract: pure functions on slices. An empty input gives NaN rather than a panic, and a
//! single value has a standard error of zero. The tests match SciPy / statsmodels to at least
//! 1e-9 relative on the values pinned below (which name the calls that produced them);
//! degenerate data (no variance left for the error term) gives `None` rather than an
//! infinite F.

pub mod glmm;
pub mod pairs;
pub mod ranks;
pub mod within;

pub use glmm::{GlmmError, GlmmFit, Term, fit_logistic_glmm, wald_joint, wald_terms};
pub use pairs::{PairedT, holm, paired_t};
pub use ranks::{Friedman, Wilcoxon, WilcoxonMethod, friedman, wilcoxon};
pub use within::{RmAnovaK, Sphericity, chi2_sf, np2_interval, rm_anova_k};

/// The median (the mean of the middle two for an even count); NaN for an empty slice.
pub fn median(xs: &[f64]) -> f64 {
    let mut s = xs.to_vec();
    s.sort_by(f64::total_cmp);
    match s.len() {
        0 => f64::NAN,
        n if n % 2 == 1 => s[n / 2],
        n => (s[n / 2 - 1] + s[n / 2]) / 2.0,
    }
}

/// Arithmetic mean; NaN for an empty slice.
pub fn mean(xs: &[f64]) -> f64 {
    xs.iter().sum::<f64>() / xs.len() as f64
}

/// Sample standard deviation (n - 1); zero for fewer than two values.
pub fn std_dev(xs: &[f64]) -> f64 {
    if xs.len() < 2 {
        return 0.0;
    }
    let m = mean(xs);
    (xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (xs.len() - 1) as f64).sqrt()
}

/// Standard error of the mean.
pub fn std_err(xs: &[f64]) -> f64 {
    if xs.is_empty() {
        return f64::NAN;
    }
    std_dev(xs) / (xs.len() as f64).sqrt()
}

/// Trailing moving average over `window` values (fewer at the start), as the paper's
/// learning curves are drawn.
pub fn moving_average(xs: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    let mut out = Vec::with_capacity(xs.len());
    let mut sum = 0.0;
    for (i, x) in xs.iter().enumerate() {
        sum += x;
        if i >= window {
            sum -= xs[i - window];
        }
        out.push(sum / (i + 1).min(window) as f64);
    }
    out
}

/// The full `window`-long stretch of `xs` with the highest mean: `(start, mean)`, the first
/// such on ties; `None` when `xs` is shorter than the window (or it is 0). Partial windows at
/// the start never count (the authors' moving average leaves them empty).
pub fn best_window(xs: &[f64], window: usize) -> Option<(usize, f64)> {
    if window == 0 || xs.len() < window {
        return None;
    }
    let mut sum: f64 = xs[..window].iter().sum();
    let mut best = (0, sum);
    for i in window..xs.len() {
        sum += xs[i] - xs[i - window];
        if sum > best.1 {
            best = (i + 1 - window, sum);
        }
    }
    Some((best.0, best.1 / window as f64))
}

/// Per-index mean and standard error across equally long series (one per seed); series
/// are cut to the shortest.
pub fn band(series: &[Vec<f64>]) -> Vec<(f64, f64)> {
    let n = series.iter().map(Vec::len).min().unwrap_or(0);
    (0..n)
        .map(|i| {
            let col: Vec<f64> = series.iter().map(|s| s[i]).collect();
            (mean(&col), std_err(&col))
        })
        .collect()
}

/// ln Γ(x) for x > 0 (statrs's Lanczos approximation).
pub fn ln_gamma(x: f64) -> f64 {
    statrs::function::gamma::ln_gamma(x)
}

/// The regularized incomplete beta function I_x(a, b) (statrs's), 0 and 1 at and past the
/// ends of [0, 1] instead of statrs's panic.
pub fn beta_inc(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    statrs::function::beta::beta_reg(a, b, x)
}

/// P(F > f) for the F distribution with (d1, d2) degrees of freedom (statrs's
/// Fisher-Snedecor; 1 for f <= 0).
pub fn f_sf(f: f64, d1: f64, d2: f64) -> f64 {
    use statrs::distribution::{ContinuousCDF, FisherSnedecor};
    if f <= 0.0 {
        return 1.0;
    }
    match FisherSnedecor::new(d1, d2) {
        Ok(dist) => dist.sf(f),
        Err(_) => f64::NAN,
    }
}

/// P(F > f) for the noncentral F distribution with (d1, d2) degrees of freedom and
/// noncentrality `lambda`: a Poisson(lambda / 2) mixture of central tails,
/// sum_j w_j * I_(1-x)(d2 / 2, d1 / 2 + j) with x = d1 f / (d1 f + d2), summed from the
/// Poisson mode outwards until the weights left are below 1e-16 (SciPy's `ncf.sf`).
pub fn ncf_sf(f: f64, d1: f64, d2: f64, lambda: f64) -> f64 {
    if f <= 0.0 {
        return 1.0;
    }
    if lambda <= 0.0 {
        return f_sf(f, d1, d2);
    }
    let half = lambda / 2.0;
    let y = d2 / (d2 + d1 * f);
    let weight = |j: f64| (-half + j * half.ln() - ln_gamma(j + 1.0)).exp();
    let term = |j: f64| weight(j) * beta_inc(d2 / 2.0, d1 / 2.0 + j, y);
    let mode = half.floor();
    let (mut total, mut mass) = (term(mode), weight(mode));
    let mut j = mode + 1.0;
    while 1.0 - mass > 1e-16 && weight(j) > 1e-300 {
        total += term(j);
        mass += weight(j);
        j += 1.0;
    }
    let mut j = mode - 1.0;
    while j >= 0.0 && 1.0 - mass > 1e-16 {
        total += term(j);
        mass += weight(j);
        j -= 1.0;
    }
    total.clamp(0.0, 1.0)
}

/// The f with P(F > f) = p for the central F distribution (d1, d2), by bisection.
pub fn f_isf(p: f64, d1: f64, d2: f64) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    while f_sf(hi, d1, d2) > p {
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f_sf(mid, d1, d2) > p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The power of a one-factor repeated-measures ANOVA over `levels` conditions with `n`
/// participants at level `alpha`, for the effect `observed` found with `n_observed`
/// participants: its noncentrality scaled to n (lambda = n * F * df_effect / n_observed;
/// with two conditions, n times the squared standardised mean of the paired differences),
/// tested against the central F's critical value with (levels - 1, (levels - 1)(n - 1))
/// degrees of freedom.
pub fn rm_anova_power(observed: &Anova, n_observed: usize, n: usize, alpha: f64) -> f64 {
    if n < 2 || n_observed == 0 {
        return f64::NAN;
    }
    let d1 = observed.df_effect;
    let d2 = d1 * (n as f64 - 1.0);
    let lambda = n as f64 * observed.f * d1 / n_observed as f64;
    ncf_sf(f_isf(alpha, d1, d2), d1, d2, lambda)
}

/// The fewest participants (2 to `max`) that give `power` at `alpha` for the observed
/// effect (see [`rm_anova_power`]); `None` if even `max` do not.
pub fn participants_for_power(
    observed: &Anova,
    n_observed: usize,
    power: f64,
    alpha: f64,
    max: usize,
) -> Option<usize> {
    (2..=max).find(|&n| rm_anova_power(observed, n_observed, n, alpha) >= power)
}

/// P(X = k) for X ~ Binomial(n, p) (statrs's; NaN for p outside [0, 1]).
pub fn binom_pmf(k: u64, n: u64, p: f64) -> f64 {
    use statrs::distribution::{Binomial, Discrete};
    match Binomial::new(p, n) {
        Ok(dist) => dist.pmf(k),
        Err(_) => f64::NAN,
    }
}

/// Exact two-sided binomial test of k successes in n trials against p: the probability of
/// every outcome no more likely than the one observed (SciPy's `binomtest` rule, with its
/// relative tolerance of 1e-7 for ties).
pub fn binom_test_two_sided(k: u64, n: u64, p: f64) -> f64 {
    if k as f64 == p * n as f64 {
        return 1.0;
    }
    let observed = binom_pmf(k, n, p);
    let limit = observed * (1.0 + 1e-7);
    let total: f64 = (0..=n)
        .map(|i| binom_pmf(i, n, p))
        .filter(|&q| q <= limit)
        .sum();
    total.min(1.0)
}

/// A one-factor repeated-measures ANOVA.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Anova {
    pub f: f64,
    pub df_effect: f64,
    pub df_error: f64,
    pub p: f64,
}

/// `y[subject][level]`: every subject measured at every level. `None` with fewer than two
/// subjects or levels, or when the error term has no variance.
pub fn rm_anova(y: &[Vec<f64>]) -> Option<Anova> {
    let n = y.len();
    let k = y.first()?.len();
    if n < 2 || k < 2 || y.iter().any(|r| r.len() != k) {
        return None;
    }
    let total = (n * k) as f64;
    let grand = y.iter().flatten().sum::<f64>() / total;
    let level_mean = |j: usize| y.iter().map(|r| r[j]).sum::<f64>() / n as f64;
    let ss_effect: f64 = (0..k).map(|j| (level_mean(j) - grand).powi(2)).sum::<f64>() * n as f64;
    let ss_subject: f64 = y
        .iter()
        .map(|r| (r.iter().sum::<f64>() / k as f64 - grand).powi(2))
        .sum::<f64>()
        * k as f64;
    let ss_total: f64 = y.iter().flatten().map(|v| (v - grand).powi(2)).sum();
    let ss_error = ss_total - ss_effect - ss_subject;
    let df_effect = (k - 1) as f64;
    let df_error = ((k - 1) * (n - 1)) as f64;
    if ss_error <= 1e-12 * ss_total.max(1e-300) {
        return None;
    }
    let f = (ss_effect / df_effect) / (ss_error / df_error);
    Some(Anova {
        f,
        df_effect,
        df_error,
        p: f_sf(f, df_effect, df_error),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn best_window_finds_the_highest_full_window_and_ignores_partial_ones() {
        // A partial window at the start would have the highest mean (4 alone).
        let xs = [4.0, 0.0, 0.0, 0.0, 1.0, 2.0, 3.0];
        assert_eq!(best_window(&xs, 3), Some((4, 2.0)));
        // The first of two equal windows.
        assert_eq!(best_window(&[1.0, 1.0, 0.0, 1.0, 1.0], 2), Some((0, 1.0)));
        assert_eq!(best_window(&xs, 8), None);
        assert_eq!(best_window(&xs, 0), None);
    }

    fn close(a: f64, b: f64, rel: f64) {
        assert!(
            (a - b).abs() <= rel * b.abs().max(1e-300),
            "{a} vs {b} (relative {})",
            (a - b).abs() / b.abs()
        );
    }

    #[test]
    fn ln_gamma_matches_known_values() {
        // ln Γ(n) = ln (n-1)!
        assert!(ln_gamma(1.0).abs() < 1e-14);
        close(ln_gamma(5.0), 24f64.ln(), 1e-13);
        close(ln_gamma(20.5), 40.831_500_974_530_8, 1e-13); // scipy.special.gammaln(20.5)
        close(ln_gamma(0.5), std::f64::consts::PI.sqrt().ln(), 1e-13);
    }

    #[test]
    fn f_tail_matches_scipy() {
        // scipy.stats.f.sf(4.2, 1, 11), f.sf(2.5, 2, 22), f.sf(10.0, 1, 3), f.sf(0.3, 3, 40)
        for (f, d1, d2, want) in [
            (4.2, 1.0, 11.0, SCIPY_F[0]),
            (2.5, 2.0, 22.0, SCIPY_F[1]),
            (10.0, 1.0, 3.0, SCIPY_F[2]),
            (0.3, 3.0, 40.0, SCIPY_F[3]),
        ] {
            close(f_sf(f, d1, d2), want, 1e-9);
        }
    }

    #[test]
    fn binomial_test_matches_scipy() {
        // scipy.stats.binomtest(k, n, p, alternative='two-sided').pvalue
        for ((k, n, p), want) in [(7, 30, 0.15), (0, 30, 0.15), (12, 20, 0.5), (29, 30, 0.6)]
            .into_iter()
            .zip(SCIPY_BINOM)
        {
            close(binom_test_two_sided(k, n, p), want, 1e-9);
        }
        assert_eq!(binom_test_two_sided(15, 30, 0.5), 1.0);
        assert_eq!(binom_pmf(0, 5, 0.0), 1.0);
    }

    #[test]
    fn repeated_measures_anova_matches_statsmodels() {
        // statsmodels.stats.anova.AnovaRM on this table (subject, level, value).
        let y = vec![
            vec![0.10, 0.40],
            vec![0.20, 0.35],
            vec![0.05, 0.50],
            vec![0.30, 0.30],
            vec![0.15, 0.45],
        ];
        let a = rm_anova(&y).unwrap();
        close(a.f, STATSMODELS_RM[0], 1e-9);
        assert_eq!((a.df_effect, a.df_error), (1.0, 4.0));
        close(a.p, STATSMODELS_RM[1], 1e-9);
        let three = vec![
            vec![3.0, 5.0, 4.0],
            vec![2.0, 6.0, 5.0],
            vec![4.0, 7.0, 4.0],
            vec![3.0, 5.0, 6.0],
        ];
        let b = rm_anova(&three).unwrap();
        close(b.f, STATSMODELS_RM[2], 1e-9);
        assert_eq!((b.df_effect, b.df_error), (2.0, 6.0));
        close(b.p, STATSMODELS_RM[3], 1e-9);
        assert!(rm_anova(&[vec![1.0, 2.0], vec![1.0, 2.0]]).is_none());
        assert!(rm_anova(&[vec![1.0, 2.0]]).is_none());
    }

    // Computed with SciPy 1.17.1 / statsmodels (scripts/study_stats_reference.py prints them).
    const SCIPY_F: [f64; 4] = [
        0.06504396830833853,
        0.10511097952893517,
        0.05078186628649377,
        0.8251829583499303,
    ];
    const SCIPY_BINOM: [f64; 4] = [
        0.2006098593888284,
        0.01728839479434434,
        0.5034446716308594,
        6.0671251836577095e-06,
    ];
    const STATSMODELS_RM: [f64; 4] = [
        9.846153846153847,
        0.034919706674539024,
        7.971428571428573,
        0.02044439315795897,
    ];

    #[test]
    fn mean_and_standard_error_match_hand_values() {
        let xs = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(mean(&xs), 2.5);
        // Sample variance 5/3, so SE = sqrt(5/3)/2.
        assert!((std_err(&xs) - (5.0f64 / 3.0).sqrt() / 2.0).abs() < 1e-12);
        assert_eq!(std_err(&[7.0]), 0.0);
        assert!(mean(&[]).is_nan());
    }

    #[test]
    fn moving_average_uses_the_trailing_window() {
        let ma = moving_average(&[2.0, 4.0, 6.0, 8.0], 2);
        assert_eq!(ma, vec![2.0, 3.0, 5.0, 7.0]);
    }

    #[test]
    fn band_cuts_to_the_shortest_series() {
        let b = band(&[vec![1.0, 3.0, 9.0], vec![3.0, 5.0]]);
        assert_eq!(b.len(), 2);
        assert_eq!(b[0].0, 2.0);
        assert_eq!(b[1], (4.0, 1.0));
    }

    /// Pinned to SciPy 1.x: `scipy.stats.ncf.sf(f, d1, d2, lam)` and `f.isf(0.05, 1, 11)`.
    #[test]
    fn the_noncentral_f_tail_matches_scipy() {
        for (f, d1, d2, lam, want) in [
            (4.0, 1.0, 11.0, 5.0, 0.6029879383906646),
            (5.987, 1.0, 5.0, 10.0, 0.7496445677388883),
            (2.5, 2.0, 20.0, 3.0, 0.4242915568583545),
            (10.0, 1.0, 3.0, 0.5, 0.08179761759606685),
            (4.96, 1.0, 10.0, 30.0, 0.998361816741606),
        ] {
            let got = ncf_sf(f, d1, d2, lam);
            assert!(
                (got - want).abs() < 1e-9 * want,
                "ncf.sf({f}, {d1}, {d2}, {lam}) = {got}, SciPy {want}"
            );
        }
        let crit = f_isf(0.05, 1.0, 11.0);
        assert!((crit - 4.844335674943617).abs() < 1e-9, "{crit}");
        assert_eq!(ncf_sf(3.0, 1.0, 10.0, 0.0), f_sf(3.0, 1.0, 10.0));
    }

    #[test]
    fn power_grows_with_participants_and_is_found() {
        // An effect of d_z = 1 seen in 12 participants: F = 12.
        let a = Anova {
            f: 12.0,
            df_effect: 1.0,
            df_error: 11.0,
            p: f_sf(12.0, 1.0, 11.0),
        };
        let p = |n| rm_anova_power(&a, 12, n, 0.05);
        assert!(
            p(4) < p(8) && p(8) < p(12) && p(12) < p(24),
            "{} {} {} {}",
            p(4),
            p(8),
            p(12),
            p(24)
        );
        // lambda = n d_z^2, so at n = 11 the power is ncf.sf(f.isf(.05, 1, 10), 1, 10, 11).
        let n = participants_for_power(&a, 12, 0.8, 0.05, 100).unwrap();
        assert!(p(n) >= 0.8 && p(n - 1) < 0.8);
        assert_eq!(
            participants_for_power(&Anova { f: 0.01, ..a }, 12, 0.8, 0.05, 50),
            None
        );
    }
}
