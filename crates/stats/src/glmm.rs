//! A mixed-effects logistic regression with one random intercept per group, fit by maximum
//! likelihood with adaptive Gauss-Hermite quadrature: the model lme4 fits with
//! `glmer(y ~ x + (1 | group), family = binomial, nAGQ = q)`, to which the tests pin it.
//!
//! Hand-written because no Rust crate fits a GLMM. The marginal likelihood of a group is the
//! integral over its intercept b ~ N(0, sigma^2); each integral is centred on the
//! conditional mode of b (Newton's method on a concave function) and scaled by the
//! conditional standard deviation, then summed over q Gauss-Hermite nodes (q = 1 is the
//! Laplace approximation). The fixed effects and sigma are found by damped Newton steps
//! on the log-likelihood with finite-difference derivatives, and the standard errors come
//! from the inverse of its Hessian at the optimum (what lme4's `vcov` reports, since the
//! fixed effects' block of the inverse does not depend on how sigma is parametrised). A
//! fit whose sigma runs to zero is lme4's "singular fit": sigma is reported as 0 and the
//! fixed effects are the plain logistic regression's.
//!
//! Contract: `x[i]` is episode i's row of the fixed-effects design (an intercept column
//! included by the caller), `y[i]` its outcome and `group[i]` its group. Errors, never a
//! silent number, when the design is rank deficient, an outcome never varies, or the
//! estimates diverge (a condition with no successes, say).

use statrs::distribution::{ContinuousCDF, Normal};

/// Why no model was fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GlmmError {
    #[error("no episodes, or rows of different lengths")]
    Shape,
    #[error("the outcome is the same in every episode")]
    Constant,
    #[error(
        "the estimates diverge (an outcome that never or always happens in some condition separates the data)"
    )]
    Separation,
    #[error("the design is rank deficient (a term is a combination of the others)")]
    Singular,
    #[error("the fit did not converge in {0} iterations")]
    NotConverged(usize),
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GlmmFit {
    /// Fixed effects, in the design's column order (log odds).
    pub beta: Vec<f64>,
    pub se: Vec<f64>,
    /// The fixed effects' covariance (the inverse of the negative Hessian's block).
    pub cov: Vec<Vec<f64>>,
    /// The random intercepts' standard deviation (0 at a singular fit).
    pub sigma: f64,
    pub log_likelihood: f64,
    pub n_agq: usize,
    pub groups: usize,
    pub iterations: usize,
}

/// Gauss-Hermite nodes and weights for the weight e^(-x^2), by Newton's method on the
/// orthonormal Hermite polynomials from the usual asymptotic first guesses.
pub fn gauss_hermite(q: usize) -> (Vec<f64>, Vec<f64>) {
    let mut x = vec![0.0; q];
    let mut w = vec![0.0; q];
    let nf = q as f64;
    let mut z: f64 = 0.0;
    for i in 0..q.div_ceil(2) {
        z = match i {
            0 => (2.0 * nf + 1.0).sqrt() - 1.855_75 * (2.0 * nf + 1.0).powf(-1.0 / 6.0),
            1 => z - 1.14 * nf.powf(0.426) / z,
            2 => 1.86 * z - 0.86 * x[0],
            3 => 1.91 * z - 0.91 * x[1],
            _ => 2.0 * z - x[i - 2],
        };
        let mut deriv = 0.0;
        for _ in 0..100 {
            let (mut p1, mut p2) = (std::f64::consts::PI.powf(-0.25), 0.0);
            for j in 1..=q {
                let p3 = p2;
                p2 = p1;
                p1 = z * (2.0 / j as f64).sqrt() * p2 - ((j as f64 - 1.0) / j as f64).sqrt() * p3;
            }
            deriv = (2.0 * nf).sqrt() * p2;
            let step = p1 / deriv;
            z -= step;
            if step.abs() <= 1e-15 * z.abs().max(1.0) {
                break;
            }
        }
        x[i] = z;
        x[q - 1 - i] = -z;
        w[i] = 2.0 / (deriv * deriv);
        w[q - 1 - i] = w[i];
    }
    if q % 2 == 1 {
        x[q / 2] = 0.0;
    }
    (x, w)
}

/// The episodes as binomial cells: episodes of one group with the same design row are one
/// cell of `trials` with `successes` (the same likelihood as the episodes one by one, far
/// fewer terms: a participant's block is one cell).
struct Problem {
    x: Vec<Vec<f64>>,
    successes: Vec<f64>,
    trials: Vec<f64>,
    groups: Vec<Vec<usize>>,
    nodes: (Vec<f64>, Vec<f64>),
}

fn log1p_exp(v: f64) -> f64 {
    if v > 0.0 {
        v + (-v).exp().ln_1p()
    } else {
        v.exp().ln_1p()
    }
}

impl Problem {
    fn new(x: &[Vec<f64>], y: &[bool], group: &[usize], n_agq: usize) -> Problem {
        let mut cells: std::collections::BTreeMap<(usize, Vec<u64>), usize> = Default::default();
        let mut p = Problem {
            x: Vec::new(),
            successes: Vec::new(),
            trials: Vec::new(),
            groups: Vec::new(),
            nodes: gauss_hermite(n_agq),
        };
        let mut group_of: std::collections::BTreeMap<usize, usize> = Default::default();
        for ((row, &yi), &g) in x.iter().zip(y).zip(group) {
            let key = (g, row.iter().map(|v| v.to_bits()).collect());
            let cell = *cells.entry(key).or_insert_with(|| {
                p.x.push(row.clone());
                p.successes.push(0.0);
                p.trials.push(0.0);
                let gi = *group_of.entry(g).or_insert_with(|| {
                    p.groups.push(Vec::new());
                    p.groups.len() - 1
                });
                p.groups[gi].push(p.x.len() - 1);
                p.x.len() - 1
            });
            p.trials[cell] += 1.0;
            p.successes[cell] += f64::from(u8::from(yi));
        }
        p
    }

    fn eta(&self, beta: &[f64], i: usize) -> f64 {
        self.x[i].iter().zip(beta).map(|(a, b)| a * b).sum()
    }

    /// log p(y | eta + b) summed over a group, with its first two derivatives in b.
    fn group_terms(&self, eta: &[(f64, f64, f64)], b: f64) -> (f64, f64, f64) {
        let (mut l, mut d1, mut d2) = (0.0, 0.0, 0.0);
        for &(e, s, n) in eta {
            let v = e + b;
            let mu = 1.0 / (1.0 + (-v).exp());
            l += s * v - n * log1p_exp(v);
            d1 += s - n * mu;
            d2 -= n * mu * (1.0 - mu);
        }
        (l, d1, d2)
    }

    /// The marginal log-likelihood at fixed effects `beta` and intercepts' standard
    /// deviation |sigma| (a function of sigma², so smooth through 0, where it is the plain
    /// logistic regression's: the optimiser can leave a boundary it would stick to on
    /// log sigma).
    fn log_likelihood(&self, beta: &[f64], sigma: f64) -> f64 {
        if sigma.abs() < SIGMA_ZERO {
            return self.glm_log_likelihood(beta);
        }
        let s2 = sigma * sigma;
        let (xs, ws) = &self.nodes;
        let mut total = 0.0;
        for g in &self.groups {
            let eta: Vec<(f64, f64, f64)> = g
                .iter()
                .map(|&i| (self.eta(beta, i), self.successes[i], self.trials[i]))
                .collect();
            let obj = |b: f64| {
                let (l, d1, d2) = self.group_terms(&eta, b);
                (l - b * b / (2.0 * s2), d1 - b / s2, d2 - 1.0 / s2)
            };
            let mut b = 0.0;
            let mut cur = obj(b);
            for _ in 0..100 {
                let mut step = -cur.1 / cur.2;
                let mut next = obj(b + step);
                while next.0 < cur.0 - 1e-12 && step.abs() > 1e-14 {
                    step /= 2.0;
                    next = obj(b + step);
                }
                b += step;
                cur = next;
                if step.abs() < 1e-11 {
                    break;
                }
            }
            let s = 1.0 / (-cur.2).sqrt();
            let terms: Vec<f64> = xs
                .iter()
                .zip(ws)
                .map(|(&xq, &wq)| {
                    let bq = b + std::f64::consts::SQRT_2 * s * xq;
                    wq.ln() + xq * xq + obj(bq).0
                })
                .collect();
            let top = terms.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let lse = top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln();
            total += lse + (std::f64::consts::SQRT_2 * s).ln()
                - 0.5 * (2.0 * std::f64::consts::PI * s2).ln();
        }
        total
    }

    /// The plain logistic regression's log-likelihood (sigma = 0).
    fn glm_log_likelihood(&self, beta: &[f64]) -> f64 {
        (0..self.x.len())
            .map(|i| {
                let v = self.eta(beta, i);
                self.successes[i] * v - self.trials[i] * log1p_exp(v)
            })
            .sum()
    }
}

/// Solves `a z = b` by Gaussian elimination with partial pivoting; `None` if singular.
fn solve(a: &[Vec<f64>], b: &[f64]) -> Option<Vec<f64>> {
    let n = b.len();
    let mut m: Vec<Vec<f64>> = a
        .iter()
        .zip(b)
        .map(|(r, v)| [r.clone(), vec![*v]].concat())
        .collect();
    let scale = a
        .iter()
        .flatten()
        .fold(0.0f64, |s, v| s.max(v.abs()))
        .max(1e-300);
    for c in 0..n {
        let p = (c..n).max_by(|&i, &j| m[i][c].abs().total_cmp(&m[j][c].abs()))?;
        if m[p][c].abs() <= 1e-12 * scale {
            return None;
        }
        m.swap(c, p);
        for r in 0..n {
            if r != c {
                let f = m[r][c] / m[c][c];
                let pivot = m[c].clone();
                for (v, p) in m[r][c..].iter_mut().zip(&pivot[c..]) {
                    *v -= f * p;
                }
            }
        }
    }
    Some((0..n).map(|i| m[i][n] / m[i][i]).collect())
}

fn inverse(a: &[Vec<f64>]) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let cols: Option<Vec<Vec<f64>>> = (0..n)
        .map(|j| {
            solve(
                a,
                &(0..n)
                    .map(|i| f64::from(u8::from(i == j)))
                    .collect::<Vec<_>>(),
            )
        })
        .collect();
    let cols = cols?;
    Some(
        (0..n)
            .map(|i| (0..n).map(|j| cols[j][i]).collect())
            .collect(),
    )
}

/// Gradient and Hessian of `f` at `p` by central differences.
fn derivatives(f: &dyn Fn(&[f64]) -> f64, p: &[f64]) -> (Vec<f64>, Vec<Vec<f64>>) {
    let n = p.len();
    let h: Vec<f64> = p.iter().map(|v| 1e-4 * v.abs().max(1.0)).collect();
    let at = |moves: &[(usize, f64)]| {
        let mut q = p.to_vec();
        for &(i, d) in moves {
            q[i] += d;
        }
        f(&q)
    };
    let f0 = f(p);
    let mut g = vec![0.0; n];
    let mut hess = vec![vec![0.0; n]; n];
    for i in 0..n {
        let (up, down) = (at(&[(i, h[i])]), at(&[(i, -h[i])]));
        g[i] = (up - down) / (2.0 * h[i]);
        hess[i][i] = (up - 2.0 * f0 + down) / (h[i] * h[i]);
        for j in 0..i {
            let v = (at(&[(i, h[i]), (j, h[j])])
                - at(&[(i, h[i]), (j, -h[j])])
                - at(&[(i, -h[i]), (j, h[j])])
                + at(&[(i, -h[i]), (j, -h[j])]))
                / (4.0 * h[i] * h[j]);
            hess[i][j] = v;
            hess[j][i] = v;
        }
    }
    (g, hess)
}

/// An optimum, the Hessian there and the iterations it took.
type Optimum = (Vec<f64>, Vec<Vec<f64>>, usize);

/// Maximises `f` from `start` by Newton steps damped as Levenberg and Marquardt damp them
/// (the Hessian shifted by lambda until the step goes uphill), stopping when the Newton
/// decrement g'(-H)^-1 g is below 1e-10 (the gain a further step could bring). Returns the
/// optimum, its Hessian and the iterations used.
fn maximise(
    f: &dyn Fn(&[f64]) -> f64,
    start: Vec<f64>,
    max_iter: usize,
) -> Result<Optimum, GlmmError> {
    let mut p = start;
    let mut value = f(&p);
    let mut lambda = 0.0f64;
    for it in 1..=max_iter {
        let (g, h) = derivatives(f, &p);
        let neg: Vec<Vec<f64>> = h.iter().map(|r| r.iter().map(|v| -v).collect()).collect();
        if let Some(d) = solve(&neg, &g) {
            let decrement: f64 = d.iter().zip(&g).map(|(a, b)| a * b).sum();
            if (0.0..1e-10).contains(&decrement) {
                return Ok((p, h, it));
            }
        }
        let scale = neg
            .iter()
            .enumerate()
            .fold(1e-8f64, |s, (i, r)| s.max(r[i].abs()));
        let mut moved = false;
        for _ in 0..60 {
            let shifted: Vec<Vec<f64>> = neg
                .iter()
                .enumerate()
                .map(|(i, r)| {
                    let mut r = r.clone();
                    r[i] += lambda * scale;
                    r
                })
                .collect();
            let step = solve(&shifted, &g)
                .filter(|d| d.iter().zip(&g).map(|(a, b)| a * b).sum::<f64>() > 0.0);
            if let Some(d) = step {
                let q: Vec<f64> = p.iter().zip(&d).map(|(a, d)| a + d).collect();
                let v = f(&q);
                if v.is_finite() && v >= value {
                    let size = d.iter().fold(0.0f64, |s, x| s.max(x.abs()));
                    p = q;
                    value = v;
                    lambda /= 10.0;
                    if lambda < 1e-12 {
                        lambda = 0.0;
                    }
                    moved = size > 0.0;
                    break;
                }
            }
            lambda = if lambda == 0.0 { 1e-6 } else { lambda * 10.0 };
            if lambda > 1e12 {
                break;
            }
        }
        if !moved {
            // Nowhere uphill within rounding: this is the optimum.
            let (_, h) = derivatives(f, &p);
            return Ok((p, h, it));
        }
        if p.iter().any(|v| v.abs() > 2.0 * DIVERGED) {
            return Err(GlmmError::Separation);
        }
    }
    // Still climbing after every iteration: towards infinity, or not at all.
    if p.iter().any(|v| v.abs() > DIVERGED) {
        Err(GlmmError::Separation)
    } else {
        Err(GlmmError::NotConverged(max_iter))
    }
}

/// Below this sigma the likelihood is the plain logistic regression's.
const SIGMA_ZERO: f64 = 1e-8;
/// An optimum with sigma below this is lme4's singular fit (reported as 0).
const SIGMA_SINGULAR: f64 = 1e-4;
/// Past this size a log-odds estimate means the data are separated.
const DIVERGED: f64 = 15.0;

/// Fits the model (see the module's contract) with `n_agq` quadrature nodes per group.
pub fn fit_logistic_glmm(
    x: &[Vec<f64>],
    y: &[bool],
    group: &[usize],
    n_agq: usize,
) -> Result<GlmmFit, GlmmError> {
    let p = x.first().map_or(0, Vec::len);
    if x.is_empty()
        || p == 0
        || y.len() != x.len()
        || group.len() != x.len()
        || x.iter().any(|r| r.len() != p)
        || n_agq == 0
    {
        return Err(GlmmError::Shape);
    }
    if y.iter().all(|&v| v == y[0]) {
        return Err(GlmmError::Constant);
    }
    // X'X must be invertible, else a term is not identified.
    let xtx: Vec<Vec<f64>> = (0..p)
        .map(|a| {
            (0..p)
                .map(|b| x.iter().map(|r| r[a] * r[b]).sum())
                .collect()
        })
        .collect();
    if inverse(&xtx).is_none() {
        return Err(GlmmError::Singular);
    }
    let prob = Problem::new(x, y, group, n_agq);
    let rate = y.iter().filter(|&&v| v).count() as f64 / y.len() as f64;
    // The plain logistic regression first (concave, quick), then the mixed model from its
    // estimates and a moderate sigma: far from the fixed effects' optimum the likelihood
    // rewards a large sigma, a slow road back.
    let mut start = vec![0.0; p];
    start[0] = (rate / (1.0 - rate)).ln();
    let glm = |q: &[f64]| prob.glm_log_likelihood(q);
    let (beta0, _, glm_iterations) = maximise(&glm, start, 100)?;
    let mixed = |q: &[f64]| prob.log_likelihood(&q[..p], q[p]);
    let (mut opt, mut hess, mut iterations) = maximise(&mixed, [beta0, vec![0.5]].concat(), 100)?;
    iterations += glm_iterations;
    let singular = opt[p].abs() < SIGMA_SINGULAR;
    if singular {
        let (b, h, it) = maximise(&glm, opt[..p].to_vec(), 100)?;
        opt = [b, vec![0.0]].concat();
        hess = h;
        iterations += it;
    }
    if opt[..p].iter().any(|v| v.abs() > DIVERGED) {
        return Err(GlmmError::Separation);
    }
    let neg: Vec<Vec<f64>> = hess
        .iter()
        .map(|r| r.iter().map(|v| -v).collect())
        .collect();
    let cov = inverse(&neg).ok_or(GlmmError::Singular)?;
    let cov: Vec<Vec<f64>> = cov[..p].iter().map(|r| r[..p].to_vec()).collect();
    let se: Vec<f64> = (0..p).map(|i| cov[i][i].sqrt()).collect();
    if se.iter().any(|s| !s.is_finite()) {
        return Err(GlmmError::Separation);
    }
    let log_likelihood = prob.log_likelihood(&opt[..p], opt[p]);
    Ok(GlmmFit {
        beta: opt[..p].to_vec(),
        se,
        cov,
        sigma: opt[p].abs(),
        log_likelihood,
        n_agq,
        groups: prob.groups.len(),
        iterations,
    })
}

/// One fixed effect as a researcher reads it: the Wald z-test and the 95% Wald interval,
/// on the odds-ratio scale.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Term {
    pub term: String,
    pub estimate: f64,
    pub se: f64,
    pub z: f64,
    pub p: f64,
    pub odds_ratio: f64,
    pub ci_low: f64,
    pub ci_high: f64,
}

/// The fit's fixed effects as [`Term`]s named by `names` (the design's columns).
pub fn wald_terms(fit: &GlmmFit, names: &[String]) -> Vec<Term> {
    let normal = Normal::new(0.0, 1.0).expect("the standard normal");
    let crit = normal.inverse_cdf(0.975);
    fit.beta
        .iter()
        .zip(&fit.se)
        .zip(names)
        .map(|((&b, &s), name)| Term {
            term: name.clone(),
            estimate: b,
            se: s,
            z: b / s,
            p: 2.0 * normal.sf((b / s).abs()),
            odds_ratio: b.exp(),
            ci_low: (b - crit * s).exp(),
            ci_high: (b + crit * s).exp(),
        })
        .collect()
}

/// The joint Wald test that the fixed effects `terms` (indices) are all zero: chi-square
/// with as many degrees of freedom as terms (car's `Anova(type = 2)` for a factor entered
/// once). `(chi2, df, p)`; `None` if their covariance is singular.
pub fn wald_joint(fit: &GlmmFit, terms: &[usize]) -> Option<(f64, f64, f64)> {
    let v: Vec<Vec<f64>> = terms
        .iter()
        .map(|&i| terms.iter().map(|&j| fit.cov[i][j]).collect())
        .collect();
    let b: Vec<f64> = terms.iter().map(|&i| fit.beta[i]).collect();
    let z = solve(&v, &b)?;
    let chi2: f64 = z.iter().zip(&b).map(|(a, b)| a * b).sum();
    let df = terms.len() as f64;
    Some((chi2, df, super::within::chi2_sf(chi2, df)))
}
