//! Upload tasks as answers show them.

use serde::Serialize;
use utoipa::ToSchema;

use crate::engine::tasks::FileErrorRecord;
use crate::engine::{self, TaskView};
use crate::http::ErrorCode;

/// Where a task is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TaskState {
    /// Waiting to run.
    Enqueued,
    /// Running.
    Processing,
    /// Done, every item stored (or already present).
    Succeeded,
    /// Done, some items failed (see `errors`).
    Failed,
}

impl From<engine::TaskState> for TaskState {
    fn from(s: engine::TaskState) -> TaskState {
        match s {
            engine::TaskState::Enqueued => TaskState::Enqueued,
            engine::TaskState::Processing => TaskState::Processing,
            engine::TaskState::Succeeded => TaskState::Succeeded,
            engine::TaskState::Failed => TaskState::Failed,
        }
    }
}

/// How far a task got.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, ToSchema)]
pub struct TaskProgress {
    /// Items finished.
    pub done: usize,
    /// Items in all.
    pub total: usize,
    /// Frames processed so far.
    pub frames: usize,
}

/// One uploaded file that failed.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct FileError {
    /// The file's name as uploaded.
    pub file: String,
    /// The line, when the problem is tied to one (1-based).
    pub line: Option<usize>,
    /// Stable code of the problem.
    pub code: ErrorCode,
    /// What is wrong.
    pub message: String,
}

impl From<FileErrorRecord> for FileError {
    fn from(e: FileErrorRecord) -> FileError {
        FileError {
            file: e.file,
            line: e.line,
            code: e.code.into(),
            message: e.message,
        }
    }
}

impl From<engine::FileError> for FileError {
    fn from(e: engine::FileError) -> FileError {
        FileError {
            file: e.file,
            line: e.line,
            code: e.reason.into(),
            message: e.message,
        }
    }
}

/// An upload task: `GET /v1/tasks/{id}` until `state` is `succeeded` or
/// `failed`.
#[derive(Debug, Clone, PartialEq, Serialize, ToSchema)]
pub struct Task {
    /// Task id.
    pub id: String,
    /// What the task does (`ingest`).
    pub kind: String,
    /// Where it is.
    pub state: TaskState,
    /// How far it got.
    pub progress: TaskProgress,
    /// Motions stored by this task.
    pub motion_ids: Vec<String>,
    /// Uploads that were already stored, by their existing id.
    pub duplicates: Vec<String>,
    /// Items that failed.
    pub errors: Vec<FileError>,
    /// When it was enqueued (seconds since the Unix epoch).
    pub enqueued_at: u64,
    /// When it finished.
    pub finished_at: Option<u64>,
}

impl From<TaskView> for Task {
    fn from(t: TaskView) -> Task {
        Task {
            id: t.id,
            kind: t.kind,
            state: t.state.into(),
            progress: TaskProgress {
                done: t.progress.done,
                total: t.progress.total,
                frames: t.progress.frames,
            },
            motion_ids: t.motion_ids,
            duplicates: t.duplicates,
            errors: t.errors.into_iter().map(FileError::from).collect(),
            enqueued_at: t.enqueued_at,
            finished_at: t.finished_at,
        }
    }
}
