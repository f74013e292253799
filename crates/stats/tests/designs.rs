//! The k-condition statistics pinned to pingouin 0.7 / SciPy 1.17 and the mixed model to
//! lme4 1.1-31: the values below are what `scripts/study_stats_reference.py` and
//! `scripts/study_glmm_reference.R` print for the same data.

use sa_stats::{
    WilcoxonMethod, fit_logistic_glmm, friedman, glmm::gauss_hermite, holm, paired_t, rm_anova_k,
    wald_terms, wilcoxon,
};

fn close(a: f64, b: f64, rel: f64) {
    assert!(
        (a - b).abs() <= rel * b.abs().max(1e-12),
        "{a} vs {b} (relative {})",
        (a - b).abs() / b.abs()
    );
}

fn k3() -> Vec<Vec<f64>> {
    vec![
        vec![0.10, 0.40, 0.55],
        vec![0.20, 0.35, 0.30],
        vec![0.05, 0.50, 0.60],
        vec![0.30, 0.30, 0.45],
        vec![0.15, 0.45, 0.70],
        vec![0.25, 0.20, 0.35],
        vec![0.00, 0.60, 0.40],
        vec![0.10, 0.25, 0.80],
    ]
}

fn k4() -> Vec<Vec<f64>> {
    [
        [3, 5, 4, 8],
        [2, 6, 5, 5],
        [4, 7, 4, 9],
        [3, 5, 6, 4],
        [5, 9, 7, 8],
        [1, 4, 2, 9],
    ]
    .iter()
    .map(|r| r.iter().map(|&v| f64::from(v)).collect())
    .collect()
}

/// pingouin `rm_anova(correction=True, effsize="np2")`, `epsilon(correction="hf")`,
/// `sphericity`; the interval from SciPy's `ncf.sf` and `brentq`.
#[test]
fn the_k_condition_anova_matches_pingouin() {
    for (y, want, spher) in [
        (
            k3(),
            [
                11.544152744630066,
                0.001092036889442023,
                0.001120264938589792,
                0.994488313865884,
                1.0,
                0.001092036889442023,
                0.6225225225225224,
                0.20996105109115307,
                0.7927329946141929,
            ],
            [
                0.9944577668160925,
                0.03334589004531807,
                2.0,
                0.9834652792571051,
            ],
        ),
        (
            k4(),
            [
                8.265792610250296,
                0.0017562202744577091,
                0.02361564322499785,
                0.41670203703736586,
                0.4889593172198531,
                0.01695282501139417,
                0.6230907457322551,
                0.19730626428528608,
                0.7860264949062495,
            ],
            [
                0.05716894641709799,
                10.652048684952678,
                5.0,
                0.06693938688129612,
            ],
        ),
    ] {
        let a = rm_anova_k(&y).unwrap();
        let got = [
            a.f,
            a.p,
            a.p_gg,
            a.epsilon_gg,
            a.epsilon_hf,
            a.p_hf,
            a.np2,
            sa_stats::np2_interval(&a)[0],
            sa_stats::np2_interval(&a)[1],
        ];
        for (g, w) in got.iter().zip(want) {
            close(*g, w, 1e-8);
        }
        let s = a.sphericity.unwrap();
        for (g, w) in [s.w, s.chi2, s.df, s.p].iter().zip(spher) {
            close(*g, w, 1e-8);
        }
    }
    // Two conditions: sphericity holds by construction, the paper's F(1, n - 1).
    let two: Vec<Vec<f64>> = k3().iter().map(|r| r[..2].to_vec()).collect();
    let a = rm_anova_k(&two).unwrap();
    assert_eq!(
        (a.epsilon_gg, a.df1, a.df2, a.sphericity),
        (1.0, 1.0, 7.0, None)
    );
    assert_eq!(a.p, a.p_gg);
}

/// pingouin `pairwise_tests(padjust="holm")`.
#[test]
fn pairwise_t_tests_with_holm_match_pingouin() {
    for (y, want) in [
        (
            k3(),
            vec![
                (
                    -3.0536409820462644,
                    0.018488179976165173,
                    0.03697635995233035,
                ),
                (
                    -4.582575694955841,
                    0.002535996080258101,
                    0.007607988240774303,
                ),
                (
                    -1.7810908579280162,
                    0.11810644669685084,
                    0.11810644669685084,
                ),
            ],
        ),
        (
            k4(),
            vec![
                (
                    -8.215838362577493,
                    0.00043497743126479104,
                    0.0026098645875887463,
                ),
                (
                    -3.3709993123162105,
                    0.019868051523379414,
                    0.07947220609351766,
                ),
                (
                    -4.250127505737787,
                    0.008090820923120004,
                    0.04045410461560002,
                ),
                (2.3904572186687876, 0.062352416002150406, 0.1870572480064512),
                (-1.1151927287850407, 0.3154787693010857, 0.3154787693010857),
                (
                    -1.8057877962865378,
                    0.13077953820384727,
                    0.26155907640769455,
                ),
            ],
        ),
    ] {
        let k = y[0].len();
        let col = |j: usize| y.iter().map(|r| r[j]).collect::<Vec<f64>>();
        let tests: Vec<_> = (0..k)
            .flat_map(|a| (a + 1..k).map(move |b| (a, b)))
            .map(|(a, b)| paired_t(&col(a), &col(b)).unwrap())
            .collect();
        let adjusted = holm(&tests.iter().map(|t| t.p).collect::<Vec<_>>());
        for ((t, p_holm), (wt, wp, wh)) in tests.iter().zip(&adjusted).zip(want) {
            close(t.t, wt, 1e-9);
            close(t.p, wp, 1e-8);
            close(*p_holm, wh, 1e-8);
        }
    }
    // scipy.stats.ttest_rel(...).confidence_interval(); pingouin compute_esci(paired=True).
    let y = k3();
    let col = |j: usize| y.iter().map(|r| r[j]).collect::<Vec<f64>>();
    let t = paired_t(&col(0), &col(2)).unwrap();
    close(t.ci[0], -0.5685012432687899, 1e-9);
    close(t.ci[1], -0.1814987567312101, 1e-9);
    close(t.dz, -1.620185174601965, 1e-12);
    close(t.dz_ci[0], -2.891514358760613, 1e-9);
    close(t.dz_ci[1], -0.348855990443317, 1e-9);
    assert!(
        paired_t(&[1.0, 2.0], &[0.0, 1.0]).is_none(),
        "no variance, no t"
    );
    assert!(holm(&[f64::NAN, 0.01])[0].is_nan());
    assert_eq!(holm(&[0.01, 0.04, 0.03]), vec![0.03, 0.06, 0.06]);
}

/// pingouin `friedman` (chi-square, ties corrected) and `wilcoxon` (SciPy's, continuity
/// corrected), each of SciPy's three methods.
#[test]
fn rank_tests_match_pingouin() {
    for (y, want) in [
        (
            k3(),
            [10.129032258064516, 0.006316966760243909, 0.6330645161290323],
        ),
        (
            k4(),
            [
                12.258620689655173,
                0.0065477581276473405,
                0.6810344827586207,
            ],
        ),
    ] {
        let f = friedman(&y).unwrap();
        close(f.q, want[0], 1e-10);
        close(f.p, want[1], 1e-9);
        close(f.w, want[2], 1e-10);
    }
    let ints = |v: &[i32]| v.iter().map(|&x| f64::from(x)).collect::<Vec<f64>>();
    for case in [
        (
            vec![1.5, 2.7, 3.1, 4.9, 5.2, 6.8, 7.7],
            vec![1.1, 3.5, 2.0, 3.8, 5.0, 4.1, 4.4],
            3.0,
            0.078125,
            WilcoxonMethod::Exact,
        ),
        (
            ints(&[3, 5, 4, 6, 2, 5, 7, 4, 6, 3]),
            ints(&[2, 5, 2, 4, 3, 3, 5, 4, 3, 1]),
            1.5,
            0.0234375,
            WilcoxonMethod::Permutation,
        ),
        (
            ints(&[3, 5, 4, 6, 2, 5, 7, 4, 6, 3, 5, 6, 2, 7, 4, 5]),
            ints(&[2, 5, 2, 4, 3, 3, 5, 4, 3, 1, 4, 4, 3, 5, 4, 2]),
            5.0,
            0.004311636641407966,
            WilcoxonMethod::Normal,
        ),
        (
            vec![0.1, 0.3, 0.0, 0.2, 0.4, 0.1, 0.3, 0.2, 0.0, 0.5, 0.1, 0.3],
            vec![0.4, 0.3, 0.2, 0.5, 0.4, 0.6, 0.2, 0.5, 0.3, 0.6, 0.4, 0.7],
            1.5,
            0.005859375,
            WilcoxonMethod::Permutation,
        ),
    ] {
        let (a, b, w, p, method) = case;
        let got = wilcoxon(&a, &b).unwrap();
        assert_eq!(got.method, method);
        close(got.w, w, 1e-12);
        close(got.p, p, 1e-9);
    }
    assert!(wilcoxon(&[1.0, 2.0], &[1.0, 2.0]).is_none());
    assert!(friedman(&[vec![1.0, 1.0], vec![2.0, 2.0], vec![3.0, 3.0]]).is_none());
}

#[test]
fn gauss_hermite_rules_integrate_polynomials() {
    let pi_sqrt = std::f64::consts::PI.sqrt();
    for q in [1, 2, 3, 7, 9, 10, 20] {
        let (x, w) = gauss_hermite(q);
        let moment = |k: i32| x.iter().zip(&w).map(|(x, w)| w * x.powi(k)).sum::<f64>();
        close(moment(0), pi_sqrt, 1e-12);
        if q >= 2 {
            close(moment(2), pi_sqrt / 2.0, 1e-12);
        }
        if q >= 3 {
            close(moment(4), 3.0 * pi_sqrt / 4.0, 1e-11);
        }
        assert!(moment(1).abs() < 1e-12);
    }
    let (x, _) = gauss_hermite(3);
    close(x[0], 1.5f64.sqrt(), 1e-13);
}

/// The data of `scripts/study_glmm_reference.R`: 12 participants, three conditions in a
/// Williams design's six orders, 10 episodes a block.
fn glmm_data() -> (Vec<Vec<f64>>, Vec<bool>, Vec<usize>) {
    let orders = [
        [0, 1, 2],
        [1, 2, 0],
        [2, 0, 1],
        [0, 2, 1],
        [1, 0, 2],
        [2, 1, 0],
    ];
    let (mut x, mut y, mut g) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..12i64 {
        for pos in 1..=3i64 {
            let c = orders[(i % 6) as usize][(pos - 1) as usize];
            for e in 0..10i64 {
                let h = (i * 37 + e * 11 + c * 17 + pos * 5) % 23;
                let th = [6, 10, 14][c as usize] + (i % 4) * 2 - 3;
                x.push(vec![
                    1.0,
                    f64::from(u8::from(c == 1)),
                    f64::from(u8::from(c == 2)),
                    pos as f64,
                ]);
                y.push(h < th);
                g.push(i as usize);
            }
        }
    }
    (x, y, g)
}

/// lme4 1.1-31 `glmer(y ~ condition + position + (1 | participant), binomial, nAGQ = q)`.
#[test]
fn the_mixed_logistic_model_matches_lme4() {
    let (x, y, g) = glmm_data();
    for (q, beta, se, sigma, loglik, wald) in [
        (
            1,
            [-1.3688521001, 0.7483457866, 1.3822779566, 0.2217729938],
            [0.3662755250, 0.2780176821, 0.2818406814, 0.1363114385],
            0.3834050391,
            -232.5500543136,
            24.0551489133,
        ),
        (
            9,
            [-1.3689269525, 0.7483778853, 1.3823009612, 0.2217585538],
            [0.3666165474, 0.2781054209, 0.2818926926, 0.1363184277],
            0.3863552102,
            -232.5291085536,
            24.0469696033,
        ),
    ] {
        let fit = fit_logistic_glmm(&x, &y, &g, q).unwrap();
        for (a, b) in fit.beta.iter().zip(beta) {
            assert!((a - b).abs() < 1e-3, "nAGQ {q}: estimate {a} vs lme4 {b}");
        }
        for (a, b) in fit.se.iter().zip(se) {
            assert!((a - b).abs() < 1e-3, "nAGQ {q}: se {a} vs lme4 {b}");
        }
        assert!((fit.sigma - sigma).abs() < 1e-3, "{} vs {sigma}", fit.sigma);
        assert!(
            (fit.log_likelihood - loglik).abs() < 1e-4,
            "{}",
            fit.log_likelihood
        );
        let (chi2, df, _) = sa_stats::wald_joint(&fit, &[1, 2]).unwrap();
        assert!(
            (chi2 - wald).abs() < 1e-3 * wald && df == 2.0,
            "{chi2} vs lme4 {wald}"
        );
        let names: Vec<String> = ["(Intercept)", "c1", "c2", "position"]
            .map(String::from)
            .to_vec();
        let terms = wald_terms(&fit, &names);
        let t = &terms[2];
        close(t.odds_ratio, t.estimate.exp(), 1e-12);
        assert!(t.ci_low < t.odds_ratio && t.odds_ratio < t.ci_high);
    }
}

#[test]
fn a_condition_that_never_succeeds_is_named_not_fit() {
    let (x, mut y, _) = glmm_data();
    for (row, v) in x.iter().zip(y.iter_mut()) {
        if row[2] == 1.0 {
            *v = false;
        }
    }
    let g: Vec<usize> = (0..x.len()).map(|i| i / 30).collect();
    assert_eq!(
        fit_logistic_glmm(&x, &y, &g, 9),
        Err(sa_stats::GlmmError::Separation)
    );
    let constant = vec![false; x.len()];
    assert_eq!(
        fit_logistic_glmm(&x, &constant, &g, 9),
        Err(sa_stats::GlmmError::Constant)
    );
    let dup: Vec<Vec<f64>> = x.iter().map(|r| vec![r[0], r[1], r[1]]).collect();
    assert_eq!(
        fit_logistic_glmm(&dup, &y, &g, 1),
        Err(sa_stats::GlmmError::Singular)
    );
}
