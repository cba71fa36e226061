//! Where a planned file's label, skeleton and frame rate come from: a
//! labels CSV read by [`crate::corpus`] (a header naming `path` required),
//! or the name of the file's folder.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::IngestError;
use crate::corpus::{self, CorpusError, Header};

/// Where labels come from.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum LabelSource {
    /// No labels.
    #[default]
    None,
    /// The name of the folder holding each file (none for files directly in DIR).
    FromDir,
    /// A CSV with a header naming a `path` column and optionally `label`,
    /// `skeleton`, `fps` and `format` (paths relative to the CSV's folder;
    /// the shared corpus' `labels.csv` has this shape).
    Csv(PathBuf),
}

/// What a labels CSV says of one file.
#[derive(Debug, Default, Clone)]
pub(super) struct LabelRow {
    pub(super) label: Option<String>,
    /// Its ASF (AMC rows; [`crate::corpus`]'s rule).
    pub(super) skeleton: Option<PathBuf>,
    /// Its frame rate (AMC rows).
    pub(super) fps: Option<f64>,
}

pub(super) fn canonical(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Reads a labels CSV into canonical path → row (a later row of the same
/// file wins).
pub(super) fn read_labels(csv: &Path) -> Result<HashMap<PathBuf, LabelRow>, IngestError> {
    let rows = corpus::read_with(csv, Header::Required).map_err(|e| match e {
        CorpusError::Io { path, source } => IngestError::Io { path, source },
        CorpusError::Row {
            path,
            line,
            message,
        } => IngestError::Labels {
            path,
            line,
            message,
        },
    })?;
    Ok(rows
        .into_iter()
        .map(|r| {
            let row = LabelRow {
                fps: r.fps_override(),
                skeleton: r.skeleton,
                label: r.label,
            };
            (canonical(&r.path), row)
        })
        .collect())
}

/// The label of the file `p` found under `dir`: by `source`, with `row`
/// what the labels CSV says of it.
pub(super) fn label_of(
    source: &LabelSource,
    row: &LabelRow,
    p: &Path,
    dir: &Path,
) -> Option<String> {
    match source {
        LabelSource::None => None,
        LabelSource::FromDir => p
            .parent()
            .filter(|d| *d != dir)
            .and_then(|d| d.file_name())
            .map(|n| n.to_string_lossy().into_owned()),
        LabelSource::Csv(_) => row.label.clone(),
    }
}
