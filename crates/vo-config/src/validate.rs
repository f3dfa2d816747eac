/// A configuration value that is wrong, with the key path that holds it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{path}: {message}")]
pub struct ConfigError {
    /// The dotted key path of the value, e.g. `odometry.stereo.ratio`.
    pub path: String,
    /// What is wrong with it.
    pub message: String,
}

/// Range checks that collect key paths as they descend.
#[derive(Debug, Default)]
pub struct Validator {
    stack: Vec<String>,
    errors: Vec<ConfigError>,
}

/// A configuration block that checks its values' ranges.
pub trait Validate {
    /// Records every out-of-range value of `self` in `v`.
    fn validate(&self, v: &mut Validator);
}

impl Validator {
    /// A validator with no error, at the top-level key path.
    pub fn new() -> Self {
        Self::default()
    }

    /// Validates a nested value under `key`.
    pub fn nested(&mut self, key: &str, value: &impl Validate) {
        self.stack.push(key.to_string());
        value.validate(self);
        self.stack.pop();
    }

    fn path(&self, key: &str) -> String {
        let mut parts = self.stack.clone();
        parts.push(key.to_string());
        parts.join(".")
    }

    /// Records an error at `key` under the current path.
    pub fn error(&mut self, key: &str, message: impl Into<String>) {
        let path = self.path(key);
        self.errors.push(ConfigError {
            path,
            message: message.into(),
        });
    }

    /// `value` must lie in `[min, max]`.
    pub fn range<T: PartialOrd + std::fmt::Display + Copy>(
        &mut self,
        key: &str,
        value: T,
        min: T,
        max: T,
    ) {
        // `!(a <= b)` also rejects NaN.
        if !(min <= value && value <= max) {
            self.error(key, format!("{value} is out of range [{min}, {max}]"));
        }
    }

    /// Fails with the first error, its path prefixed by `source` (a file name).
    pub fn finish(self, source: &str) -> Result<(), ConfigError> {
        match self.errors.into_iter().next() {
            None => Ok(()),
            Some(e) => Err(ConfigError {
                path: if source.is_empty() {
                    e.path
                } else {
                    format!("{source}: {}", e.path)
                },
                message: e.message,
            }),
        }
    }
}
