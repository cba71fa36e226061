//! The API's own types: what answers show, converted from the store's and
//! the engine's types (`From`), so the on-disk format, the engine and the
//! public API change apart. Every schema of `openapi/openapi.json` that an
//! answer uses is declared here or beside its handler in `http/`; nothing
//! below `http` derives `utoipa::ToSchema`.
//!
//! Frames: every `start_frame`/`end_frame` (and `from_frame`/`to_frame`) is
//! at the motion's native rate, with seconds beside it; a 30 Hz index is
//! named as such (`start_frame_30`, `curve_fps`).

pub(crate) mod int;
mod motions;
mod queries;
mod tasks;
mod templates;

pub use motions::Motion;
pub use queries::{QueryHit, QueryResult};
pub use tasks::{FileError, Task, TaskProgress, TaskState};
pub use templates::{
    Annotation, Calibration, ClassRank, Classification, ExampleRef, Template, TemplateHit,
    TemplateMatrix,
};
