"""Prints the reference values pinned in crates/stats (src/lib.rs and tests/designs.rs), computed with
SciPy, statsmodels and pingouin 0.7 (independently of the Rust code).
Run: python scripts/study_stats_reference.py (with pip install pingouin statsmodels)."""
import pandas as pd
import scipy
from scipy import special, stats
from statsmodels.stats.anova import AnovaRM

print("scipy", scipy.__version__)
print("gammaln(20.5) =", repr(special.gammaln(20.5)))
print("SCIPY_F =", [repr(stats.f.sf(f, a, b)) for f, a, b in
                    [(4.2, 1, 11), (2.5, 2, 22), (10.0, 1, 3), (0.3, 3, 40)]])
print("SCIPY_BINOM =", [repr(stats.binomtest(k, n, p, alternative="two-sided").pvalue)
                        for k, n, p in [(7, 30, 0.15), (0, 30, 0.15), (12, 20, 0.5), (29, 30, 0.6)]])


def rm(table):
    rows = [(s, l, v) for s, r in enumerate(table) for l, v in enumerate(r)]
    df = pd.DataFrame(rows, columns=["subject", "level", "value"])
    res = AnovaRM(df, "value", "subject", within=["level"]).fit().anova_table
    return res["F Value"].iloc[0], res["Num DF"].iloc[0], res["Den DF"].iloc[0], res["Pr > F"].iloc[0]


two = rm([[0.10, 0.40], [0.20, 0.35], [0.05, 0.50], [0.30, 0.30], [0.15, 0.45]])
three = rm([[3, 5, 4], [2, 6, 5], [4, 7, 4], [3, 5, 6]])
print("two levels (F, df1, df2, p) =", [repr(x) for x in two])
print("three levels (F, df1, df2, p) =", [repr(x) for x in three])
print("STATSMODELS_RM =", [repr(two[0]), repr(two[3]), repr(three[0]), repr(three[3])])

# k conditions: pingouin 0.7 (rm_anova with corrections, pairwise tests with Holm, Friedman,
# Wilcoxon), pinned in crates/stats/tests/designs.rs.
import numpy as np
import pingouin as pg
from scipy import optimize

print("pingouin", pg.__version__)
K3 = [[0.10, 0.40, 0.55], [0.20, 0.35, 0.30], [0.05, 0.50, 0.60], [0.30, 0.30, 0.45],
      [0.15, 0.45, 0.70], [0.25, 0.20, 0.35], [0.00, 0.60, 0.40], [0.10, 0.25, 0.80]]
K4 = [[3, 5, 4, 8], [2, 6, 5, 5], [4, 7, 4, 9], [3, 5, 6, 4], [5, 9, 7, 8], [1, 4, 2, 9]]


def long(table):
    rows = [(s, f"c{l}", v) for s, r in enumerate(table) for l, v in enumerate(r)]
    return pd.DataFrame(rows, columns=["subject", "level", "value"])


def rm_k(name, table):
    df = long(table)
    a = pg.rm_anova(df, dv="value", within="level", subject="subject", correction=True,
                    effsize="np2", detailed=False)
    hf = pg.epsilon(df, dv="value", within="level", subject="subject", correction="hf")
    spher = pg.sphericity(df, dv="value", within="level", subject="subject")
    f, d1, d2 = a["F"].iloc[0], a["ddof1"].iloc[0], a["ddof2"].iloc[0]
    p_hf = stats.f.sf(f, d1 * hf, d2 * hf)

    # The partial eta squared's interval: noncentralities putting F at 97.5% and 2.5%.
    def lam(tail):
        if stats.ncf.sf(f, d1, d2, 1e-12) >= tail:
            return 0.0
        return optimize.brentq(lambda l: stats.ncf.sf(f, d1, d2, l) - tail, 1e-12, 1e4,
                               xtol=1e-14, rtol=1e-14)
    ci = [lam(0.025) / (lam(0.025) + d2), lam(0.975) / (lam(0.975) + d2)]
    print(f"{name} rm_anova: F, p, p_gg, eps_gg, eps_hf, p_hf, np2, np2_lo, np2_hi =",
          [repr(float(v)) for v in [f, a["p_unc"].iloc[0], a["p_GG_corr"].iloc[0],
                                    a["eps"].iloc[0], hf, p_hf, a["np2"].iloc[0], *ci]])
    print(f"{name} sphericity: W, chi2, dof, p =", [repr(float(v)) for v in spher[1:]])
    pw = pg.pairwise_tests(df, dv="value", within="level", subject="subject", padjust="holm")
    print(f"{name} pairwise: (A, B, T, p_unc, p_corr) =",
          [(r.A, r.B, repr(r.T), repr(r.p_unc), repr(r.p_corr)) for r in pw.itertuples()])
    fr = pg.friedman(df, dv="value", within="level", subject="subject")
    print(f"{name} friedman: Q, p, W =",
          [repr(float(fr[c].iloc[0])) for c in ["Q", "p_unc", "W"]])


rm_k("K3", K3)
rm_k("K4", K4)
a, b = np.array(K3)[:, 0], np.array(K3)[:, 2]
t = pg.ttest(a, b, paired=True)
d = a - b
dz = d.mean() / d.std(ddof=1)
ci = stats.ttest_rel(a, b).confidence_interval(0.95)  # pingouin rounds its CI95 to 2 places
print("K3 c0-c2 ttest: T, p, ci_lo, ci_hi =", [repr(float(t["T"].iloc[0])), repr(float(t["p_val"].iloc[0])),
      repr(float(ci.low)), repr(float(ci.high))])
print("K3 c0-c2 dz, ci =", repr(dz), [repr(float(v)) for v in
      pg.compute_esci(stat=dz, nx=len(d), ny=len(d), paired=True, eftype="cohen", decimals=15)])
WIL = {
    "exact": ([1.5, 2.7, 3.1, 4.9, 5.2, 6.8, 7.7], [1.1, 3.5, 2.0, 3.8, 5.0, 4.1, 4.4]),
    "ties_small": ([3, 5, 4, 6, 2, 5, 7, 4, 6, 3], [2, 5, 2, 4, 3, 3, 5, 4, 3, 1]),
    "ties_large": ([3, 5, 4, 6, 2, 5, 7, 4, 6, 3, 5, 6, 2, 7, 4, 5],
                   [2, 5, 2, 4, 3, 3, 5, 4, 3, 1, 4, 4, 3, 5, 4, 2]),
    "rates": ([0.1, 0.3, 0.0, 0.2, 0.4, 0.1, 0.3, 0.2, 0.0, 0.5, 0.1, 0.3],
              [0.4, 0.3, 0.2, 0.5, 0.4, 0.6, 0.2, 0.5, 0.3, 0.6, 0.4, 0.7]),
}
for k, (x, y) in WIL.items():
    w = pg.wilcoxon(x, y)
    print(f"wilcoxon {k}: W, p =", [repr(float(w["W_val"].iloc[0])), repr(float(w["p_val"].iloc[0]))])
