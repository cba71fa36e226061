//! Bulk ingest of a folder into a running server (`relmo ingest DIR --server URL`).
//!
//! 1. [`plan`] walks the folder (recursively, in sorted order) for `.amc`,
//!    `.bvh` and `.c3d` files (C3D with `--marker-map`, or the map the
//!    server finds for its labels), finds each AMC's skeleton, its label and frame rate, and
//!    hashes every file (SHA-256, the server's `motion_blob`).
//! 2. [`run`] lists the server's catalogue and skips every file whose content
//!    is already stored, so an interrupted ingest re-run continues where it
//!    stopped without uploading anything twice. The rest goes up in batches of
//!    files sharing a skeleton, label and rate (`POST /v1/motions`), up to
//!    `jobs` batches in flight; each batch's task is polled until it ends.
//! 3. A file the server cannot parse rejects its whole request (400 with the
//!    file and line in `details.files`): the file is recorded as failed and
//!    the rest of the batch is sent again without it.
//!
//! Skeletons of AMC files, first match wins: `--skeleton`; the `skeleton`
//! column of the `--labels` CSV; the `.asf` in the AMC's folder or, if none,
//! the nearest parent folder (up to DIR) that has one — of several, the one
//! whose file stem starts the AMC's name (`HDM_bd.asf` for
//! `HDM_bd_kick_001_120.amc`).
//!
//! "Already stored" means a stored motion has the same file content; if that
//! content was stored with another skeleton or frame rate it is still skipped.
//!
//! The modules: [`plan`] (the walk, skeletons, hashes), `labels` (where a
//! file's label, skeleton and rate come from) and `run` (batches, uploads
//! and the retry protocol of a rejected request).

use std::path::PathBuf;
use std::time::Duration;

use super::ClientError;

mod labels;
mod plan;
mod run;

pub use labels::LabelSource;
pub use plan::plan;
pub use run::run;

/// Options of an ingest.
#[derive(Debug, Clone)]
pub struct IngestOptions {
    /// The ASF of every AMC file (overrides the search).
    pub skeleton: Option<PathBuf>,
    /// Labels.
    pub labels: LabelSource,
    /// Frame rate of AMC files without one from the labels CSV (server default 120 Hz).
    pub fps: Option<f64>,
    /// The built-in marker map of the C3D files (default: the server's guess).
    pub marker_map: Option<String>,
    /// Most files per request.
    pub batch: usize,
    /// Requests in flight at once.
    pub jobs: usize,
    /// How often a task is polled.
    pub poll: Duration,
}

impl Default for IngestOptions {
    fn default() -> Self {
        IngestOptions {
            skeleton: None,
            labels: LabelSource::None,
            fps: None,
            marker_map: None,
            batch: 32,
            jobs: 8,
            poll: Duration::from_millis(100),
        }
    }
}

/// What can stop an ingest as a whole (single files that fail are [`Failure`]s).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum IngestError {
    /// A file or folder could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The path.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The labels CSV is malformed.
    #[error("{}:{line}: {message}", path.display())]
    Labels {
        /// The CSV.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An option is out of range.
    #[error("{0}")]
    Options(String),
    /// The server could not be reached or answered nonsense.
    #[error(transparent)]
    Client(#[from] ClientError),
}

/// One motion file found and hashed.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedFile {
    /// The file.
    pub path: PathBuf,
    /// Its path relative to DIR, with `/` (how it is reported).
    pub rel: String,
    /// Its ASF (AMC files).
    pub skeleton: Option<PathBuf>,
    /// Class label.
    pub label: Option<String>,
    /// Frame-rate override (AMC files).
    pub fps: Option<f64>,
    /// SHA-256 hex of the contents.
    pub hash: String,
}

/// A file that could not be ingested.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Failure {
    /// Path relative to DIR.
    pub file: String,
    /// The line, when the problem is tied to one.
    pub line: Option<usize>,
    /// Stable code (the server's, or `no_skeleton`, `unreadable_file`).
    pub code: String,
    /// What is wrong (without the file and line prefix).
    pub message: String,
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}: {}", self.file, self.message),
            None => write!(f, "{}: {}", self.file, self.message),
        }
    }
}

/// The files to ingest, and those that cannot be (no skeleton, unreadable).
#[derive(Debug, Clone, Default)]
pub struct IngestPlan {
    /// Files to check against the server and upload.
    pub files: Vec<PlannedFile>,
    /// Files that failed before any request.
    pub failures: Vec<Failure>,
}

/// What an ingest did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct Summary {
    /// Motion files found under DIR.
    pub found: usize,
    /// Files whose content the server already had before the run (not uploaded).
    pub already_present: usize,
    /// Files sent to the server.
    pub uploaded: usize,
    /// Motions the server stored.
    pub stored: usize,
    /// Uploaded files the server found it already had (e.g. the same file twice in DIR).
    pub duplicates: usize,
    /// Frames the server processed.
    pub frames: usize,
    /// Files that failed, sorted by file.
    pub failures: Vec<Failure>,
}

/// Receives progress while [`run`] works (from several threads).
pub trait Observer: Sync {
    /// The catalogue was checked: `to_upload` files will be sent, `present` are skipped.
    fn start(&self, _to_upload: usize, _present: usize) {}
    /// `files` more files finished (stored, duplicate or failed), `frames` more frames processed.
    fn advance(&self, _files: usize, _frames: usize) {}
    /// A line worth logging (a finished batch, a failure).
    fn log(&self, _line: &str) {}
}

/// An observer that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct Silent;
impl Observer for Silent {}
