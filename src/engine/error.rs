//! The engine's error type. `http/error.rs` alone maps it to status codes:
//! the engine names *why* a request or a file failed ([`Reason`]), never an
//! HTTP status or a wire code.

use serde::{Deserialize, Serialize};

use crate::store::StoreError;

/// Why a request was refused, or a file of an upload failed: the engine's
/// own vocabulary. `http/error.rs` maps each reason to one wire code in one
/// exhaustive match, so a new reason cannot reach a client unmapped.
///
/// The serde names are the strings stored with a task's errors (they equal
/// the wire codes, which a unit test of `http/error.rs` keeps true); a
/// stored name this build does not know reads as [`Reason::Internal`], so an
/// old or foreign task record always decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[non_exhaustive]
pub enum Reason {
    /// A field or parameter has a value the engine does not accept.
    InvalidField,
    /// A query that cannot be run (e.g. a mask naming no feature).
    InvalidQuery,
    /// A joint map that does not fit the skeleton.
    InvalidJointMap,
    /// A file does not parse (line or byte offset in the message).
    ParseError,
    /// A size or rate a file declares is beyond a configured limit.
    LimitExceeded,
    /// A file cannot be read at all.
    UnreadableFile,
    /// A file in no format relmo reads.
    UnsupportedFormat,
    /// An AMC file without a skeleton.
    MissingSkeleton,
    /// A skeleton without joints the features need.
    MissingJoints,
    /// A C3D file without the markers of its marker map.
    MissingMarkers,
    /// An item of an upload that does not fit the upload (e.g. a skeleton
    /// given twice).
    InvalidUpload,
    /// A stored raw file is missing or damaged.
    DamagedStore,
    /// The server stopped before the task finished and could not resume it.
    Interrupted,
    /// An unexpected failure (logged); also any stored name this build does
    /// not know.
    #[serde(other)]
    Internal,
}

impl Reason {
    /// Every reason (tests check each maps to a wire code of the same name).
    pub const ALL: [Reason; 14] = [
        Reason::InvalidField,
        Reason::InvalidQuery,
        Reason::InvalidJointMap,
        Reason::ParseError,
        Reason::LimitExceeded,
        Reason::UnreadableFile,
        Reason::UnsupportedFormat,
        Reason::MissingSkeleton,
        Reason::MissingJoints,
        Reason::MissingMarkers,
        Reason::InvalidUpload,
        Reason::DamagedStore,
        Reason::Interrupted,
        Reason::Internal,
    ];
}

/// Anything an engine operation can fail with.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// An uploaded file could not be read (file, line, expectation).
    #[error(transparent)]
    Mocap(#[from] crate::mocap::Error),
    /// Several uploaded files could not be read.
    #[error("{} of the uploaded files could not be read", .0.len())]
    Uploads(Vec<FileError>),
    /// The request is malformed (a missing field, a bad value).
    #[error("{message}")]
    BadRequest {
        /// Why.
        reason: Reason,
        /// What is wrong.
        message: String,
    },
    /// No such resource.
    #[error("{what} \"{id}\" not found")]
    NotFound {
        /// Kind of resource.
        what: &'static str,
        /// The id asked for.
        id: String,
    },
    /// The request conflicts with the current state.
    #[error("{0}")]
    Conflict(String),
    /// A size or rate beyond a configured limit (`limit` is its config key,
    /// e.g. `limits.max_fps`); nothing was allocated or stored.
    #[error("{message} (limit {limit})")]
    LimitExceeded {
        /// The config key of the limit.
        limit: &'static str,
        /// What exceeded it, by how much.
        message: String,
    },
    /// The server is at capacity (queue full, too much being read): try
    /// again after `retry_after_s`. Nothing was kept.
    #[error("{message}")]
    Unavailable {
        /// What is full.
        message: String,
        /// Seconds to wait before retrying.
        retry_after_s: u64,
    },
    /// The disk is full (or below `store.min_free_mb`): nothing was kept.
    #[error("{0}")]
    InsufficientStorage(String),
    /// The work was stopped because its client went away or its deadline passed.
    #[error("the request was cancelled: {0}")]
    Cancelled(String),
    /// Storage failed.
    #[error(transparent)]
    Store(#[from] StoreError),
    /// A bug or an unexpected failure.
    #[error("internal error: {0}")]
    Internal(String),
}

/// One uploaded file that failed, for error details.
#[derive(Debug, Clone)]
pub struct FileError {
    /// The file's name.
    pub file: String,
    /// The line, when the problem is tied to one (1-based).
    pub line: Option<usize>,
    /// Why it failed.
    pub reason: Reason,
    /// What is wrong.
    pub message: String,
}

impl FileError {
    /// Describes a mocap error of `file`.
    pub fn from_mocap(file: &str, e: &crate::mocap::Error) -> FileError {
        use crate::mocap::Error as M;
        let (line, reason) = match e {
            M::Parse(p) if p.kind.limit_key().is_some() => {
                ((p.line > 0).then_some(p.line), Reason::LimitExceeded)
            }
            M::Parse(p) => ((p.line > 0).then_some(p.line), Reason::ParseError),
            M::MissingJoints { .. } => (None, Reason::MissingJoints),
            M::MissingSkeleton { .. } => (None, Reason::MissingSkeleton),
            M::MissingMarkers { .. } => (None, Reason::MissingMarkers),
            M::Format { .. } => (None, Reason::UnsupportedFormat),
            M::JointMap { .. } => (None, Reason::InvalidJointMap),
            _ => (None, Reason::UnreadableFile),
        };
        FileError {
            file: file.to_string(),
            line,
            reason,
            message: e.to_string(),
        }
    }
}
