//! Holm's step-down correction for testing several pairs at once.

use super::error::ComparisonError;

/// Holm's (1979) adjusted p-values, in input order: sorted ascending, the i-th smallest of m
/// (from 1) is multiplied by m − i + 1, the running maximum keeps them monotone, and each is
/// capped at 1. A pair is resolved at level α when its adjusted p-value is at most α, which
/// holds the chance of any false resolution among the m at α. Errors on a p-value outside
/// [0, 1] or NaN.
pub fn holm(p_values: &[f64]) -> Result<Vec<f64>, ComparisonError> {
    if let Some(index) = p_values.iter().position(|p| !(0.0..=1.0).contains(p)) {
        return Err(ComparisonError::PValue {
            index,
            value: p_values[index],
        });
    }
    let m = p_values.len();
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&i, &j| p_values[i].total_cmp(&p_values[j]));
    let mut adjusted = vec![0.0; m];
    let mut running = 0.0f64;
    for (step, &i) in order.iter().enumerate() {
        running = running.max(((m - step) as f64 * p_values[i]).min(1.0));
        adjusted[i] = running;
    }
    Ok(adjusted)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn against_hand_computed_values() {
        // Sorted 0.01, 0.02, 0.03, 0.04 × 4, 3, 2, 1 = 0.04, 0.06, 0.06, 0.04 → monotone
        // 0.04, 0.06, 0.06, 0.06.
        let adj = holm(&[0.03, 0.01, 0.04, 0.02]).unwrap();
        let expected = [0.06, 0.04, 0.06, 0.06];
        for (a, e) in adj.iter().zip(expected) {
            assert!((a - e).abs() < 1e-15, "{adj:?}");
        }
        // Capped at 1: 0.5 × 3 = 1.5.
        assert_eq!(holm(&[0.5, 0.9, 0.001]).unwrap(), vec![1.0, 1.0, 0.003]);
        // One p-value is its own adjustment; none gives none.
        assert_eq!(holm(&[0.2]).unwrap(), vec![0.2]);
        assert_eq!(holm(&[]).unwrap(), Vec::<f64>::new());
        // Ties keep equal adjustments: 0.01 × 3 then 0.01 × 2 → 0.03 both by monotonicity.
        let adj = holm(&[0.01, 0.01, 0.5]).unwrap();
        assert_eq!(adj[0], adj[1]);
        assert!((adj[0] - 0.03).abs() < 1e-15 && adj[2] == 0.5 * 1.0);
    }

    #[test]
    fn bad_p_values_are_errors() {
        assert_eq!(
            holm(&[0.1, 1.5]),
            Err(ComparisonError::PValue {
                index: 1,
                value: 1.5
            })
        );
        assert!(holm(&[f64::NAN]).is_err());
        assert!(holm(&[-0.1]).is_err());
    }
}
