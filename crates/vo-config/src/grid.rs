//! Parameter grids: some of a detector's own parameters at several values each, every
//! combination a setting of its own, so a sweep measures accuracy against time across settings
//! (`vobench pareto`). Applied to the detector's VO runs.

use std::collections::BTreeMap;

use crate::validate::{Validate, Validator};
use crate::{DetectorKind, DetectorParams};

/// Values per key of the detector's own section of [`DetectorParams`] (`fast.threshold`,
/// `orb.nfeatures`, `gftt.max_corners` and `gftt.quality_level`, …): `{"threshold": [10, 20]}`.
pub type ParamGrid = BTreeMap<String, Vec<serde_json::Value>>;

/// The most settings one detector's grid may make (a product of lists grows fast).
pub const MAX_GRID_SETTINGS: usize = 256;

/// One combination of a grid's values.
#[derive(Debug, Clone, PartialEq)]
pub struct GridSetting {
    /// The values, as `key=value` joined by ", " in key order: `max_corners=500, quality_level=0.01`.
    pub label: String,
    /// The detector's parameters with those values.
    pub params: DetectorParams,
}

/// What is wrong with a grid: the key (relative to the grid: `threshold`, `threshold[2]`) and
/// why.
#[derive(Debug, Clone, PartialEq)]
pub struct GridError {
    /// The key, relative to the grid; empty for the grid as a whole.
    pub key: String,
    /// What is wrong.
    pub message: String,
}

fn error(key: impl Into<String>, message: impl Into<String>) -> GridError {
    GridError {
        key: key.into(),
        message: message.into(),
    }
}

/// A value as a label shows it: numbers and booleans as JSON writes them, strings bare.
fn value_text(v: &serde_json::Value) -> String {
    match v {
        serde_json::Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// Every setting of `grid` over `base`, in key order with the last key varying fastest; each
/// value checked as the config's own `params` are.
pub fn grid_settings(
    detector: DetectorKind,
    base: &DetectorParams,
    grid: &ParamGrid,
) -> Result<Vec<GridSetting>, GridError> {
    let section = detector.name();
    let base_json = serde_json::to_value(base).map_err(|e| error("", e.to_string()))?;
    let own = base_json
        .get(section)
        .and_then(|s| s.as_object())
        .ok_or_else(|| error("", format!("{detector} has no parameters of its own")))?;
    let mut count: usize = 1;
    for (key, values) in grid {
        if !own.contains_key(key) {
            let known: Vec<&str> = own.keys().map(String::as_str).collect();
            return Err(error(
                key,
                format!(
                    "{} has no parameter {key:?} (its parameters: {})",
                    detector.label(),
                    known.join(", ")
                ),
            ));
        }
        if values.is_empty() {
            return Err(error(key, "at least one value"));
        }
        count = count.saturating_mul(values.len());
    }
    if count > MAX_GRID_SETTINGS {
        return Err(error(
            "",
            format!("{count} settings: at most {MAX_GRID_SETTINGS} per detector"),
        ));
    }
    // Each value alone first, so that a bad one is named by its own key and index.
    for (key, values) in grid {
        for (j, value) in values.iter().enumerate() {
            with_values(detector, &base_json, &[(key, value)])
                .map_err(|message| error(format!("{key}[{j}]"), message))?;
        }
    }
    let mut settings = Vec::with_capacity(count);
    let entries: Vec<(&String, &Vec<serde_json::Value>)> = grid.iter().collect();
    for n in 0..count {
        let mut rest = n;
        let mut chosen = vec![(entries[0].0, &entries[0].1[0]); entries.len()];
        for (k, (key, values)) in entries.iter().enumerate().rev() {
            chosen[k] = (key, &values[rest % values.len()]);
            rest /= values.len();
        }
        let params =
            with_values(detector, &base_json, &chosen).map_err(|message| error("", message))?;
        let label = chosen
            .iter()
            .map(|(k, v)| format!("{k}={}", value_text(v)))
            .collect::<Vec<_>>()
            .join(", ");
        settings.push(GridSetting { label, params });
    }
    Ok(settings)
}

/// `base` with `values` set in the detector's section, read back and validated.
fn with_values(
    detector: DetectorKind,
    base: &serde_json::Value,
    values: &[(&String, &serde_json::Value)],
) -> Result<DetectorParams, String> {
    let mut json = base.clone();
    let section = json
        .get_mut(detector.name())
        .and_then(|s| s.as_object_mut())
        .ok_or_else(|| format!("{detector} has no parameters of its own"))?;
    for (key, value) in values {
        section.insert((*key).clone(), (*value).clone());
    }
    let params: DetectorParams = serde_json::from_value(json).map_err(|e| e.to_string())?;
    let mut v = Validator::new();
    params.validate(&mut v);
    v.finish("grid").map_err(|e| e.to_string())?;
    Ok(params)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(text: &str) -> ParamGrid {
        serde_json::from_str(text).unwrap()
    }

    #[test]
    fn every_combination_is_a_setting_with_its_values_in_its_label() {
        let base = DetectorParams::default();
        let s = grid_settings(
            DetectorKind::Gftt,
            &base,
            &grid(r#"{"max_corners": [500, 1000], "quality_level": [0.01, 0.02, 0.05]}"#),
        )
        .unwrap();
        assert_eq!(s.len(), 6);
        assert_eq!(s[0].label, "max_corners=500, quality_level=0.01");
        assert_eq!(s[5].label, "max_corners=1000, quality_level=0.05");
        assert_eq!(s[5].params.gftt.max_corners, 1000);
        assert_eq!(s[5].params.gftt.quality_level, 0.05);
        // The rest stays the base's.
        assert_eq!(s[5].params.gftt.block_size, base.gftt.block_size);
        assert_eq!(s[5].params.fast, base.fast);

        let fast = grid_settings(
            DetectorKind::Fast,
            &base,
            &grid(r#"{"type": ["TYPE_5_8"]}"#),
        )
        .unwrap();
        assert_eq!(fast[0].label, "type=TYPE_5_8", "strings bare");
        assert_eq!(fast[0].params.fast.kind, crate::FastType::Type5_8);
    }

    #[test]
    fn a_key_the_detector_lacks_or_a_bad_value_is_named() {
        let base = DetectorParams::default();
        let e =
            grid_settings(DetectorKind::Fast, &base, &grid(r#"{"nfeatures": [500]}"#)).unwrap_err();
        assert_eq!(e.key, "nfeatures");
        assert!(
            e.message.contains("FAST has no parameter \"nfeatures\""),
            "{e:?}"
        );
        assert!(e.message.contains("threshold"), "the ones it has: {e:?}");
        let e = grid_settings(
            DetectorKind::Fast,
            &base,
            &grid(r#"{"threshold": [10, "x"]}"#),
        )
        .unwrap_err();
        assert_eq!(e.key, "threshold[1]", "{e:?}");
        let e =
            grid_settings(DetectorKind::Fast, &base, &grid(r#"{"threshold": []}"#)).unwrap_err();
        assert_eq!(e.key, "threshold");
        let e =
            grid_settings(DetectorKind::Orb, &base, &grid(r#"{"nfeatures": [-5]}"#)).unwrap_err();
        assert_eq!(e.key, "nfeatures[0]", "{e:?}");
    }
}
