//! Reading calibration YAML (EuRoC `sensor.yaml`, Kalibr `camchain.yaml`) with errors that name
//! the file and the key.

use std::path::Path;

use serde_yaml_ng::Value;

use crate::DatasetError;

/// Parses a YAML file. OpenCV's FileStorage writes a `%YAML:1.0` first line, which is not a
/// valid YAML directive: it is blanked (not removed, so line numbers stay the file's).
pub(crate) fn read_yaml(path: &Path) -> Result<Value, DatasetError> {
    let text = std::fs::read_to_string(path).map_err(|e| DatasetError::io(path, e))?;
    parse_yaml(&text, path)
}

/// [`read_yaml`] on text read already (`path` names it in errors).
pub(crate) fn parse_yaml(text: &str, path: &Path) -> Result<Value, DatasetError> {
    let text = match text.split_once('\n') {
        Some((first, rest)) if first.trim_start().starts_with("%YAML:") => format!("\n{rest}"),
        None if text.trim_start().starts_with("%YAML:") => String::new(),
        _ => text.to_string(),
    };
    let value: Value = serde_yaml_ng::from_str(&text).map_err(|e| match e.location() {
        Some(at) => DatasetError::parse(path, at.line(), format!("not valid YAML: {e}")),
        None => DatasetError::Invalid {
            path: path.to_path_buf(),
            message: format!("not valid YAML: {e}"),
        },
    })?;
    Ok(untag(&value).clone())
}

/// The value under a tag (`!!opencv-matrix`), or the value itself.
fn untag(value: &Value) -> &Value {
    match value {
        Value::Tagged(t) => untag(&t.value),
        v => v,
    }
}

/// A YAML mapping and where it is, for errors that name the key path (`cam1.T_cn_cnm1`).
pub(crate) struct Node<'a> {
    pub path: &'a Path,
    /// Key path of this node ("" at the top).
    pub at: String,
    pub value: &'a Value,
}

impl<'a> Node<'a> {
    pub fn root(path: &'a Path, value: &'a Value) -> Self {
        Self {
            path,
            at: String::new(),
            value,
        }
    }

    fn key_path(&self, key: &str) -> String {
        if self.at.is_empty() {
            key.to_string()
        } else {
            format!("{}.{key}", self.at)
        }
    }

    pub fn error(&self, key: &str, message: impl Into<String>) -> DatasetError {
        DatasetError::Key {
            path: self.path.to_path_buf(),
            key: self.key_path(key),
            message: message.into(),
        }
    }

    /// This node's own error (its key path is `at`).
    pub fn own_error(&self, message: impl Into<String>) -> DatasetError {
        DatasetError::Key {
            path: self.path.to_path_buf(),
            key: if self.at.is_empty() {
                "(top level)".into()
            } else {
                self.at.clone()
            },
            message: message.into(),
        }
    }

    pub fn get(&self, key: &str) -> Option<Node<'a>> {
        let map = untag(self.value).as_mapping()?;
        map.get(key).map(|v| Node {
            path: self.path,
            at: self.key_path(key),
            value: untag(v),
        })
    }

    pub fn require(&self, key: &str) -> Result<Node<'a>, DatasetError> {
        if untag(self.value).as_mapping().is_none() {
            return Err(self.own_error(format!("expected a mapping holding `{key}`")));
        }
        self.get(key).ok_or_else(|| self.error(key, "missing"))
    }

    pub fn string(&self) -> Result<&'a str, DatasetError> {
        self.value
            .as_str()
            .ok_or_else(|| self.own_error(format!("expected text, found {}", describe(self.value))))
    }

    pub fn number(&self) -> Result<f64, DatasetError> {
        self.value
            .as_f64()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                self.own_error(format!(
                    "expected a finite number, found {}",
                    describe(self.value)
                ))
            })
    }

    /// A flat list of numbers; nested lists (Kalibr's 4×4 `T_cn_cnm1` rows) are flattened
    /// when `flatten` is set.
    pub fn numbers(&self, flatten: bool) -> Result<Vec<f64>, DatasetError> {
        let Some(items) = self.value.as_sequence() else {
            return Err(self.own_error(format!(
                "expected a list of numbers, found {}",
                describe(self.value)
            )));
        };
        let mut out = Vec::with_capacity(items.len());
        for (i, item) in items.iter().enumerate() {
            let item = untag(item);
            match (item.as_sequence(), flatten) {
                (Some(_), true) => {
                    let row = Node {
                        path: self.path,
                        at: format!("{}[{i}]", self.at),
                        value: item,
                    };
                    out.extend(row.numbers(false)?);
                }
                _ => match item.as_f64().filter(|v| v.is_finite()) {
                    Some(v) => out.push(v),
                    None => {
                        return Err(self.own_error(format!(
                            "item {i} is {}, not a finite number",
                            describe(item)
                        )))
                    }
                },
            }
        }
        Ok(out)
    }

    /// A list of exactly `n` numbers.
    pub fn numbers_exactly(&self, n: usize, what: &str) -> Result<Vec<f64>, DatasetError> {
        let v = self.numbers(false)?;
        if v.len() != n {
            return Err(self.own_error(format!("{} values, expected {n} ({what})", v.len())));
        }
        Ok(v)
    }

    /// An image size `[width, height]`.
    pub fn resolution(&self) -> Result<(u32, u32), DatasetError> {
        let v = self.numbers_exactly(2, "width, height")?;
        let whole =
            |x: f64| ((1.0..=65_535.0).contains(&x) && x.fract() == 0.0).then_some(x as u32);
        match (whole(v[0]), whole(v[1])) {
            (Some(w), Some(h)) => Ok((w, h)),
            _ => Err(self.own_error(format!(
                "{v:?} is not an image size (two whole numbers of pixels)"
            ))),
        }
    }
}

fn describe(v: &Value) -> String {
    match untag(v) {
        Value::Null => "nothing".into(),
        Value::Bool(b) => format!("{b}"),
        Value::Number(n) => format!("the number {n}"),
        Value::String(s) => format!("{s:?}"),
        Value::Sequence(s) => format!("a list of {}", s.len()),
        Value::Mapping(_) => "a mapping".into(),
        Value::Tagged(_) => "a tagged value".into(),
    }
}
