//! Numbers in the verdicts' words: a few significant digits, no trailing zeros.

/// `x` to `digits` significant digits, trailing zeros dropped: 0.25, 0.0625, 0.05, 1.
pub(crate) fn significant(x: f64, digits: usize) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let magnitude = x.abs().log10().floor() as i64;
    let decimals = (digits as i64 - 1 - magnitude).max(0) as usize;
    // Halves away from zero, as a reader rounds 1/32 (the formatter's tie rule would print
    // 0.03125 as 0.0312).
    let scale = 10f64.powi(decimals as i32);
    let rounded = if scale.is_finite() {
        (x * scale).round() / scale
    } else {
        x
    };
    let text = format!("{rounded:.decimals$}");
    if text.contains('.') {
        text.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn significant_digits_without_trailing_zeros() {
        assert_eq!(significant(0.25, 3), "0.25");
        assert_eq!(significant(0.0625, 3), "0.0625");
        assert_eq!(significant(0.05, 3), "0.05");
        assert_eq!(significant(0.031_25, 3), "0.0313");
        assert_eq!(significant(1.0, 3), "1");
        assert_eq!(significant(1234.5, 3), "1235");
        assert_eq!(significant(-0.123_456, 3), "-0.123");
        assert_eq!(significant(0.0, 3), "0");
    }
}
