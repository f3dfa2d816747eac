//! External detectors: programs that speak vobench's detector protocol
//! (`docs/external-detectors.md`) over their standard input and output.
//!
//! A detector is named everywhere by a `Copy` value ([`crate::DetectorKind`]), so an external
//! one is an index into a process-wide registry of [`ExternalDetector`] specifications, keyed by
//! name: a config that names `{"detector": "external", "name": …, "command": …}` registers it,
//! a record that names `external:NAME` finds it (or registers the name alone, enough to read
//! and tabulate records).

use serde::{Deserialize, Serialize};
use std::sync::{Arc, RwLock};

/// How long one image may take by default, reply included (ms).
pub const DEFAULT_EXTERNAL_TIMEOUT_MS: u64 = 30_000;
/// How long the handshake may take by default after the start (ms): a PyTorch import alone can
/// take several seconds on a cold cache.
pub const DEFAULT_EXTERNAL_STARTUP_TIMEOUT_MS: u64 = 120_000;
/// The longest detector name (it is part of records, tables and figure legends).
pub const MAX_EXTERNAL_NAME_CHARS: usize = 40;
/// The longest descriptor row the protocol accepts (bytes or floats).
pub const MAX_EXTERNAL_DESCRIPTOR_LENGTH: u32 = 4096;
/// The prefix that marks an external detector's name in records and on the command line.
pub const EXTERNAL_PREFIX: &str = "external:";

/// How an external detector's descriptors compare.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExternalDescriptorKind {
    /// Rows of bytes, compared by Hamming distance.
    Binary,
    /// Rows of float32, compared by L2 distance.
    Float,
}

/// The distance an external descriptor is compared by (fixed by its kind; stated so that a
/// handshake says what it means).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExternalNorm {
    /// Hamming distance (binary descriptors).
    Hamming,
    /// Euclidean distance (float descriptors).
    L2,
}

/// An external detector's descriptor: kind, row length and norm.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalDescriptor {
    /// Binary or float.
    pub kind: ExternalDescriptorKind,
    /// Bytes (binary) or floats (float) in one row.
    pub length: u32,
    /// Hamming for binary, L2 for float; the default follows the kind.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub norm: Option<ExternalNorm>,
}

impl ExternalDescriptor {
    /// The norm, stated or implied by the kind.
    pub fn norm(&self) -> ExternalNorm {
        self.norm.unwrap_or(match self.kind {
            ExternalDescriptorKind::Binary => ExternalNorm::Hamming,
            ExternalDescriptorKind::Float => ExternalNorm::L2,
        })
    }

    /// What is wrong with it, if anything: a length out of range, or a norm that is not its
    /// kind's.
    pub fn problem(&self) -> Option<String> {
        if self.length == 0 || self.length > MAX_EXTERNAL_DESCRIPTOR_LENGTH {
            return Some(format!(
                "descriptor length {} is out of range [1, {MAX_EXTERNAL_DESCRIPTOR_LENGTH}]",
                self.length
            ));
        }
        let expected = match self.kind {
            ExternalDescriptorKind::Binary => ExternalNorm::Hamming,
            ExternalDescriptorKind::Float => ExternalNorm::L2,
        };
        (self.norm() != expected).then(|| {
            format!(
                "a {} descriptor is compared by {}, not {}",
                self.kind.name(),
                expected.name(),
                self.norm().name()
            )
        })
    }
}

impl ExternalDescriptorKind {
    /// The name the protocol uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Binary => "binary",
            Self::Float => "float",
        }
    }
}

impl ExternalNorm {
    /// The name the protocol uses.
    pub fn name(self) -> &'static str {
        match self {
            Self::Hamming => "hamming",
            Self::L2 => "l2",
        }
    }
}

impl std::fmt::Display for ExternalDescriptor {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} × {} ({})",
            self.kind.name(),
            self.length,
            self.norm().name()
        )
    }
}

/// An external detector as a config names it.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExternalDetector {
    /// Always `"external"` in a config (the key that tells it from a built-in detector).
    #[serde(rename = "detector")]
    pub marker: ExternalMarker,
    /// The detector's name (records call it `external:NAME`).
    pub name: String,
    /// The program and its arguments; empty when only the name is known (read from records).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub command: Vec<String>,
    /// The descriptor the detector must declare, when the config states it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub descriptor: Option<ExternalDescriptor>,
    /// How long one image may take (ms).
    #[serde(default = "default_timeout_ms")]
    pub timeout_ms: u64,
    /// How long the handshake may take after the start (ms).
    #[serde(default = "default_startup_timeout_ms")]
    pub startup_timeout_ms: u64,
}

fn default_timeout_ms() -> u64 {
    DEFAULT_EXTERNAL_TIMEOUT_MS
}

fn default_startup_timeout_ms() -> u64 {
    DEFAULT_EXTERNAL_STARTUP_TIMEOUT_MS
}

/// The `"detector": "external"` key of an external detector's object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExternalMarker {
    /// The only value.
    External,
}

impl ExternalDetector {
    /// A detector known by name only (from a record): it can be tabulated, not started.
    pub fn name_only(name: &str) -> Self {
        Self::with_command(name, Vec::new())
    }

    /// A detector run by `command`, with the default timeouts and no stated descriptor.
    pub fn with_command(name: &str, command: Vec<String>) -> Self {
        Self {
            marker: ExternalMarker::External,
            name: name.to_string(),
            command,
            descriptor: None,
            timeout_ms: DEFAULT_EXTERNAL_TIMEOUT_MS,
            startup_timeout_ms: DEFAULT_EXTERNAL_STARTUP_TIMEOUT_MS,
        }
    }

    /// The command as one line, for messages.
    pub fn command_line(&self) -> String {
        self.command
            .iter()
            .map(|w| {
                if w.is_empty() || w.contains(|c: char| c.is_whitespace() || c == '"') {
                    format!("{w:?}")
                } else {
                    w.clone()
                }
            })
            .collect::<Vec<_>>()
            .join(" ")
    }

    /// What is wrong with the specification, if anything (the name's characters, the
    /// descriptor, zero timeouts).
    pub fn problem(&self) -> Option<String> {
        name_problem(&self.name)
            .or_else(|| self.descriptor.as_ref().and_then(|d| d.problem()))
            .or_else(|| (self.timeout_ms == 0).then(|| "timeout_ms must be positive".into()))
            .or_else(|| {
                (self.startup_timeout_ms == 0).then(|| "startup_timeout_ms must be positive".into())
            })
    }
}

/// What is wrong with an external detector's name, if anything.
pub fn name_problem(name: &str) -> Option<String> {
    if name.is_empty() || name.chars().count() > MAX_EXTERNAL_NAME_CHARS {
        return Some(format!(
            "external detector name {name:?} must have 1 to {MAX_EXTERNAL_NAME_CHARS} characters"
        ));
    }
    name.chars()
        .find(|c| !(c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.')))
        .map(|c| {
            format!(
                "external detector name {name:?} has {c:?}: use letters, digits, '-', '_' and '.'"
            )
        })
}

/// An index into the registry of external detectors; `Copy`, so that
/// [`crate::DetectorKind`] stays `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct ExternalId(u16);

struct Entry {
    spec: Arc<ExternalDetector>,
    /// `external:NAME`, leaked once per registered name (a process registers a handful), so
    /// that names are `&'static str` like the built-in detectors'.
    qualified: &'static str,
    label: &'static str,
    /// The descriptor its handshake declared, when the config did not state one.
    declared: Option<ExternalDescriptor>,
}

static REGISTRY: RwLock<Vec<Entry>> = RwLock::new(Vec::new());

fn read() -> std::sync::RwLockReadGuard<'static, Vec<Entry>> {
    REGISTRY.read().unwrap_or_else(|p| p.into_inner())
}

fn write() -> std::sync::RwLockWriteGuard<'static, Vec<Entry>> {
    REGISTRY.write().unwrap_or_else(|p| p.into_inner())
}

/// The most external detectors one process registers.
const MAX_REGISTERED: usize = 4096;

/// Registers an external detector, or finds it when its name is registered: a name-only entry
/// takes the command of a full one; two different commands (or descriptors, or timeouts) for
/// one name are refused.
pub fn register(spec: ExternalDetector) -> Result<ExternalId, String> {
    if let Some(problem) = spec.problem() {
        return Err(problem);
    }
    let mut registry = write();
    if let Some(i) = registry.iter().position(|e| e.spec.name == spec.name) {
        let existing = &registry[i].spec;
        if spec.command.is_empty() || **existing == spec {
            return Ok(ExternalId(i as u16));
        }
        if !existing.command.is_empty() {
            return Err(format!(
                "external detector {:?} is named twice with different settings (command {:?} and {:?}): give each its own name",
                spec.name,
                existing.command_line(),
                spec.command_line()
            ));
        }
        registry[i].spec = Arc::new(spec);
        return Ok(ExternalId(i as u16));
    }
    if registry.len() >= MAX_REGISTERED {
        return Err(format!(
            "more than {MAX_REGISTERED} external detectors in one process"
        ));
    }
    let qualified: &'static str = Box::leak(format!("{EXTERNAL_PREFIX}{}", spec.name).into());
    let label: &'static str = &qualified[EXTERNAL_PREFIX.len()..];
    registry.push(Entry {
        spec: Arc::new(spec),
        qualified,
        label,
        declared: None,
    });
    Ok(ExternalId((registry.len() - 1) as u16))
}

/// Finds or registers `external:NAME` (the prefix optional) by name alone.
pub fn register_name(name: &str) -> Result<ExternalId, String> {
    let name = name.strip_prefix(EXTERNAL_PREFIX).unwrap_or(name);
    register(ExternalDetector::name_only(name))
}

impl ExternalId {
    /// Its specification.
    pub fn spec(self) -> Arc<ExternalDetector> {
        read()[self.0 as usize].spec.clone()
    }

    /// `external:NAME`.
    pub fn qualified_name(self) -> &'static str {
        read()[self.0 as usize].qualified
    }

    /// `NAME`.
    pub fn label(self) -> &'static str {
        read()[self.0 as usize].label
    }

    /// The descriptor: the config's, else the one its handshake declared, if one has run.
    pub fn descriptor(self) -> Option<ExternalDescriptor> {
        let r = read();
        let e = &r[self.0 as usize];
        e.spec.descriptor.or(e.declared)
    }

    /// Records the descriptor a handshake declared, for a detector whose config states none.
    pub fn learn_descriptor(self, declared: ExternalDescriptor) {
        let mut w = write();
        let e = &mut w[self.0 as usize];
        if e.spec.descriptor.is_none() {
            e.declared = Some(declared);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_name_registers_once_and_takes_a_command_later() {
        let by_name = register_name("external:reg-test-a").unwrap();
        assert_eq!(by_name.qualified_name(), "external:reg-test-a");
        assert_eq!(by_name.label(), "reg-test-a");
        assert!(by_name.spec().command.is_empty());
        let full = register(ExternalDetector::with_command(
            "reg-test-a",
            vec!["true".into()],
        ))
        .unwrap();
        assert_eq!(full, by_name);
        assert_eq!(by_name.spec().command, vec!["true".to_string()]);
        // The name alone again finds the full entry and leaves it.
        assert_eq!(register_name("reg-test-a").unwrap(), full);
        assert_eq!(full.spec().command, vec!["true".to_string()]);
    }

    #[test]
    fn two_commands_for_one_name_are_refused() {
        register(ExternalDetector::with_command(
            "reg-test-b",
            vec!["a".into()],
        ))
        .unwrap();
        let e = register(ExternalDetector::with_command(
            "reg-test-b",
            vec!["b".into()],
        ))
        .unwrap_err();
        assert!(
            e.contains("\"reg-test-b\"") && e.contains("named twice"),
            "{e}"
        );
    }

    #[test]
    fn bad_names_descriptors_and_timeouts_are_refused() {
        assert!(register_name("has space").unwrap_err().contains("' '"));
        assert!(register_name("").is_err());
        assert!(register_name(&"x".repeat(41)).is_err());
        let mut spec = ExternalDetector::with_command("reg-test-c", vec!["a".into()]);
        spec.descriptor = Some(ExternalDescriptor {
            kind: ExternalDescriptorKind::Binary,
            length: 32,
            norm: Some(ExternalNorm::L2),
        });
        let e = register(spec.clone()).unwrap_err();
        assert!(e.contains("hamming, not l2"), "{e}");
        spec.descriptor = None;
        spec.timeout_ms = 0;
        assert!(register(spec).unwrap_err().contains("timeout_ms"));
    }

    #[test]
    fn a_declared_descriptor_is_learnt_only_when_the_config_states_none() {
        let id = register_name("reg-test-d").unwrap();
        assert_eq!(id.descriptor(), None);
        let d = ExternalDescriptor {
            kind: ExternalDescriptorKind::Float,
            length: 64,
            norm: None,
        };
        id.learn_descriptor(d);
        assert_eq!(id.descriptor(), Some(d));
        assert_eq!(d.norm(), ExternalNorm::L2);
    }
}
