//! The verdicts' calibration, by simulation: methods that do not differ are "not resolved" in
//! at least 95 % of repeated studies (Holm's family-wise error over all pairs), a difference
//! of a known size is resolved in its direction, and a study whose only replicates are trials
//! of one unit (RANSAC seeds of one run) resolves nothing.
//!
//! A study here is what `vobench compare` sees: per method, one value per unit. Units differ
//! by a shared effect (the stretch of data: sd 5), methods by their own noise on it (sd 1).

use vo_metrics::comparison::{
    compare_methods, unit_means, BootstrapOptions, ComparisonOptions, MethodUnits, Verdict,
};

use crate::common::SplitMix64;

const UNITS: usize = 12;
const STUDIES: usize = 1000;

fn options() -> ComparisonOptions {
    ComparisonOptions {
        bootstrap: BootstrapOptions {
            // The interval is not what is calibrated here; fewer resamples keep 1000 studies fast.
            resamples: 200,
            ..BootstrapOptions::default()
        },
        ..ComparisonOptions::default()
    }
}

/// One study: `shifts.len()` methods on the same units, method m's value the unit's effect
/// plus its own noise plus `shifts[m]`.
fn study(rng: &mut SplitMix64, shifts: &[f64]) -> Vec<Vec<f64>> {
    let effects: Vec<f64> = (0..UNITS).map(|_| 20.0 + 5.0 * rng.normal()).collect();
    shifts
        .iter()
        .map(|shift| effects.iter().map(|e| e + rng.normal() + shift).collect())
        .collect()
}

fn verdicts(values: &[Vec<f64>]) -> Vec<Verdict> {
    let names: Vec<String> = (0..values.len()).map(|m| format!("M{m}")).collect();
    let methods: Vec<MethodUnits> = names
        .iter()
        .zip(values)
        .map(|(name, v)| MethodUnits {
            name,
            unit_values: v,
        })
        .collect();
    compare_methods(&methods, &options())
        .unwrap()
        .pairs
        .into_iter()
        .map(|p| p.verdict)
        .collect()
}

fn resolved(v: &Verdict) -> bool {
    matches!(v, Verdict::ALower | Verdict::BLower)
}

#[test]
fn methods_that_do_not_differ_are_not_resolved_in_95_percent_of_studies() {
    let mut rng = SplitMix64(0x0005_7d1e);
    for methods in [2, 4] {
        let false_resolutions = (0..STUDIES)
            .filter(|_| {
                verdicts(&study(&mut rng, &vec![0.0; methods]))
                    .iter()
                    .any(resolved)
            })
            .count();
        let rate = false_resolutions as f64 / STUDIES as f64;
        println!("{methods} equal methods: some pair resolved in {false_resolutions} of {STUDIES}");
        assert!(
            rate <= 0.05,
            "{methods} equal methods: some pair resolved in {:.1} % of {STUDIES} studies",
            100.0 * rate
        );
        // The exact test at 12 units is not so conservative that it never resolves.
        assert!(rate > 0.005, "{methods} methods: {rate}");
    }
}

#[test]
fn a_known_difference_is_resolved_in_its_direction() {
    let mut rng = SplitMix64(0xd1ff);
    // M1 is 1.5 above M0: 1.06 sd of the paired difference (sd √2).
    let verdicts: Vec<Verdict> = (0..STUDIES)
        .map(|_| verdicts(&study(&mut rng, &[0.0, 1.5])).remove(0))
        .collect();
    let right = verdicts.iter().filter(|v| **v == Verdict::ALower).count();
    let wrong = verdicts.iter().filter(|v| **v == Verdict::BLower).count();
    println!("a 1.5 shift on {UNITS} units: resolved as M0 lower in {right} of {STUDIES}, the other way in {wrong}");
    assert!(
        right as f64 >= 0.8 * STUDIES as f64,
        "resolved as M0 lower in {right} of {STUDIES} studies"
    );
    assert_eq!(wrong, 0, "resolved the wrong way round");
}

#[test]
fn trials_of_one_unit_never_pass_for_units() {
    // Two methods, one unit, ten RANSAC trials each, the trials far apart: averaged within the
    // unit, they are one value per method, and one unit cannot resolve anything.
    let a: Vec<Vec<f64>> = vec![(0..10).map(|t| 10.0 + 0.01 * t as f64).collect()];
    let b: Vec<Vec<f64>> = vec![(0..10).map(|t| 30.0 + 0.01 * t as f64).collect()];
    let (a, b) = (unit_means(&a).unwrap(), unit_means(&b).unwrap());
    assert_eq!((a.len(), b.len()), (1, 1));
    let v = verdicts(&[a, b]);
    assert!(
        matches!(v[0], Verdict::CannotResolve { units: 1, .. }),
        "{v:?}"
    );
}
