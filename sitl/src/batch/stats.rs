//! The statistics of a batch report: order-statistic quantiles of a sample and the exact
//! (Clopper-Pearson) upper confidence bound on a probability from `k` events in `n` runs.
//!
//! Pure functions of numbers; no I/O. [`crate::batch::report`] applies them to the rows.

/// The `p`-quantile of `sorted` (ascending, finite) as an order statistic: the smallest
/// value with at least a fraction `p` of the sample at or below it (nearest rank,
/// `x[ceil(p n) - 1]`), so that every quantile reported is one of the runs. `None` for an
/// empty sample; `p` is clamped to [0, 1] (0 gives the minimum).
pub fn quantile_sorted(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let n = sorted.len();
    let rank = (p.clamp(0.0, 1.0) * n as f64).ceil() as usize;
    Some(sorted[rank.clamp(1, n) - 1])
}

/// `ln P(X <= k)` for `X ~ Binomial(n, p)`, summed in log space (no underflow for the
/// n = 10 000 of the largest batch).
fn ln_binomial_cdf(k: u64, n: u64, p: f64) -> f64 {
    if p <= 0.0 {
        return 0.0;
    }
    if p >= 1.0 {
        return if k >= n { 0.0 } else { f64::NEG_INFINITY };
    }
    let (lp, lq) = (p.ln(), (-p).ln_1p());
    // ln of term i = ln C(n, i) + i ln p + (n - i) ln q, built up term by term.
    let mut ln_term = n as f64 * lq;
    let mut terms = Vec::with_capacity(k as usize + 1);
    terms.push(ln_term);
    for i in 0..k.min(n) {
        ln_term += ((n - i) as f64).ln() - ((i + 1) as f64).ln() + lp - lq;
        terms.push(ln_term);
    }
    let top = terms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    top + terms.iter().map(|t| (t - top).exp()).sum::<f64>().ln()
}

/// The exact one-sided upper confidence bound at `confidence` (e.g. 0.95) on the
/// probability of an event seen `k` times in `n` independent runs (Clopper-Pearson): the
/// `p` at which seeing `k` or fewer has probability `1 - confidence`. With `k = 0` it is
/// `1 - (1 - confidence)^(1/n)` (0.30 % for 0 of 1000 at 95 %); with `k = n`, 1. `None`
/// for `n = 0`, `k > n` or a confidence outside (0, 1).
pub fn clopper_pearson_upper(k: u64, n: u64, confidence: f64) -> Option<f64> {
    if n == 0 || k > n || !(confidence > 0.0 && confidence < 1.0) {
        return None;
    }
    if k == n {
        return Some(1.0);
    }
    let alpha = 1.0 - confidence;
    if k == 0 {
        return Some(1.0 - alpha.powf(1.0 / n as f64));
    }
    // P(X <= k) falls monotonically with p: bisect for the p where it equals alpha.
    let target = alpha.ln();
    let (mut lo, mut hi) = (k as f64 / n as f64, 1.0);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if ln_binomial_cdf(k, n, mid) > target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles_are_order_statistics_of_the_sample() {
        let x: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile_sorted(&x, 0.0), Some(1.0));
        assert_eq!(quantile_sorted(&x, 0.5), Some(50.0));
        assert_eq!(quantile_sorted(&x, 0.95), Some(95.0));
        assert_eq!(quantile_sorted(&x, 0.99), Some(99.0));
        assert_eq!(quantile_sorted(&x, 1.0), Some(100.0));
        // Between ranks: the next order statistic up, never an interpolation.
        assert_eq!(quantile_sorted(&[1.0, 2.0, 3.0], 0.5), Some(2.0));
        assert_eq!(quantile_sorted(&[1.0, 2.0], 0.5), Some(1.0));
        assert_eq!(quantile_sorted(&[1.0, 2.0], 0.51), Some(2.0));
        assert_eq!(quantile_sorted(&[], 0.5), None);
    }

    #[test]
    fn zero_of_n_gives_the_closed_form_bound() {
        let b = clopper_pearson_upper(0, 1000, 0.95).unwrap();
        assert!((b - (1.0 - 0.05f64.powf(1.0 / 1000.0))).abs() < 1e-15);
        assert!((b - 0.002_991).abs() < 1e-6, "{b}");
    }

    #[test]
    fn one_of_ten_matches_the_tabulated_exact_bound() {
        // Clopper-Pearson one-sided 95 % upper limit for 1 of 10: 0.3942.
        let b = clopper_pearson_upper(1, 10, 0.95).unwrap();
        assert!((b - 0.3942).abs() < 1e-4, "{b}");
    }

    #[test]
    fn the_bound_is_where_k_or_fewer_has_probability_alpha() {
        for (k, n) in [(3u64, 20u64), (15, 1000), (500, 1000), (9_000, 10_000)] {
            let b = clopper_pearson_upper(k, n, 0.95).unwrap();
            assert!(b > k as f64 / n as f64, "{k}/{n}: {b}");
            let p = ln_binomial_cdf(k, n, b).exp();
            assert!((p - 0.05).abs() < 1e-9, "{k}/{n}: {p}");
        }
    }

    #[test]
    fn all_of_n_and_bad_input() {
        assert_eq!(clopper_pearson_upper(5, 5, 0.95), Some(1.0));
        assert_eq!(clopper_pearson_upper(0, 0, 0.95), None);
        assert_eq!(clopper_pearson_upper(6, 5, 0.95), None);
        assert_eq!(clopper_pearson_upper(1, 5, 1.0), None);
        assert_eq!(clopper_pearson_upper(1, 5, f64::NAN), None);
    }
}
