//! Configuration of the odometry and of its detectors, as plain serde types.
//!
//! Every struct takes `#[serde(default, deny_unknown_fields)]`: a JSON file overrides only the
//! keys it names, and a misspelt key is an error. [`Validate`] checks ranges and names the key
//! path (`odometry.stereo.ratio`) of the first value out of range.

mod bench;
mod detector;
mod mono;
mod odometry;
mod validate;

pub use bench::*;
pub use detector::*;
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
