//! The errors of a feature-set definition ([`super::FeatureSet::from_toml`]).

use crate::features::units::{Dimension, Unit};

/// A problem in a feature-set definition. Messages are lowercase and name the
/// offending feature and value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FeatureSetError {
    /// The text is not valid TOML or does not have the format's shape.
    #[error("feature set: {0}")]
    Syntax(String),
    /// No `[[feature]]` entries.
    #[error("feature set: no features defined")]
    Empty,
    /// An id outside 1..=64.
    #[error("feature set: id {id} is out of range (1..=64)")]
    IdOutOfRange {
        /// The offending id.
        id: i64,
    },
    /// Two features share an id.
    #[error("feature set: duplicate id {id}")]
    DuplicateId {
        /// The duplicated id.
        id: u8,
    },
    /// A joint name that is not a standard joint.
    #[error("feature {feature}: unknown joint \"{name}\" in `{field}`")]
    UnknownJoint {
        /// Feature id.
        feature: u8,
        /// The field holding the name.
        field: &'static str,
        /// The unknown name.
        name: String,
    },
    /// An unknown threshold unit.
    #[error(
        "feature {feature}: unknown unit \"{unit}\" (expected {})",
        Unit::NAMES
    )]
    UnknownUnit {
        /// Feature id.
        feature: u8,
        /// The unknown unit.
        unit: String,
    },
    /// An unknown `kind`.
    #[error("feature {feature}: unknown kind \"{kind}\" (expected plane, nplane, angle, angle_to_vector, move, nmove, fast, touch, height_above_lowest, y_extent or xz_diameter)")]
    UnknownKind {
        /// Feature id.
        feature: u8,
        /// The unknown kind.
        kind: String,
    },
    /// An unknown `test`.
    #[error("feature {feature}: unknown test \"{test}\" (expected >, >=, <, <= or in)")]
    UnknownTest {
        /// Feature id.
        feature: u8,
        /// The unknown test.
        test: String,
    },
    /// An unknown `sub_index`.
    #[error("feature {feature}: unknown sub-index \"{name}\" (expected upper, lower or mix)")]
    UnknownSubIndex {
        /// Feature id.
        feature: u8,
        /// The unknown name.
        name: String,
    },
    /// A field the kind needs is missing.
    #[error("feature {feature}: kind \"{kind}\" needs the field `{field}`")]
    MissingField {
        /// Feature id.
        feature: u8,
        /// The feature's kind.
        kind: String,
        /// The missing field.
        field: &'static str,
    },
    /// A field the kind does not use (probably a mistake).
    #[error("feature {feature}: kind \"{kind}\" does not use the field `{field}`")]
    UnusedField {
        /// Feature id.
        feature: u8,
        /// The feature's kind.
        kind: String,
        /// The unused field.
        field: &'static str,
    },
    /// A joint list of the wrong length.
    #[error("feature {feature}: `{field}` needs {expected} joints, got {got}")]
    WrongJointCount {
        /// Feature id.
        feature: u8,
        /// The field.
        field: &'static str,
        /// What was expected, e.g. "3" or "1 or 2".
        expected: &'static str,
        /// How many were given.
        got: usize,
    },
    /// The unit does not fit the quantity (e.g. `deg` for a distance).
    #[error("feature {feature}: unit \"{unit}\" does not fit kind \"{kind}\", which measures {dimension}")]
    UnitMismatch {
        /// Feature id.
        feature: u8,
        /// The unit given.
        unit: String,
        /// The feature's kind.
        kind: String,
        /// What the kind measures.
        dimension: Dimension,
    },
    /// A number where a range is needed or the other way round.
    #[error("feature {feature}: `{field}` must be {expected} for test \"{test}\"")]
    ThresholdShape {
        /// Feature id.
        feature: u8,
        /// `on` or `stay`.
        field: &'static str,
        /// The test.
        test: String,
        /// "a number" or "a range [lo, hi]".
        expected: &'static str,
    },
    /// A NaN or infinite number, or a range with lo > hi.
    #[error("feature {feature}: `{field}` has an invalid value {value}")]
    InvalidNumber {
        /// Feature id.
        feature: u8,
        /// The field.
        field: &'static str,
        /// The value, as written.
        value: String,
    },
    /// The on test does not imply the stay test.
    #[error("feature {feature}: inverted hysteresis pair: on {on} is laxer than stay {stay} for test \"{test}\"")]
    InvertedHysteresis {
        /// Feature id.
        feature: u8,
        /// The test.
        test: String,
        /// The on threshold, as written.
        on: String,
        /// The stay threshold, as written.
        stay: String,
    },
    /// The declared mirror partner does not exist.
    #[error("feature {feature}: mirror partner {partner} is not defined")]
    MirrorMissing {
        /// Feature id.
        feature: u8,
        /// The declared partner.
        partner: i64,
    },
    /// The partner does not name this feature back.
    #[error("feature {feature}: mirror partner {partner} names {back} as its own partner, not {feature}")]
    MirrorNotMutual {
        /// Feature id.
        feature: u8,
        /// The declared partner.
        partner: u8,
        /// The partner's partner.
        back: u8,
    },
}
