//! Corpus tables: the shared corpus' `labels.csv` and the manifests the
//! command line reads (`relmo index build --manifest`, `relmo template learn
//! --manifest`, `relmo retrieve --manifest`, `relmo ingest --labels`), read
//! by one reader with one rule, which the tests use too.
//!
//! # The rule
//!
//! * **Shape.** Blank lines and lines starting with `#` are skipped. If the
//!   first remaining line has a `path` cell, it is a header naming the
//!   columns (any order, case-insensitive, others ignored): `path`
//!   (required), `format`, `skeleton`, `fps`, `frames`, `label`, `subject`.
//!   Otherwise there is no header and the columns are `path,skeleton`.
//!   Cells are split at commas and trimmed; an empty cell is no value.
//! * **Paths** (`path`, `skeleton`) relative to the table resolve against
//!   the table's folder; absolute ones are kept as they are.
//! * **Format**: the `format` cell (`amc`, `bvh`, `c3d`, `asf`), else the
//!   path's extension; `None` when neither names one.
//! * **Skeleton**: the `skeleton` cell, for AMC rows only, when it names an
//!   `.asf` file (the corpus' BVH rows name the BVH itself there).
//! * **Frame rate**: a non-empty `fps` cell must be a positive number. It
//!   is the rate to read an AMC file at ([`CorpusRow::fps_override`]: AMC
//!   carries none); BVH and C3D files carry their own, which the cell
//!   only describes.
//! * **Errors** name the table and the 1-based line: a row without a path,
//!   an `fps` or `frames` cell that is not a number.

use std::path::{Path, PathBuf};

use crate::mocap::{LoadOptions, MocapFormat};

/// One row of a corpus table, resolved by the module's rule.
#[derive(Debug, Clone, PartialEq)]
pub struct CorpusRow {
    /// 1-based line in the table.
    pub line: usize,
    /// The motion file, resolved against the table's folder.
    pub path: PathBuf,
    /// The path as the table writes it.
    pub rel: String,
    /// The file's format: the `format` cell, else the extension.
    pub format: Option<MocapFormat>,
    /// The ASF skeleton of an AMC row, resolved.
    pub skeleton: Option<PathBuf>,
    /// The `fps` cell.
    pub fps: Option<f64>,
    /// The `frames` cell.
    pub frames: Option<usize>,
    /// The `label` cell.
    pub label: Option<String>,
    /// The `subject` cell (the performer).
    pub subject: Option<String>,
}

impl CorpusRow {
    /// Whether the row is an AMC or BVH motion (not C3D markers, not a
    /// skeleton, not an unknown format).
    pub fn is_skeletal_motion(&self) -> bool {
        matches!(self.format, Some(MocapFormat::Amc | MocapFormat::Bvh))
    }

    /// The frame rate to read the file at: the `fps` cell of an AMC row,
    /// else `None` (the file's own rate).
    pub fn fps_override(&self) -> Option<f64> {
        (self.format == Some(MocapFormat::Amc))
            .then_some(self.fps)
            .flatten()
    }

    /// The options to read the row's motion with ([`crate::mocap::load()`]):
    /// [`CorpusRow::fps_override`], everything else the default.
    pub fn load_options(&self) -> LoadOptions {
        LoadOptions {
            fps: self.fps_override(),
            ..LoadOptions::default()
        }
    }
}

/// A corpus table that cannot be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CorpusError {
    /// The file could not be read.
    #[error("{}: {source}", path.display())]
    Io {
        /// The table.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A row breaks the rule.
    #[error("{}:{line}: {message}", path.display())]
    Row {
        /// The table.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// What is wrong.
        message: String,
    },
}

/// Whether a table must start with a header.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Header {
    /// A header naming `path`, or none and the columns `path,skeleton`
    /// (manifests).
    Optional,
    /// A header naming `path` (a labels CSV): without one the table is
    /// refused, at line 1.
    Required,
}

/// Reads a corpus table from a file ([`parse`], paths resolved against its
/// folder), with or without a header.
pub fn read(path: &Path) -> Result<Vec<CorpusRow>, CorpusError> {
    read_with(path, Header::Optional)
}

/// [`read`] with a [`Header`] rule.
pub fn read_with(path: &Path, header: Header) -> Result<Vec<CorpusRow>, CorpusError> {
    let text = std::fs::read_to_string(path).map_err(|source| CorpusError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse(&text, path, header)
}

/// Parses the text of the corpus table `path` by the module's rule; `path`
/// names the table in errors and its folder resolves relative paths. No IO.
pub fn parse(text: &str, path: &Path, header: Header) -> Result<Vec<CorpusRow>, CorpusError> {
    let base = path.parent().unwrap_or(Path::new(""));
    let bad = |line: usize, message: String| CorpusError::Row {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l))
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'))
        .peekable();
    let cells = |l: &str| -> Vec<String> { l.split(',').map(|c| c.trim().to_string()).collect() };
    let mut cols = Columns {
        path: 0,
        skeleton: Some(1),
        ..Columns::default()
    };
    if header == Header::Required && lines.peek().is_none() {
        return Err(bad(
            1,
            "empty file: expected a header with a `path` column".into(),
        ));
    }
    if let Some(&(first_line, first)) = lines.peek() {
        let names: Vec<String> = cells(first)
            .into_iter()
            .map(|c| c.to_ascii_lowercase())
            .collect();
        let p = names.iter().position(|c| c == "path");
        if p.is_none() && header == Header::Required {
            return Err(bad(
                first_line,
                format!("header \"{}\" has no `path` column", first.trim()),
            ));
        }
        if let Some(p) = p {
            let col = |n: &str| names.iter().position(|c| c == n);
            cols = Columns {
                path: p,
                format: col("format"),
                skeleton: col("skeleton"),
                fps: col("fps"),
                frames: col("frames"),
                label: col("label"),
                subject: col("subject"),
            };
            lines.next();
        }
    }
    let mut out = Vec::new();
    for (line, l) in lines {
        let c = cells(l);
        let get = |i: Option<usize>| {
            i.and_then(|i| c.get(i))
                .map(String::as_str)
                .filter(|s| !s.is_empty())
        };
        let Some(rel) = get(Some(cols.path)) else {
            return Err(bad(line, format!("no path in column {}", cols.path + 1)));
        };
        let resolved = base.join(rel);
        let format = match get(cols.format) {
            Some(f) => MocapFormat::from_name(&f.to_ascii_lowercase()),
            None => extension(&resolved)
                .as_deref()
                .and_then(MocapFormat::from_name),
        };
        let skeleton = get(cols.skeleton)
            .map(|s| base.join(s))
            .filter(|s| format == Some(MocapFormat::Amc) && extension(s).as_deref() == Some("asf"));
        let fps = match get(cols.fps) {
            None => None,
            Some(f) => Some(
                f.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or_else(|| bad(line, format!("fps \"{f}\" is not a frame rate")))?,
            ),
        };
        let frames = match get(cols.frames) {
            None => None,
            Some(f) => Some(
                f.parse::<usize>()
                    .map_err(|_| bad(line, format!("frames \"{f}\" is not a number of frames")))?,
            ),
        };
        out.push(CorpusRow {
            line,
            path: resolved,
            rel: rel.to_string(),
            format,
            skeleton,
            fps,
            frames,
            label: get(cols.label).map(str::to_string),
            subject: get(cols.subject).map(str::to_string),
        });
    }
    Ok(out)
}

/// Column indices of a table.
#[derive(Default)]
struct Columns {
    path: usize,
    format: Option<usize>,
    skeleton: Option<usize>,
    fps: Option<usize>,
    frames: Option<usize>,
    label: Option<usize>,
    subject: Option<usize>,
}

fn extension(p: &Path) -> Option<String> {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(text: &str) -> Vec<CorpusRow> {
        parse(text, Path::new("/data/labels.csv"), Header::Optional).unwrap()
    }

    fn error(text: &str) -> String {
        parse(text, Path::new("/data/labels.csv"), Header::Optional)
            .unwrap_err()
            .to_string()
    }

    const HEADER: &str = "path,format,skeleton,fps,frames,label,subject,source\n";

    #[test]
    fn a_relative_path_resolves_against_the_table_and_an_absolute_one_stays() {
        let r = rows(&format!(
            "{HEADER}cmu/01/01_01.amc,amc,cmu/01/01.asf,120.0,300,walk,cmu-01,x\n\
             /elsewhere/run.bvh,bvh,/elsewhere/run.bvh,30,10,run,,\n"
        ));
        assert_eq!(r[0].path, Path::new("/data/cmu/01/01_01.amc"));
        assert_eq!(r[0].rel, "cmu/01/01_01.amc");
        assert_eq!(
            r[0].skeleton.as_deref(),
            Some(Path::new("/data/cmu/01/01.asf"))
        );
        assert_eq!(r[0].format, Some(MocapFormat::Amc));
        assert_eq!(r[0].frames, Some(300));
        assert_eq!(r[0].label.as_deref(), Some("walk"));
        assert_eq!(r[0].subject.as_deref(), Some("cmu-01"));
        assert_eq!(r[0].line, 2);
        assert_eq!(r[1].path, Path::new("/elsewhere/run.bvh"));
        // a BVH row's skeleton cell names the BVH itself: no skeleton
        assert_eq!(r[1].skeleton, None);
        assert_eq!(r[1].subject, None);
    }

    #[test]
    fn the_fps_cell_is_the_rate_of_amc_rows_only() {
        let r = rows(&format!(
            "{HEADER}a.amc,amc,a.asf,60,,,,\nb.bvh,bvh,b.bvh,30,,,,\nc.c3d,c3d,,100,,,,\n"
        ));
        assert_eq!(r[0].fps_override(), Some(60.0));
        assert_eq!(r[0].load_options().fps, Some(60.0));
        assert_eq!((r[1].fps, r[1].fps_override()), (Some(30.0), None));
        assert_eq!((r[2].fps, r[2].fps_override()), (Some(100.0), None));
        assert!(r[0].is_skeletal_motion() && r[1].is_skeletal_motion());
        assert!(!r[2].is_skeletal_motion());
    }

    #[test]
    fn a_missing_fps_column_gives_no_rate() {
        let r = rows("label,path,skeleton\nwalk,a.amc,a.asf\n");
        assert_eq!(r[0].fps, None);
        assert_eq!(r[0].fps_override(), None);
        assert_eq!(r[0].format, Some(MocapFormat::Amc));
        assert_eq!(r[0].skeleton.as_deref(), Some(Path::new("/data/a.asf")));
    }

    #[test]
    fn without_a_header_the_columns_are_path_and_skeleton() {
        let r = rows("# clips\n\nx/a.AMC,x/a.asf\nb.bvh\n");
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].line, 3);
        assert_eq!(r[0].format, Some(MocapFormat::Amc));
        assert_eq!(r[0].skeleton.as_deref(), Some(Path::new("/data/x/a.asf")));
        assert_eq!(
            (r[1].format, r[1].skeleton.clone()),
            (Some(MocapFormat::Bvh), None)
        );
    }

    #[test]
    fn a_bad_row_names_its_line() {
        assert_eq!(
            error(&format!(
                "{HEADER}a.amc,amc,a.asf,120,,,,\n\nb.amc,amc,b.asf,fast,,,,\n"
            )),
            "/data/labels.csv:4: fps \"fast\" is not a frame rate"
        );
        assert_eq!(
            error(&format!("{HEADER},amc,a.asf,120,,,,\n")),
            "/data/labels.csv:2: no path in column 1"
        );
        assert_eq!(
            error(&format!("{HEADER}a.amc,amc,a.asf,120,-3,,,\n")),
            "/data/labels.csv:2: frames \"-3\" is not a number of frames"
        );
        assert_eq!(
            error(&format!("{HEADER}a.amc,amc,a.asf,0,,,,\n")),
            "/data/labels.csv:2: fps \"0\" is not a frame rate"
        );
    }

    #[test]
    fn a_required_header_must_name_path() {
        let req = |t: &str| {
            parse(t, Path::new("l.csv"), Header::Required)
                .unwrap_err()
                .to_string()
        };
        assert_eq!(
            req("file,label\nx,y\n"),
            "l.csv:1: header \"file,label\" has no `path` column"
        );
        assert_eq!(
            req("\n"),
            "l.csv:1: empty file: expected a header with a `path` column"
        );
        let r = parse(
            "PATH,Label\nx.bvh,y\n",
            Path::new("l.csv"),
            Header::Required,
        )
        .unwrap();
        assert_eq!(r[0].path, Path::new("x.bvh"));
        assert_eq!(r[0].label.as_deref(), Some("y"));
    }

    #[test]
    fn an_unknown_format_is_none() {
        let r = rows("path,format\na.fbx,\nb.dat,fbx\n");
        assert_eq!((r[0].format, r[1].format), (None, None));
    }
}
