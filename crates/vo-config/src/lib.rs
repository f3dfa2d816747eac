//! Configuration of the odometry and of its detectors, as plain serde types.
//!
//! Every struct takes `#[serde(default, deny_unknown_fields)]`: a JSON file overrides only the
//! keys it names, and a misspelt key is an error. [`Validate`] checks ranges and names the key
//! path (`odometry.stereo.ratio`) of the first value out of range.

#![warn(missing_docs)]

mod backend;
mod bench;
mod degradation;
mod detector;
mod dose;
mod external;
mod grid;
mod mono;
mod odometry;
mod validate;

pub use backend::*;
pub use bench::*;
pub use degradation::*;
pub use detector::*;
pub use dose::{SeverityGrid, SeverityKind};
pub use external::*;
pub use grid::{grid_settings, GridError, GridSetting, ParamGrid, MAX_GRID_SETTINGS};
pub use mono::*;
pub use odometry::*;
pub use validate::{ConfigError, Validate, Validator};

/// Parses a JSON document into `T`, naming the key path of a wrong type or unknown key, then
/// validates its ranges.
pub fn from_json_str<T: serde::de::DeserializeOwned + Validate>(
    text: &str,
    source: &str,
) -> Result<T, ConfigError> {
    let de = &mut serde_json::Deserializer::from_str(text);
    let value: T = serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        ConfigError {
            path: if path == "." {
                source.to_string()
            } else {
                format!("{source}: {path}")
            },
            message: e.into_inner().to_string(),
        }
    })?;
    let mut v = Validator::new();
    value.validate(&mut v);
    v.finish(source)?;
    Ok(value)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found by the `mono_config` fuzz target: a number with 94 decimals parsed 1 ulp away from
    /// its correctly rounded value, so the config written back read as another config.
    #[test]
    fn a_long_decimal_reads_back_as_the_same_config() {
        let text = include_str!("../testdata/fuzz-regressions/mono-config-long-decimal.json");
        let config: MonoConfig = from_json_str(text, "m.json").unwrap();
        let written = serde_json::to_string(&config).unwrap();
        let back: MonoConfig = from_json_str(&written, "w.json").unwrap();
        assert_eq!(back, config);
        assert_eq!(config.pnp.confidence, 0.9999988888888889);
    }
}
