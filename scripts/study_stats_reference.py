"""Prints the reference values pinned in crates/study/crates/stats/src/lib.rs, computed with SciPy and
statsmodels (independently of the Rust code). Run: python scripts/study_stats_reference.py"""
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
