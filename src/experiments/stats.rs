//! Small summaries over seeds and episodes: means, standard errors, moving averages.
//!
//! Contract: pure functions on slices; an empty input gives NaN rather than a panic, and a
//! single value has a standard error of zero.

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

#[cfg(test)]
mod tests {
    use super::*;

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
}
