//! The statistics the reports use, each defined once: the median, nearest-rank quantiles, a
//! rate and the Wilson score interval of a success rate.

/// The sample's known values, sorted: a NaN is a measurement that could not be taken (a CPU
/// counter this machine does not have), not a value. Sorted in, it sat at one end and shifted
/// the median of the others by half a place.
fn known_sorted(xs: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = xs.iter().copied().filter(|x| !x.is_nan()).collect();
    v.sort_by(f64::total_cmp);
    v
}

/// The median of a sample's known values (mean of the middle two for even sizes; NaNs left
/// out); NaN when none is known.
pub fn median(xs: &[f64]) -> f64 {
    let v = known_sorted(xs);
    let n = v.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => v[n / 2],
        _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
    }
}

/// The p-quantile by nearest rank (the smallest value with at least a fraction p of the sample
/// at or below it) of its known values; NaN when none is known.
pub fn quantile(xs: &[f64], p: f64) -> f64 {
    let v = known_sorted(xs);
    if v.is_empty() {
        return f64::NAN;
    }
    let k = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[k - 1]
}

/// `k / n`; NaN when `n` is 0 (no trials is no rate, not a rate of 0).
pub fn rate(k: u64, n: u64) -> f64 {
    if n == 0 {
        f64::NAN
    } else {
        k as f64 / n as f64
    }
}

/// Wilson score interval (95 %) of `k` successes in `n` trials; `(0, 1)` when `n` is 0.
pub fn wilson(k: u64, n: u64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let (n, p) = (n as f64, k as f64 / n as f64);
    let d = 1.0 + z * z / n;
    let c = (p + z * z / (2.0 * n)) / d;
    let h = z * ((p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt()) / d;
    ((c - h).max(0.0), (c + h).min(1.0))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_even_and_empty_samples() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert!(median(&[]).is_nan());
    }

    #[test]
    fn median_and_quantiles_leave_unknown_values_out() {
        let nan = f64::NAN;
        assert_eq!(median(&[3.0, nan, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[-nan, 4.0, 1.0]), 2.5);
        assert!(median(&[nan, nan]).is_nan());
        assert_eq!(quantile(&[nan, 5.0, 1.0], 1.0), 5.0);
        assert!(quantile(&[nan], 0.5).is_nan());
    }

    #[test]
    fn nearest_rank_quantiles() {
        let xs: Vec<f64> = (1..=20).map(f64::from).collect();
        assert_eq!(quantile(&xs, 0.95), 19.0);
        assert_eq!(quantile(&xs, 0.5), 10.0);
        assert_eq!(quantile(&xs, 0.0), 1.0);
        assert_eq!(quantile(&xs, 1.0), 20.0);
        assert!(quantile(&[], 0.5).is_nan());
    }

    #[test]
    fn rate_of_no_trials_is_nan() {
        assert_eq!(rate(3, 4), 0.75);
        assert!(rate(0, 0).is_nan());
    }

    #[test]
    fn wilson_interval_known_values() {
        // 8/10: the textbook interval is (0.490, 0.943).
        let (lo, hi) = wilson(8, 10);
        assert!(
            (lo - 0.4902).abs() < 1e-3 && (hi - 0.9433).abs() < 1e-3,
            "{lo} {hi}"
        );
        // 0/20 and 20/20 stay inside [0, 1] and are not degenerate.
        let (lo, hi) = wilson(0, 20);
        assert_eq!(lo, 0.0);
        assert!(hi > 0.1 && hi < 0.2);
        let (lo, hi) = wilson(20, 20);
        assert_eq!(hi, 1.0);
        assert!(lo > 0.8);
        assert_eq!(wilson(0, 0), (0.0, 1.0));
    }
}
