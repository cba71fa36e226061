//! The one place that turns errors into HTTP responses.
//!
//! Every error body is `{"code", "message", "details"}` ([`ErrorBody`]) with a
//! stable `code`. 5xx errors are logged with their cause and answered with a
//! generic message.

use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::Serialize;
use utoipa::ToSchema;

use crate::engine::Error;
use crate::store::StoreError;

/// The JSON body of every error response.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ErrorBody {
    /// Stable machine-readable code, e.g. `parse_error`, `not_found`.
    pub code: String,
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
    /// An error with no details.
    pub fn new(status: StatusCode, code: &str, message: impl Into<String>) -> ApiError {
        ApiError {
            status,
            body: ErrorBody {
                code: code.into(),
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

impl From<Error> for ApiError {
    fn from(e: Error) -> ApiError {
        use crate::mocap::Error as M;
        match e {
            Error::Mocap(ref m) if m.limit_key().is_some() => {
                let fe = crate::engine::FileError::from_mocap("", m);
                ApiError::new(
                    StatusCode::UNPROCESSABLE_ENTITY,
                    "limit_exceeded",
                    e.to_string(),
                )
                .with_details(serde_json::json!({ "limit": m.limit_key(), "line": fe.line }))
            }
            Error::Mocap(ref m) => {
                let fe = crate::engine::FileError::from_mocap("", m);
                let status = match m {
                    M::JointMap { .. } => StatusCode::UNPROCESSABLE_ENTITY,
                    _ => StatusCode::BAD_REQUEST,
                };
                ApiError::new(status, &fe.code, e.to_string())
                    .with_details(serde_json::json!({ "line": fe.line }))
            }
            Error::Uploads(files) => {
                let first = files.first().map(|f| f.message.clone()).unwrap_or_default();
                let code = if files.iter().all(|f| f.code == files[0].code) {
                    files[0].code.clone()
                } else {
                    "invalid_upload".into()
                };
                ApiError::new(
                    StatusCode::BAD_REQUEST,
                    &code,
                    format!("{} file(s) could not be read: {first}", files.len()),
                )
                .with_details(serde_json::json!({ "files": files }))
            }
            Error::BadRequest { code, message } => {
                let status = if code == "invalid_field" {
                    StatusCode::UNPROCESSABLE_ENTITY
                } else {
                    StatusCode::BAD_REQUEST
                };
                ApiError::new(status, code, message)
            }
            Error::NotFound { .. } => {
                ApiError::new(StatusCode::NOT_FOUND, "not_found", e.to_string())
            }
            Error::Conflict(m) => ApiError::new(StatusCode::CONFLICT, "conflict", m),
            Error::LimitExceeded { limit, ref message } => ApiError::new(
                StatusCode::UNPROCESSABLE_ENTITY,
                "limit_exceeded",
                message.clone(),
            )
            .with_details(serde_json::json!({ "limit": limit })),
            Error::Unavailable {
                ref message,
                retry_after_s,
            } => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "overloaded",
                message.clone(),
            )
            .with_retry_after(retry_after_s),
            Error::InsufficientStorage(m) => {
                tracing::error!(error = %m, "disk full");
                ApiError::new(
                    StatusCode::INSUFFICIENT_STORAGE,
                    "insufficient_storage",
                    "the disk of the store is full; nothing of this request was kept",
                )
            }
            Error::Cancelled(m) => ApiError::new(
                StatusCode::SERVICE_UNAVAILABLE,
                "cancelled",
                format!("the request was cancelled: {m}"),
            ),
            Error::Store(ref se) if se.is_no_space() => {
                tracing::error!(error = %e, "disk full");
                ApiError::new(
                    StatusCode::INSUFFICIENT_STORAGE,
                    "insufficient_storage",
                    "the disk of the store is full; nothing of this request was kept",
                )
            }
            Error::Store(StoreError::MissingBlob(ref h) | StoreError::DamagedBlob(ref h)) => {
                tracing::error!(error = %e, "damaged store");
                ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "damaged_store",
                    format!(
                        "a stored file ({h}) is missing or damaged; restore it from a backup \
                         (relmo restore) or delete the motion"
                    ),
                )
            }
            Error::Store(_) | Error::Internal(_) => {
                tracing::error!(error = %e, "internal error");
                ApiError::new(
                    StatusCode::INTERNAL_SERVER_ERROR,
                    "internal",
                    "internal error; see the server log",
                )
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
    BadRequest(#[to_schema] ErrorBody),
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
