# Prints the lme4 fits pinned in crates/stats/tests/designs.rs (the mixed-effects logistic
# regression of the study analysis), on data both sides build from the same integer formula.
# Run: Rscript scripts/study_glmm_reference.R (Debian: apt-get install r-cran-lme4).
suppressMessages(library(lme4))
cat("lme4", as.character(packageVersion("lme4")), "\n")
# 12 participants, three conditions in the six orders of a Williams design for three, 10
# episodes a block; outcome from a hash of participant, episode, condition and position.
orders <- list(c(0, 1, 2), c(1, 2, 0), c(2, 0, 1), c(0, 2, 1), c(1, 0, 2), c(2, 1, 0))
rows <- list()
for (i in 0:11) {
  o <- orders[[i %% 6 + 1]]
  for (pos in 1:3) {
    cnd <- o[pos]
    for (e in 0:9) {
      h <- (i * 37 + e * 11 + cnd * 17 + pos * 5) %% 23
      th <- c(6, 10, 14)[cnd + 1] + (i %% 4) * 2 - 3
      rows[[length(rows) + 1]] <- data.frame(participant = i, condition = cnd, position = pos,
                                             y = as.integer(h < th))
    }
  }
}
d <- do.call(rbind, rows)
d$participant <- factor(d$participant)
d$condition <- factor(d$condition, levels = c(0, 1, 2))
for (q in c(1, 9)) {
  m <- glmer(y ~ condition + position + (1 | participant), data = d, family = binomial,
             nAGQ = q, control = glmerControl(optimizer = "bobyqa",
                                              optCtrl = list(maxfun = 1e5)))
  cf <- summary(m)$coefficients
  cat(sprintf("nAGQ %d: estimate = c(%s)\n", q, paste(sprintf("%.10f", cf[, 1]), collapse = ", ")))
  cat(sprintf("nAGQ %d: se = c(%s)\n", q, paste(sprintf("%.10f", cf[, 2]), collapse = ", ")))
  cat(sprintf("nAGQ %d: sigma = %.10f, logLik = %.10f\n", q,
              attr(VarCorr(m)$participant, "stddev"), as.numeric(logLik(m))))
  b <- fixef(m)[2:3]
  v <- as.matrix(vcov(m))[2:3, 2:3]
  cat(sprintf("nAGQ %d: Wald chi2 (condition) = %.10f\n", q, as.numeric(t(b) %*% solve(v) %*% b)))
}
cat("mean y =", mean(d$y), "\n")
