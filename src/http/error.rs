//! The one place that turns errors into HTTP responses, and the one table
//! of error codes ([`ErrorCode`]): each code has one status, whoever
//! raises it.
//!
//! Every error body is `{"code", "message", "details"}` ([`ErrorBody`]) with a
//! stable `code`. 5xx errors are logged with their cause and answered with a
//! generic message.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::engine::{Error, Reason};
use crate::store::StoreError;

/// Every error code the API answers, with its status ([`ErrorCode::status`]).
///
/// 400 means the request could not be read (bad JSON syntax, a broken
/// multipart body, a file that does not parse); 422 means it was read and a
/// value in it is not acceptable (a field out of range, an unknown field, a
/// query that cannot be run, a limit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// 400: an uploaded file does not parse (`details` has its line or byte offset).
    ParseError,
    /// 400: an uploaded file cannot be read at all.
    UnreadableFile,
    /// 400: an uploaded file is in no format relmo reads.
    UnsupportedFormat,
    /// 400: an AMC file came without a skeleton (`skeleton` or `skeleton_id`).
    MissingSkeleton,
    /// 400: the skeleton lacks joints the features need.
    MissingJoints,
    /// 400: a C3D file lacks markers of its marker map, or, with no map
    /// given, no built-in map fits its markers (the message lists what
    /// each map lacks).
    MissingMarkers,
    /// 400: several files of an upload failed with different codes (`details.files`).
    InvalidUpload,
    /// 400: the multipart body is malformed.
    InvalidMultipart,
    /// 400: the body is not valid JSON.
    InvalidJson,
    /// 400: a path parameter is malformed.
    InvalidPath,
    /// 401: a write without the configured API key.
    Unauthorized,
    /// 404: no such resource or route.
    NotFound,
    /// 405: the route does not take this method.
    MethodNotAllowed,
    /// 409: the request conflicts with the store's state.
    Conflict,
    /// 413: the body is larger than `server.body_limit_mb`.
    PayloadTooLarge,
    /// 415: the body's content type is not the one the route takes.
    UnsupportedMediaType,
    /// 422: a field or parameter has an invalid value, or is unknown.
    InvalidField,
    /// 422: a query that cannot be run (e.g. a mask naming no feature).
    InvalidQuery,
    /// 422: a joint map that does not fit the skeleton.
    InvalidJointMap,
    /// 422: a size or rate beyond a configured limit (`details.limit` is its key).
    LimitExceeded,
    /// 500: an internal failure (logged).
    Internal,
    /// 500: a stored file is missing or damaged.
    DamagedStore,
    /// 503: at capacity; retry after `Retry-After` seconds.
    Overloaded,
    /// 503: the work was stopped (deadline or client gone).
    Cancelled,
    /// 503: the store is not open yet.
    NotReady,
    /// 507: the disk of the store is full; nothing was kept.
    InsufficientStorage,
    /// In a task's `errors` only: the server stopped before the task
    /// finished and it could not be resumed (upload the files again).
    Interrupted,
}

impl ErrorCode {
    /// Every code, in table order.
    pub const ALL: [ErrorCode; 27] = [
        ErrorCode::ParseError,
        ErrorCode::UnreadableFile,
        ErrorCode::UnsupportedFormat,
        ErrorCode::MissingSkeleton,
        ErrorCode::MissingJoints,
        ErrorCode::MissingMarkers,
        ErrorCode::InvalidUpload,
        ErrorCode::InvalidMultipart,
        ErrorCode::InvalidJson,
        ErrorCode::InvalidPath,
        ErrorCode::Unauthorized,
        ErrorCode::NotFound,
        ErrorCode::MethodNotAllowed,
        ErrorCode::Conflict,
        ErrorCode::PayloadTooLarge,
        ErrorCode::UnsupportedMediaType,
        ErrorCode::InvalidField,
        ErrorCode::InvalidQuery,
        ErrorCode::InvalidJointMap,
        ErrorCode::LimitExceeded,
        ErrorCode::Internal,
        ErrorCode::DamagedStore,
        ErrorCode::Overloaded,
        ErrorCode::Cancelled,
        ErrorCode::NotReady,
        ErrorCode::InsufficientStorage,
        ErrorCode::Interrupted,
    ];

    /// The status every answer with this code has.
    pub fn status(self) -> StatusCode {
        use ErrorCode as C;
        match self {
            C::ParseError
            | C::UnreadableFile
            | C::UnsupportedFormat
            | C::MissingSkeleton
            | C::MissingJoints
            | C::MissingMarkers
            | C::InvalidUpload
            | C::InvalidMultipart
            | C::InvalidJson
            | C::InvalidPath => StatusCode::BAD_REQUEST,
            C::Unauthorized => StatusCode::UNAUTHORIZED,
            C::NotFound => StatusCode::NOT_FOUND,
            C::MethodNotAllowed => StatusCode::METHOD_NOT_ALLOWED,
            C::Conflict => StatusCode::CONFLICT,
            C::PayloadTooLarge => StatusCode::PAYLOAD_TOO_LARGE,
            C::UnsupportedMediaType => StatusCode::UNSUPPORTED_MEDIA_TYPE,
            C::InvalidField | C::InvalidQuery | C::InvalidJointMap | C::LimitExceeded => {
                StatusCode::UNPROCESSABLE_ENTITY
            }
            C::Internal | C::DamagedStore => StatusCode::INTERNAL_SERVER_ERROR,
            C::Overloaded | C::Cancelled | C::NotReady | C::Interrupted => {
                StatusCode::SERVICE_UNAVAILABLE
            }
            C::InsufficientStorage => StatusCode::INSUFFICIENT_STORAGE,
        }
    }

    /// The code as it appears on the wire (`"parse_error"`).
    pub fn as_str(self) -> &'static str {
        // serde's names (a unit test keeps the two equal)
        use ErrorCode as C;
        match self {
            C::ParseError => "parse_error",
            C::UnreadableFile => "unreadable_file",
            C::UnsupportedFormat => "unsupported_format",
            C::MissingSkeleton => "missing_skeleton",
            C::MissingJoints => "missing_joints",
            C::MissingMarkers => "missing_markers",
            C::InvalidUpload => "invalid_upload",
            C::InvalidMultipart => "invalid_multipart",
            C::InvalidJson => "invalid_json",
            C::InvalidPath => "invalid_path",
            C::Unauthorized => "unauthorized",
            C::NotFound => "not_found",
            C::MethodNotAllowed => "method_not_allowed",
            C::Conflict => "conflict",
            C::PayloadTooLarge => "payload_too_large",
            C::UnsupportedMediaType => "unsupported_media_type",
            C::InvalidField => "invalid_field",
            C::InvalidQuery => "invalid_query",
            C::InvalidJointMap => "invalid_joint_map",
            C::LimitExceeded => "limit_exceeded",
            C::Internal => "internal",
            C::DamagedStore => "damaged_store",
            C::Overloaded => "overloaded",
            C::Cancelled => "cancelled",
            C::NotReady => "not_ready",
            C::InsufficientStorage => "insufficient_storage",
            C::Interrupted => "interrupted",
        }
    }
}

impl From<Reason> for ErrorCode {
    /// The one place an engine [`Reason`] becomes a wire code.
    fn from(r: Reason) -> ErrorCode {
        use ErrorCode as C;
        match r {
            Reason::InvalidField => C::InvalidField,
            Reason::InvalidQuery => C::InvalidQuery,
            Reason::InvalidJointMap => C::InvalidJointMap,
            Reason::ParseError => C::ParseError,
            Reason::LimitExceeded => C::LimitExceeded,
            Reason::UnreadableFile => C::UnreadableFile,
            Reason::UnsupportedFormat => C::UnsupportedFormat,
            Reason::MissingSkeleton => C::MissingSkeleton,
            Reason::MissingJoints => C::MissingJoints,
            Reason::MissingMarkers => C::MissingMarkers,
            Reason::InvalidUpload => C::InvalidUpload,
            Reason::DamagedStore => C::DamagedStore,
            Reason::Interrupted => C::Interrupted,
            // `Reason` is non-exhaustive only for other crates.
            Reason::Internal => C::Internal,
        }
    }
}

/// The JSON body of every error response.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ErrorBody {
    /// Stable machine-readable code (one status each).
    pub code: ErrorCode,
    /// What went wrong, for people.
    pub message: String,
    /// Structured details (e.g. per-file parse errors with line numbers), or null.
    pub details: Option<serde_json::Value>,
}

/// An error on its way to becoming a response.
#[derive(Debug)]
pub struct ApiError {
    /// The status.
    pub status: StatusCode,
    /// The body.
    pub body: ErrorBody,
    /// Seconds for a `Retry-After` header (503s).
    pub retry_after_s: Option<u64>,
}

impl ApiError {
    /// An error with no details; its status is the code's.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> ApiError {
        ApiError {
            status: code.status(),
            body: ErrorBody {
                code,
                message: message.into(),
                details: None,
            },
            retry_after_s: None,
        }
    }

    /// Adds a `Retry-After` header.
    pub fn with_retry_after(mut self, seconds: u64) -> ApiError {
        self.retry_after_s = Some(seconds.max(1));
        self
    }

    /// Adds details.
    pub fn with_details(mut self, details: serde_json::Value) -> ApiError {
        self.body.details = Some(details);
        self
    }
}

/// 422 `invalid_field`: a value the request gives is not acceptable.
pub fn invalid_field(message: impl Into<String>) -> ApiError {
    ApiError::new(ErrorCode::InvalidField, message)
}

/// A request's `limit`: `default` when absent, else `1..=max` or 422
/// `invalid_field` (never clamped). Every list and every ranked answer
/// checks its limit here.
pub fn check_limit(limit: Option<usize>, default: usize, max: usize) -> ApiResult<usize> {
    match limit {
        None => Ok(default),
        Some(l) if (1..=max).contains(&l) => Ok(l),
        Some(l) => Err(invalid_field(format!("limit {l} is not in 1..={max}"))),
    }
}

/// The generic answer to a 5xx whose cause went to the log.
pub(crate) fn internal() -> ApiError {
    ApiError::new(ErrorCode::Internal, "internal error; see the server log")
}

fn disk_full() -> ApiError {
    ApiError::new(
        ErrorCode::InsufficientStorage,
        "the disk of the store is full; nothing of this request was kept",
    )
}

impl From<Error> for ApiError {
    fn from(e: Error) -> ApiError {
        use ErrorCode as C;
        match e {
            Error::Mocap(ref m) if m.limit_key().is_some() => {
                let fe = crate::engine::FileError::from_mocap("", m);
                ApiError::new(C::LimitExceeded, e.to_string())
                    .with_details(serde_json::json!({ "limit": m.limit_key(), "line": fe.line }))
            }
            Error::Mocap(ref m) => {
                let fe = crate::engine::FileError::from_mocap("", m);
                ApiError::new(ErrorCode::from(fe.reason), e.to_string())
                    .with_details(serde_json::json!({ "line": fe.line }))
            }
            Error::Uploads(files) => {
                let first = files.first().map(|f| f.message.clone()).unwrap_or_default();
                let code = match files.first() {
                    Some(f0) if files.iter().all(|f| f.reason == f0.reason) => {
                        ErrorCode::from(f0.reason)
                    }
                    _ => C::InvalidUpload,
                };
                let n = files.len();
                let files: Vec<crate::http::wire::FileError> =
                    files.into_iter().map(Into::into).collect();
                ApiError::new(code, format!("{n} file(s) could not be read: {first}"))
                    .with_details(serde_json::json!({ "files": files }))
            }
            Error::BadRequest { reason, message } => ApiError::new(reason.into(), message),
            Error::NotFound { .. } => ApiError::new(C::NotFound, e.to_string()),
            Error::Conflict(m) => ApiError::new(C::Conflict, m),
            Error::LimitExceeded { limit, ref message } => {
                ApiError::new(C::LimitExceeded, message.clone())
                    .with_details(serde_json::json!({ "limit": limit }))
            }
            Error::Unavailable {
                ref message,
                retry_after_s,
            } => ApiError::new(C::Overloaded, message.clone()).with_retry_after(retry_after_s),
            Error::InsufficientStorage(m) => {
                tracing::error!(error = %m, "disk full");
                disk_full()
            }
            Error::Cancelled(m) => {
                ApiError::new(C::Cancelled, format!("the request was cancelled: {m}"))
            }
            Error::Store(ref se) if se.is_no_space() => {
                tracing::error!(error = %e, "disk full");
                disk_full()
            }
            Error::Store(StoreError::MissingBlob(ref h) | StoreError::DamagedBlob(ref h)) => {
                tracing::error!(error = %e, "damaged store");
                ApiError::new(
                    C::DamagedStore,
                    format!(
                        "a stored file ({h}) is missing or damaged; restore it from a backup \
                         (relmo restore) or delete the motion"
                    ),
                )
            }
            Error::Store(_) | Error::Internal(_) => {
                tracing::error!(error = %e, "internal error");
                internal()
            }
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let mut res = (self.status, Json(self.body)).into_response();
        if let Some(s) = self.retry_after_s {
            res.headers_mut()
                .insert(axum::http::header::RETRY_AFTER, s.into());
        }
        res
    }
}

/// Result type of the handlers.
pub type ApiResult<T> = Result<T, ApiError>;

/// The error responses every route can give, for the OpenAPI spec.
#[derive(utoipa::IntoResponses)]
pub enum CommonErrors {
    /// The request is malformed (bad JSON, a file that does not parse: see `details`).
    #[response(status = 400)]
    BadRequest(ErrorBody),
    /// A write without the configured API key.
    #[response(status = 401)]
    Unauthorized(ErrorBody),
    /// No such resource.
    #[response(status = 404)]
    NotFound(ErrorBody),
    /// The body is larger than `server.body_limit_mb`.
    #[response(status = 413)]
    TooLarge(ErrorBody),
    /// The body's content type is not the one this route takes.
    #[response(status = 415)]
    UnsupportedMediaType(ErrorBody),
    /// A field has an invalid value.
    #[response(status = 422)]
    Unprocessable(ErrorBody),
    /// An internal failure (logged).
    #[response(status = 500)]
    Internal(ErrorBody),
    /// At capacity (the upload queue is full, too many bodies being read) or
    /// cancelled: retry after the `Retry-After` header's seconds.
    #[response(status = 503, headers(("Retry-After" = u64, description = "Seconds to wait before retrying")))]
    Unavailable(ErrorBody),
    /// The disk of the store is full: nothing of the request was kept.
    #[response(status = 507)]
    InsufficientStorage(ErrorBody),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_names_each_code_once_as_serde_does() {
        let mut seen = std::collections::HashSet::new();
        for c in ErrorCode::ALL {
            assert!(seen.insert(c.as_str()), "{c:?} twice");
            assert_eq!(serde_json::to_value(c).unwrap(), c.as_str(), "{c:?}");
            let back: ErrorCode = serde_json::from_value(c.as_str().into()).unwrap();
            assert_eq!(back, c);
        }
    }

    /// Each engine reason becomes the wire code of the same name, so a
    /// task's stored error (the reason's serde name) and its answer agree,
    /// and no reason answers `internal` by accident.
    #[test]
    fn every_reason_is_the_code_of_its_name() {
        for r in Reason::ALL {
            let code = ErrorCode::from(r);
            assert_eq!(serde_json::to_value(r).unwrap(), code.as_str(), "{r:?}");
            assert!(
                r == Reason::Internal || code != ErrorCode::Internal,
                "{r:?}"
            );
        }
        // a stored name this build does not know still decodes
        let r: Reason = serde_json::from_value("no_such_reason".into()).unwrap();
        assert_eq!(r, Reason::Internal);
    }
}

#[cfg(test)]
mod readme {
    use super::ErrorCode;

    /// README.md's table gives each code under its status.
    #[test]
    fn the_readme_table_is_the_code_table() {
        let readme =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
        for c in ErrorCode::ALL {
            let row = readme
                .lines()
                .find(|l| l.starts_with('|') && l.contains(&format!("`{}`", c.as_str())))
                .unwrap_or_else(|| panic!("README.md's error table lacks `{}`", c.as_str()));
            assert!(
                row.starts_with(&format!("| {} |", c.status().as_u16())),
                "`{}` is under the wrong status in README.md: {row}",
                c.as_str()
            );
        }
    }
}
