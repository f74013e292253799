"""Recomputes the k-condition statistics of an `sa analyze` analysis.json with SciPy and
statsmodels (pingouin's own building blocks: its rm_anova's F, its pairwise_tests' paired
t with Holm's adjustment, its friedman with the tie correction, its wilcoxon) from the
per-participant rates the file holds, and exits non-zero if any differs by more than 1e-6.
Run: python scripts/check_design_stats.py OUT/analysis.json (tests/study_design.rs does)."""
import json
import sys
from itertools import combinations

import numpy as np
import pandas as pd
from scipy import stats
from statsmodels.stats.anova import AnovaRM
from statsmodels.stats.multitest import multipletests

TOL = 1e-6
failures = []


def same(what, ours, theirs):
    if ours is None or not np.isclose(ours, theirs, rtol=TOL, atol=TOL):
        failures.append(f"{what}: sa {ours}, SciPy/statsmodels {theirs}")


checked = 0
for a in json.load(open(sys.argv[1])):
    conditions = a["compared"]
    if a["no_test"] is not None:
        continue
    rates = {}
    for r in a["rates"]:
        n = max(r["episodes"], 1)
        rates[(r["participant"], r["condition"])] = (r["successes"] / n, r["crashes"] / n)
    people = [p for p in a["participants"] if all((p, c) in rates for c in conditions)]
    for m, measure in enumerate(["success", "crash"]):
        table = np.array([[rates[(p, c)][m] for c in conditions] for p in people])
        mine = next((x for x in a["anova_k"] if x["measure"] == measure), None)
        if mine is not None:
            df = pd.DataFrame([(i, c, table[i, j]) for i in range(len(people))
                               for j, c in enumerate(conditions)], columns=["s", "c", "v"])
            res = AnovaRM(df, "v", "s", within=["c"]).fit().anova_table
            same(f"{measure} F", mine["F"], res["F Value"].iloc[0])
            same(f"{measure} p", mine["p"], res["Pr > F"].iloc[0])
            if len(people) >= 3 and mine["friedman_p"] is not None:
                fr = stats.friedmanchisquare(*table.T)
                same(f"{measure} Friedman Q", mine["friedman_q"], fr.statistic)
                same(f"{measure} Friedman p", mine["friedman_p"], fr.pvalue)
        pairs = [c for c in a["contrasts"] if c["measure"] == measure]
        tests = []
        for i, j in combinations(range(len(conditions)), 2):
            d = table[:, i] - table[:, j]
            if np.std(d) == 0:
                continue
            t = stats.ttest_rel(table[:, i], table[:, j])
            tests.append((conditions[i], conditions[j], t.statistic, t.pvalue,
                          stats.wilcoxon(table[:, i], table[:, j], correction=True)
                          if np.any(d != 0) else None))
        holm = multipletests([t[3] for t in tests], method="holm")[1]
        w_holm = multipletests([t[4].pvalue for t in tests], method="holm")[1]
        if len(pairs) != len(tests):
            failures.append(f"{measure}: {len(pairs)} contrasts, {len(tests)} pairs with variance")
        for (ca, cb, tt, p, w), ph, wh in zip(tests, holm, w_holm):
            c = next(c for c in pairs if c["a"] == ca and c["b"] == cb)
            same(f"{measure} {ca}-{cb} t", c["t"], tt)
            same(f"{measure} {ca}-{cb} p", c["p"], p)
            same(f"{measure} {ca}-{cb} p_holm", c["p_holm"], ph)
            same(f"{measure} {ca}-{cb} Wilcoxon p", c["wilcoxon_p"], w.pvalue)
            same(f"{measure} {ca}-{cb} Wilcoxon p_holm", c["wilcoxon_p_holm"], wh)
            checked += 1
for f in failures:
    print(f, file=sys.stderr)
print(f"{checked} contrasts checked against SciPy and statsmodels, {len(failures)} differences")
sys.exit(1 if failures or checked == 0 else 0)
