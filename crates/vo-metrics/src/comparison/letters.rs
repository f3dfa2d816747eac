//! The compact letter display: methods that share a letter are not resolved apart.

use super::error::{check_finite, ComparisonError};

/// The letters, in the order they are given out.
pub const LETTERS: &str = "abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ";

/// Letters for each method (in input order) such that two methods share a letter if and only
/// if their pair is not in `resolved` (pairs of input indices, either order). The methods are
/// ranked by `means` (lowest, the best, first; ties keep input order), and the letters are
/// given out along the ranking, so the best method's first letter is "a".
///
/// Piepho's insert-and-absorb algorithm (2004, "An algorithm for a letter-based representation
/// of all-pairwise comparisons", J. Comput. Graph. Statist. 13(2)): start from one letter
/// shared by all; for each resolved pair, split every letter held by both into a copy without
/// the one and a copy without the other (insert), then drop every letter whose methods are a
/// subset of another's (absorb). For a plain ranking this is the familiar "a", "ab", "b"; for
/// tangled patterns it can keep a letter that Piepho's optional sweeping step would remove,
/// which changes no pair's reading.
pub fn compact_letters(
    means: &[f64],
    resolved: &[(usize, usize)],
) -> Result<Vec<String>, ComparisonError> {
    check_finite(means, || "the method means".to_string())?;
    let k = means.len();
    if let Some(&index) = resolved.iter().flat_map(|(a, b)| [a, b]).find(|&&i| i >= k) {
        return Err(ComparisonError::MethodIndex { index, methods: k });
    }
    // Rank positions: rank[i] is method i's place, best first.
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| means[i].total_cmp(&means[j]));
    let mut rank = vec![0; k];
    for (place, &i) in order.iter().enumerate() {
        rank[i] = place;
    }
    // Each column is one letter: the rank positions that carry it.
    let mut columns: Vec<Vec<bool>> = if k == 0 {
        Vec::new()
    } else {
        vec![vec![true; k]]
    };
    for &(a, b) in resolved {
        let (a, b) = (rank[a], rank[b]);
        if a == b {
            continue;
        }
        let mut next = Vec::with_capacity(columns.len() + 1);
        for column in columns {
            if column[a] && column[b] {
                let mut without_a = column.clone();
                without_a[a] = false;
                let mut without_b = column;
                without_b[b] = false;
                next.push(without_a);
                next.push(without_b);
            } else {
                next.push(column);
            }
        }
        columns = absorb(next);
    }
    // Letters along the ranking: by each column's best position, then its next ones.
    columns.sort_by(|x, y| y.cmp(x));
    if columns.len() > LETTERS.len() {
        return Err(ComparisonError::TooManyLetters {
            needed: columns.len(),
        });
    }
    Ok((0..k)
        .map(|i| {
            columns
                .iter()
                .zip(LETTERS.chars())
                .filter(|(column, _)| column[rank[i]])
                .map(|(_, letter)| letter)
                .collect()
        })
        .collect())
}

/// The columns without those contained in another (of two equal ones, the first stays).
fn absorb(columns: Vec<Vec<bool>>) -> Vec<Vec<bool>> {
    let subset = |x: &[bool], y: &[bool]| x.iter().zip(y).all(|(a, b)| !a || *b);
    let mut kept: Vec<Vec<bool>> = Vec::with_capacity(columns.len());
    for (i, column) in columns.iter().enumerate() {
        let absorbed = columns
            .iter()
            .enumerate()
            .any(|(j, other)| j != i && subset(column, other) && (column != other || j < i));
        if !absorbed {
            kept.push(column.clone());
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn letters(means: &[f64], resolved: &[(usize, usize)]) -> Vec<String> {
        compact_letters(means, resolved).unwrap()
    }

    #[test]
    fn known_patterns() {
        let means = [1.0, 2.0, 3.0];
        // Nothing resolved: one letter for all.
        assert_eq!(letters(&means, &[]), ["a", "a", "a"]);
        // Everything resolved: a letter each, along the ranking.
        assert_eq!(letters(&means, &[(0, 1), (0, 2), (1, 2)]), ["a", "b", "c"]);
        // Only the ends apart: the middle shares with both.
        assert_eq!(letters(&means, &[(2, 0)]), ["a", "ab", "b"]);
        // Input order is not the ranking: the best (index 2) gets "a".
        assert_eq!(letters(&[3.0, 2.0, 1.0], &[(0, 2)]), ["b", "ab", "a"]);
        // The best apart from the rest, who are not apart from each other.
        assert_eq!(letters(&means, &[(0, 1), (0, 2)]), ["a", "b", "b"]);
    }

    #[test]
    fn piepho_style_overlaps() {
        // Five methods along the ranking; resolved: 1–4, 1–5, 2–5 (1-based): the overlapping
        // groups {1,2,3}, {2,3,4}, {3,4,5}.
        let means = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(
            letters(&means, &[(0, 3), (0, 4), (1, 4)]),
            ["a", "ab", "abc", "bc", "c"]
        );
        // Not a run: 1–2 resolved only. {1,3,4} and {2,3,4}.
        assert_eq!(letters(&means[..4], &[(0, 1)]), ["a", "b", "ab", "ab"]);
    }

    #[test]
    fn sharing_a_letter_is_exactly_not_resolved() {
        // Every resolution pattern of four methods: the display must be exact.
        let means = [0.5, 1.0, 1.5, 2.0];
        let pairs: Vec<(usize, usize)> = (0..4)
            .flat_map(|a| (a + 1..4).map(move |b| (a, b)))
            .collect();
        for mask in 0u32..(1 << pairs.len()) {
            let resolved: Vec<_> = pairs
                .iter()
                .enumerate()
                .filter(|(i, _)| mask & (1 << i) != 0)
                .map(|(_, p)| *p)
                .collect();
            let l = letters(&means, &resolved);
            for &(a, b) in &pairs {
                let share = l[a].chars().any(|c| l[b].contains(c));
                assert_eq!(share, !resolved.contains(&(a, b)), "{resolved:?} → {l:?}");
            }
        }
    }

    #[test]
    fn edges() {
        assert_eq!(letters(&[], &[]), Vec::<String>::new());
        assert_eq!(letters(&[7.0], &[]), ["a"]);
        assert_eq!(
            compact_letters(&[1.0, 2.0], &[(0, 2)]),
            Err(ComparisonError::MethodIndex {
                index: 2,
                methods: 2
            })
        );
        assert!(compact_letters(&[1.0, f64::NAN], &[]).is_err());
    }
}
