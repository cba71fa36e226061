//! The engine's error type. `http/error.rs` alone maps it to status codes.

use crate::store::StoreError;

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
        /// Stable machine-readable code.
        code: &'static str,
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
#[derive(Debug, Clone, serde::Serialize)]
pub struct FileError {
    /// The file's name.
    pub file: String,
    /// The line, when the problem is tied to one (1-based).
    pub line: Option<usize>,
    /// Stable code of the problem.
    pub code: String,
    /// What is wrong.
    pub message: String,
}

impl FileError {
    /// Describes a mocap error of `file`.
    pub fn from_mocap(file: &str, e: &crate::mocap::Error) -> FileError {
        use crate::mocap::Error as M;
        let (line, code) = match e {
            M::Parse(p) if p.kind.limit_key().is_some() => {
                ((p.line > 0).then_some(p.line), "limit_exceeded")
            }
            M::Parse(p) => ((p.line > 0).then_some(p.line), "parse_error"),
            M::MissingJoints { .. } => (None, "missing_joints"),
            M::MissingSkeleton { .. } => (None, "missing_skeleton"),
            M::MissingMarkers { .. } => (None, "missing_markers"),
            M::Format { .. } => (None, "unsupported_format"),
            M::JointMap { .. } => (None, "invalid_joint_map"),
            _ => (None, "unreadable_file"),
        };
        FileError {
            file: file.to_string(),
            line,
            code: code.to_string(),
            message: e.to_string(),
        }
    }
}
