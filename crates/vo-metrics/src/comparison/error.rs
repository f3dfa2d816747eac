//! What can go wrong comparing methods: malformed input, never a property of the data (a
//! degenerate sample is a stated result, not an error).

/// Input that the comparison statistics cannot use. Messages name methods, units and values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ComparisonError {
    /// A statistic over units was asked of no unit.
    #[error("no units: a statistic over units needs at least one")]
    NoUnits,
    /// A unit has no trial, so it has no mean.
    #[error("unit {unit} has no trial")]
    EmptyUnit {
        /// Position of the unit.
        unit: usize,
    },
    /// A value is NaN or infinite.
    #[error("{what}: value {index} is not finite")]
    NonFinite {
        /// Which values ("unit 3", "ORB", "the differences FAST − ORB").
        what: String,
        /// Position of the value.
        index: usize,
    },
    /// Two methods of a paired comparison have different numbers of units.
    #[error("{method} has {found} units but {first} has {expected}: a paired comparison needs the same units for every method")]
    UnitCountMismatch {
        /// The method whose count differs.
        method: String,
        /// Its unit count.
        found: usize,
        /// The first method.
        first: String,
        /// The first method's unit count.
        expected: usize,
    },
    /// A comparison of fewer than two methods.
    #[error("a comparison needs at least 2 methods, got {found}")]
    TooFewMethods {
        /// Methods given.
        found: usize,
    },
    /// Two methods share a name, so the verdicts and letters could not tell them apart.
    #[error("two methods are named {name:?}")]
    DuplicateName {
        /// The shared name.
        name: String,
    },
    /// A p-value outside [0, 1] (or NaN).
    #[error("p-value {index} is {value}, not in [0, 1]")]
    PValue {
        /// Position of the p-value.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A method index (of a resolved pair) is not one of the methods.
    #[error("method index {index} is out of range for {methods} methods")]
    MethodIndex {
        /// The index given.
        index: usize,
        /// Methods there are.
        methods: usize,
    },
    /// The letter display would need more letters than a–z and A–Z.
    #[error("the letter display needs {needed} letters, more than the 52 of a–z and A–Z")]
    TooManyLetters {
        /// Letters it needs.
        needed: usize,
    },
    /// An option is out of range.
    #[error("{name} = {value} is outside {range}")]
    Parameter {
        /// The option's name.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The allowed range, in words.
        range: &'static str,
    },
}

/// `Ok` when every value is finite, else the error naming the first that is not.
pub(crate) fn check_finite(
    values: &[f64],
    what: impl FnOnce() -> String,
) -> Result<(), ComparisonError> {
    match values.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ComparisonError::NonFinite {
            what: what(),
            index,
        }),
        None => Ok(()),
    }
}

/// `Ok` when `value` lies strictly between 0 and 1 (alpha, power, a confidence level).
pub(crate) fn check_open_unit(name: &'static str, value: f64) -> Result<(), ComparisonError> {
    if value > 0.0 && value < 1.0 {
        Ok(())
    } else {
        Err(ComparisonError::Parameter {
            name,
            value,
            range: "(0, 1)",
        })
    }
}
