//! The index layer's errors: building and decoding ([`IndexError`]) and
//! querying ([`QueryError`]). Messages are lowercase and name the value.

use super::DocId;

/// Building, changing or decoding an index failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum IndexError {
    /// A document id that is already indexed.
    #[error("document {doc} is already in the index")]
    DuplicateDocument {
        /// The id.
        doc: DocId,
    },
    /// A document id that is not in the index.
    #[error("document {doc} is not in the index")]
    UnknownDocument {
        /// The id.
        doc: DocId,
    },
    /// A segment table that is not a tiling into maximal runs.
    #[error("document {doc}: invalid segments: {reason}")]
    InvalidSegments {
        /// The document.
        doc: DocId,
        /// What is wrong.
        reason: String,
    },
    /// The 32-bit segment id space is used up (compact the index).
    #[error("document {doc}: {n_segments} more segments do not fit into 32-bit segment ids; compact the index")]
    IdSpaceExhausted {
        /// The document being added.
        doc: DocId,
        /// Its number of segments.
        n_segments: u64,
    },
    /// A feature matrix whose bits do not cover the index's sub-indices, or
    /// an invalid sub-index layout.
    #[error("invalid index layout: {0}")]
    Layout(String),
    /// Bytes that are not a relmo index, or a damaged one.
    #[error("corrupt index: {0}")]
    Corrupt(String),
    /// A serialised index of a format version this build cannot read.
    #[error(
        "index format version {found} is not supported (this build reads {oldest}..={newest})"
    )]
    IncompatibleVersion {
        /// The version in the bytes.
        found: u32,
        /// Oldest readable version.
        oldest: u32,
        /// Newest readable version (the one written).
        newest: u32,
    },
}

/// A query could not be built or answered.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum QueryError {
    /// A query without positions (e.g. an empty example clip, or an explicit
    /// query whose vectors constrain nothing).
    #[error("the query is empty")]
    Empty,
    /// A feature id outside the feature set.
    #[error("feature {id} is not in the feature set (expected 1..=39)")]
    UnknownFeature {
        /// The id.
        id: u32,
    },
    /// A body part / sub-index name that is not known.
    #[error("unknown body part {name:?} (expected left-arm, right-arm, arms, left-leg, right-leg, legs, torso, upper, lower, mix or all)")]
    UnknownBodyPart {
        /// The name.
        name: String,
    },
    /// A feature mask that selects nothing.
    #[error("the feature mask selects no feature")]
    EmptyMask,
    /// A sub-index number that the index does not have.
    #[error("sub-index {index} does not exist (the index has {n})")]
    UnknownSubIndex {
        /// The number.
        index: usize,
        /// How many there are.
        n: usize,
    },
    /// Exact mode given a position that admits several vectors.
    #[error("exact mode: query position {position} of sub-index {sub_index} leaves bits as don't care; select whole sub-indices or use fuzzy/adaptive mode")]
    NotExact {
        /// The sub-index.
        sub_index: usize,
        /// The position.
        position: usize,
    },
    /// k-mismatch with k ≥ the number of positions (every window would match).
    #[error("{mismatches} mismatches allowed but sub-index {sub_index} has only {n_positions} query positions; use fewer")]
    TooManyMismatches {
        /// k.
        mismatches: usize,
        /// The sub-index.
        sub_index: usize,
        /// N + 1.
        n_positions: usize,
    },
    /// A frame range outside the example.
    #[error("frame range {from}..={to} is outside the example's frames 0..{n_frames}")]
    BadRange {
        /// First frame.
        from: usize,
        /// Last frame.
        to: usize,
        /// Frames of the example.
        n_frames: usize,
    },
    /// A partial feature vector that cannot be parsed.
    #[error("explicit query: {0}")]
    BadVector(String),
}
