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

use std::collections::{BTreeMap, HashMap, HashSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Duration;

use super::{Client, ClientError, FileFailure, UploadFile, UploadRequest};
use crate::store::sha256_hex;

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

fn ext_lower(p: &Path) -> String {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default()
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> IngestError + '_ {
    move |source| IngestError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Every file under `dir`, sorted, not following symbolic links to folders.
fn walk(dir: &Path, out: &mut Vec<PathBuf>) -> Result<(), IngestError> {
    let mut entries: Vec<_> = std::fs::read_dir(dir)
        .map_err(io_err(dir))?
        .collect::<Result<_, _>>()
        .map_err(io_err(dir))?;
    entries.sort_by_key(|e| e.file_name());
    for e in entries {
        let ft = e.file_type().map_err(io_err(&e.path()))?;
        if ft.is_dir() {
            walk(&e.path(), out)?;
        } else {
            out.push(e.path());
        }
    }
    Ok(())
}

#[derive(Debug, Default, Clone)]
struct LabelRow {
    label: Option<String>,
    skeleton: Option<PathBuf>,
    fps: Option<f64>,
}

fn canonical(p: &Path) -> PathBuf {
    std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf())
}

/// Reads a labels CSV into canonical path → row.
fn read_labels(csv: &Path) -> Result<HashMap<PathBuf, LabelRow>, IngestError> {
    let text = std::fs::read_to_string(csv).map_err(io_err(csv))?;
    let base = csv.parent().unwrap_or(Path::new("."));
    let bad = |line: usize, message: String| IngestError::Labels {
        path: csv.to_path_buf(),
        line,
        message,
    };
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty());
    let Some((_, header)) = lines.next() else {
        return Err(bad(
            1,
            "empty file: expected a header with a `path` column".into(),
        ));
    };
    let cols: Vec<String> = header
        .split(',')
        .map(|c| c.trim().to_ascii_lowercase())
        .collect();
    let col = |name: &str| cols.iter().position(|c| c == name);
    let Some(pi) = col("path") else {
        return Err(bad(
            1,
            format!("header \"{}\" has no `path` column", header.trim()),
        ));
    };
    let (li, si, fi, fmi) = (col("label"), col("skeleton"), col("fps"), col("format"));
    let mut out = HashMap::new();
    for (n, line) in lines {
        let c: Vec<&str> = line.split(',').map(str::trim).collect();
        let get = |i: Option<usize>| i.and_then(|i| c.get(i)).copied().filter(|s| !s.is_empty());
        let Some(p) = get(Some(pi)) else {
            return Err(bad(n + 1, "no path".into()));
        };
        let path = base.join(p);
        let is_amc = match get(fmi) {
            Some(f) => f.eq_ignore_ascii_case("amc"),
            None => ext_lower(&path) == "amc",
        };
        let fps = match get(fi) {
            Some(f) if is_amc => Some(
                f.parse::<f64>()
                    .ok()
                    .filter(|x| x.is_finite() && *x > 0.0)
                    .ok_or_else(|| bad(n + 1, format!("fps \"{f}\" is not a frame rate")))?,
            ),
            _ => None,
        };
        let skeleton = get(si)
            .map(|s| base.join(s))
            .filter(|s| is_amc && ext_lower(s) == "asf");
        out.insert(
            canonical(&path),
            LabelRow {
                label: get(li).map(str::to_string),
                skeleton,
                fps,
            },
        );
    }
    Ok(out)
}

/// The ASF for `amc`: in its folder or the nearest parent up to `root`.
fn find_skeleton(
    amc: &Path,
    root: &Path,
    asfs: &BTreeMap<PathBuf, Vec<PathBuf>>,
) -> Result<PathBuf, String> {
    let stem = amc
        .file_stem()
        .map(|s| s.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let mut dir = amc.parent();
    while let Some(d) = dir {
        if let Some(cands) = asfs.get(d) {
            if cands.len() == 1 {
                return Ok(cands[0].clone());
            }
            let best = cands
                .iter()
                .filter_map(|c| {
                    let s = c.file_stem()?.to_string_lossy().to_ascii_lowercase();
                    stem.starts_with(&s).then_some((s.len(), c))
                })
                .max_by_key(|(n, _)| *n);
            return match best {
                Some((_, c)) => Ok(c.clone()),
                None => Err(format!(
                    "{} skeletons in {} and none named like the file; give --skeleton or a --labels CSV",
                    cands.len(),
                    d.display()
                )),
            };
        }
        if d == root {
            break;
        }
        dir = d.parent();
    }
    Err(
        "no .asf skeleton in its folder or a parent folder; give --skeleton or a --labels CSV"
            .into(),
    )
}

fn rel_of(path: &Path, root: &Path) -> String {
    path.strip_prefix(root)
        .unwrap_or(path)
        .components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// Finds, describes and hashes the motion files under `dir`.
pub fn plan(dir: &Path, opts: &IngestOptions) -> Result<IngestPlan, IngestError> {
    if let Some(f) = opts.fps {
        if !(f.is_finite() && f > 0.0) {
            return Err(IngestError::Options(format!(
                "--fps {f} is not a frame rate"
            )));
        }
    }
    let meta = std::fs::metadata(dir).map_err(io_err(dir))?;
    if !meta.is_dir() {
        return Err(IngestError::Options(format!(
            "{} is not a folder",
            dir.display()
        )));
    }
    let mut all = Vec::new();
    walk(dir, &mut all)?;
    let mut asfs: BTreeMap<PathBuf, Vec<PathBuf>> = BTreeMap::new();
    for p in all.iter().filter(|p| ext_lower(p) == "asf") {
        if let Some(d) = p.parent() {
            asfs.entry(d.to_path_buf()).or_default().push(p.clone());
        }
    }
    let labels = match &opts.labels {
        LabelSource::Csv(csv) => Some(read_labels(csv)?),
        _ => None,
    };
    let mut plan = IngestPlan::default();
    let mut pending = Vec::new();
    for p in all
        .iter()
        .filter(|p| matches!(ext_lower(p).as_str(), "amc" | "bvh" | "c3d"))
    {
        let rel = rel_of(p, dir);
        let is_amc = ext_lower(p) == "amc";
        let row = labels
            .as_ref()
            .and_then(|l| l.get(&canonical(p)))
            .cloned()
            .unwrap_or_default();
        let label = match &opts.labels {
            LabelSource::None => None,
            LabelSource::FromDir => p
                .parent()
                .filter(|d| *d != dir)
                .and_then(|d| d.file_name())
                .map(|n| n.to_string_lossy().into_owned()),
            LabelSource::Csv(_) => row.label.clone(),
        };
        let skeleton = if !is_amc {
            None
        } else if let Some(s) = &opts.skeleton {
            Some(s.clone())
        } else if let Some(s) = &row.skeleton {
            Some(s.clone())
        } else {
            match find_skeleton(p, dir, &asfs) {
                Ok(s) => Some(s),
                Err(message) => {
                    plan.failures.push(Failure {
                        file: rel,
                        line: None,
                        code: "no_skeleton".into(),
                        message,
                    });
                    continue;
                }
            }
        };
        pending.push(PlannedFile {
            path: p.clone(),
            rel,
            skeleton,
            label,
            fps: if is_amc { row.fps.or(opts.fps) } else { None },
            hash: String::new(),
        });
    }
    // Reading and hashing is most of planning a large folder: on every
    // core, in the folder's order.
    use rayon::prelude::*;
    let hashed: Vec<Result<PlannedFile, Failure>> = pending
        .into_par_iter()
        .map(|mut f| match std::fs::read(&f.path) {
            Ok(bytes) => {
                f.hash = sha256_hex(&bytes);
                Ok(f)
            }
            Err(e) => Err(Failure {
                file: f.rel,
                line: None,
                code: "unreadable_file".into(),
                message: e.to_string(),
            }),
        })
        .collect();
    for h in hashed {
        match h {
            Ok(f) => plan.files.push(f),
            Err(failure) => plan.failures.push(failure),
        }
    }
    Ok(plan)
}

/// Files sharing a skeleton, label and rate, with distinct base names (the
/// server reports errors by base name).
#[derive(Debug)]
struct Batch {
    skeleton: Option<PathBuf>,
    label: Option<String>,
    fps: Option<f64>,
    files: Vec<PlannedFile>,
}

fn base_name(s: &str) -> &str {
    s.rsplit(['/', '\\']).next().unwrap_or(s)
}

fn make_batches(files: Vec<PlannedFile>, size: usize) -> Vec<Batch> {
    let mut groups: Vec<Batch> = Vec::new();
    for f in files {
        let fits = |b: &Batch| {
            b.skeleton == f.skeleton
                && b.label == f.label
                && b.fps.map(f64::to_bits) == f.fps.map(f64::to_bits)
                && b.files.len() < size
                && b.files
                    .iter()
                    .all(|g| !base_name(&g.rel).eq_ignore_ascii_case(base_name(&f.rel)))
        };
        match groups.iter_mut().rev().find(|b| fits(b)) {
            Some(b) => b.files.push(f),
            None => groups.push(Batch {
                skeleton: f.skeleton.clone(),
                label: f.label.clone(),
                fps: f.fps,
                files: vec![f],
            }),
        }
    }
    groups
}

/// Strips a leading `name:line: ` or `name: ` (the server's messages repeat them).
fn strip_prefix(message: &str, name: &str, line: Option<usize>) -> String {
    let with_line = line.map(|l| format!("{name}:{l}: "));
    if let Some(p) = with_line.filter(|p| message.starts_with(p.as_str())) {
        return message[p.len()..].to_string();
    }
    message
        .strip_prefix(&format!("{name}: "))
        .unwrap_or(message)
        .to_string()
}

fn failure_of(rel: &str, f: &FileFailure) -> Failure {
    Failure {
        file: rel.to_string(),
        line: f.line,
        code: f.code.clone(),
        message: strip_prefix(&f.message, &f.file, f.line),
    }
}

#[derive(Default)]
struct Outcome {
    uploaded: usize,
    stored: usize,
    duplicates: usize,
    frames: usize,
    failures: Vec<Failure>,
}

fn run_batch(
    client: &Client,
    b: Batch,
    opts: &IngestOptions,
    obs: &dyn Observer,
) -> Result<Outcome, ClientError> {
    let mut out = Outcome::default();
    let fail_all =
        |out: &mut Outcome, files: &mut Vec<(PlannedFile, Vec<u8>)>, code: &str, message: &str| {
            for (f, _) in files.drain(..) {
                obs.log(&format!("failed: {}: {message}", f.rel));
                out.failures.push(Failure {
                    file: f.rel,
                    line: None,
                    code: code.to_string(),
                    message: message.to_string(),
                });
                obs.advance(1, 0);
            }
        };
    let mut files: Vec<(PlannedFile, Vec<u8>)> = Vec::new();
    for f in b.files {
        match std::fs::read(&f.path) {
            Ok(bytes) => files.push((f, bytes)),
            Err(e) => {
                out.failures.push(Failure {
                    file: f.rel,
                    line: None,
                    code: "unreadable_file".into(),
                    message: e.to_string(),
                });
                obs.advance(1, 0);
            }
        }
    }
    let skeleton = match &b.skeleton {
        None => None,
        Some(p) => match std::fs::read(p) {
            Ok(bytes) => Some(UploadFile {
                name: p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "skeleton.asf".into()),
                bytes,
            }),
            Err(e) => {
                let msg = format!("skeleton {}: {e}", p.display());
                fail_all(&mut out, &mut files, "unreadable_skeleton", &msg);
                return Ok(out);
            }
        },
    };
    while !files.is_empty() {
        let req = UploadRequest {
            motions: files
                .iter()
                .map(|(f, bytes)| UploadFile {
                    name: base_name(&f.rel).to_string(),
                    bytes: bytes.clone(),
                })
                .collect(),
            skeleton: skeleton.clone(),
            label: b.label.clone(),
            fps: b.fps,
            marker_map: opts.marker_map.clone(),
        };
        match client.upload(&req) {
            Ok(task) => {
                out.uploaded += files.len();
                let mut seen = task.progress;
                let done = client.wait_task(&task.id, opts.poll, |t| {
                    let (df, dn) = (
                        t.progress.frames.saturating_sub(seen.frames),
                        t.progress.done.saturating_sub(seen.done),
                    );
                    if df > 0 || dn > 0 {
                        obs.advance(dn, df);
                    }
                    seen = t.progress;
                })?;
                // Items the task never reached (it failed early) still count as finished here.
                obs.advance(files.len().saturating_sub(done.progress.done), 0);
                out.stored += done.motion_ids.len();
                out.duplicates += done.duplicates.len();
                out.frames += done.progress.frames;
                let by_name: HashMap<String, &str> = files
                    .iter()
                    .map(|(f, _)| (base_name(&f.rel).to_ascii_lowercase(), f.rel.as_str()))
                    .collect();
                for e in &done.errors {
                    let rel = by_name
                        .get(&e.file.to_ascii_lowercase())
                        .map(|s| s.to_string())
                        .unwrap_or_else(|| format!("(task {})", done.id));
                    let f = failure_of(&rel, e);
                    obs.log(&format!("failed: {f}"));
                    out.failures.push(f);
                }
                obs.log(&format!(
                    "task {}: {} files, {} stored, {} already present, {} frames",
                    done.id,
                    files.len(),
                    done.motion_ids.len(),
                    done.duplicates.len(),
                    done.progress.frames
                ));
                files.clear();
            }
            Err(e @ ClientError::Api { .. }) => {
                let ClientError::Api {
                    status,
                    ref code,
                    ref message,
                    ..
                } = e
                else {
                    unreachable!()
                };
                let per_file = e.file_errors();
                let mut removed = false;
                for fe in &per_file {
                    let skel_name = skeleton.as_ref().map(|s| s.name.as_str());
                    if let Some(i) = files
                        .iter()
                        .position(|(f, _)| base_name(&f.rel).eq_ignore_ascii_case(&fe.file))
                    {
                        let (f, _) = files.remove(i);
                        let fail = failure_of(&f.rel, fe);
                        obs.log(&format!("failed: {fail}"));
                        out.failures.push(fail);
                        obs.advance(1, 0);
                        removed = true;
                    } else if skel_name.is_some_and(|s| s.eq_ignore_ascii_case(&fe.file)) {
                        let msg = match fe.line {
                            Some(l) => format!(
                                "skeleton {}:{l}: {}",
                                fe.file,
                                strip_prefix(&fe.message, &fe.file, fe.line)
                            ),
                            None => format!(
                                "skeleton {}: {}",
                                fe.file,
                                strip_prefix(&fe.message, &fe.file, None)
                            ),
                        };
                        fail_all(&mut out, &mut files, &fe.code, &msg);
                        removed = true;
                    }
                }
                if !removed {
                    // Not tied to a file (a bad option, too large, unauthorised…): the whole batch fails.
                    let msg = format!("server answered {status} {code}: {message}");
                    fail_all(&mut out, &mut files, code, &msg);
                }
            }
            Err(e) => return Err(e),
        }
    }
    Ok(out)
}

/// Checks the server's catalogue, uploads what it lacks and waits for it.
///
/// Returns an error only when the server cannot be used at all (unreachable,
/// or answering nonsense); files that fail are listed in the summary.
pub fn run(
    client: &Client,
    plan: IngestPlan,
    opts: &IngestOptions,
    obs: &dyn Observer,
) -> Result<Summary, IngestError> {
    if opts.batch == 0 || opts.jobs == 0 {
        return Err(IngestError::Options(
            "--batch and --jobs must be at least 1".into(),
        ));
    }
    let stored: HashSet<String> = client
        .motions()?
        .into_iter()
        .map(|m| m.motion_blob)
        .collect();
    let mut summary = Summary {
        found: plan.files.len() + plan.failures.len(),
        failures: plan.failures,
        ..Summary::default()
    };
    let (present, todo): (Vec<_>, Vec<_>) = plan
        .files
        .into_iter()
        .partition(|f| stored.contains(&f.hash));
    summary.already_present = present.len();
    obs.start(todo.len(), present.len());
    let queue = Mutex::new(
        make_batches(todo, opts.batch)
            .into_iter()
            .collect::<VecDeque<_>>(),
    );
    let results = Mutex::new(Vec::new());
    let fatal: Mutex<Option<ClientError>> = Mutex::new(None);
    std::thread::scope(|s| {
        for _ in 0..opts.jobs {
            s.spawn(|| loop {
                if fatal.lock().expect("lock").is_some() {
                    return;
                }
                let Some(b) = queue.lock().expect("lock").pop_front() else {
                    return;
                };
                match run_batch(client, b, opts, obs) {
                    Ok(o) => results.lock().expect("lock").push(o),
                    Err(e) => {
                        fatal.lock().expect("lock").get_or_insert(e);
                        return;
                    }
                }
            });
        }
    });
    if let Some(e) = fatal.into_inner().expect("lock") {
        return Err(e.into());
    }
    for o in results.into_inner().expect("lock") {
        summary.uploaded += o.uploaded;
        summary.stored += o.stored;
        summary.duplicates += o.duplicates;
        summary.frames += o.frames;
        summary.failures.extend(o.failures);
    }
    summary
        .failures
        .sort_by(|a, b| (&a.file, a.line).cmp(&(&b.file, b.line)));
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn touch(p: &Path, text: &str) {
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    #[test]
    fn skeletons_labels_and_hashes_are_planned() {
        let d = tempfile::tempdir().unwrap();
        let r = d.path();
        // HDM05-like: actor ASFs one folder up, several of them.
        touch(&r.join("hdm/HDM_bd.asf"), "a");
        touch(&r.join("hdm/HDM_bk.asf"), "b");
        touch(&r.join("hdm/kick/HDM_bk_kick_001_120.amc"), "1");
        touch(&r.join("hdm/kick/HDM_xx_kick_001_120.AMC"), "2");
        // CMU-like: one ASF beside the AMC.
        touch(&r.join("cmu/walk/12.asf"), "c");
        touch(&r.join("cmu/walk/02_01.amc"), "3");
        touch(&r.join("bvh/bow.bvh"), "4");
        touch(&r.join("c3d/trial.C3D"), "5");
        touch(&r.join("notes.txt"), "x");
        let opts = IngestOptions {
            labels: LabelSource::FromDir,
            ..IngestOptions::default()
        };
        let p = plan(r, &opts).unwrap();
        let rels: Vec<&str> = p.files.iter().map(|f| f.rel.as_str()).collect();
        assert_eq!(
            rels,
            [
                "bvh/bow.bvh",
                "c3d/trial.C3D",
                "cmu/walk/02_01.amc",
                "hdm/kick/HDM_bk_kick_001_120.amc"
            ]
        );
        assert_eq!(p.files[0].skeleton, None);
        assert_eq!(p.files[0].label.as_deref(), Some("bvh"));
        assert_eq!(p.files[1].skeleton, None);
        assert_eq!(p.files[1].fps, None);
        assert_eq!(p.files[2].skeleton, Some(r.join("cmu/walk/12.asf")));
        assert_eq!(p.files[3].skeleton, Some(r.join("hdm/HDM_bk.asf")));
        assert_eq!(p.files[3].label.as_deref(), Some("kick"));
        assert_eq!(p.files[3].hash, sha256_hex(b"1"));
        assert_eq!(p.failures.len(), 1);
        assert_eq!(p.failures[0].file, "hdm/kick/HDM_xx_kick_001_120.AMC");
        assert_eq!(p.failures[0].code, "no_skeleton");
    }

    #[test]
    fn a_labels_csv_gives_label_skeleton_and_rate() {
        let d = tempfile::tempdir().unwrap();
        let r = d.path();
        touch(&r.join("a/x.amc"), "1");
        touch(&r.join("s/actor.asf"), "s");
        touch(&r.join("b.bvh"), "2");
        touch(
            &r.join("labels.csv"),
            "path,format,skeleton,fps,frames,label\n\
             a/x.amc,amc,s/actor.asf,60,10,jump\n\
             b.bvh,bvh,b.bvh,30.0,5,bow\n\
             s/actor.asf,asf,,,,\n",
        );
        let opts = IngestOptions {
            labels: LabelSource::Csv(r.join("labels.csv")),
            ..IngestOptions::default()
        };
        let p = plan(r, &opts).unwrap();
        assert!(p.failures.is_empty(), "{:?}", p.failures);
        assert_eq!(p.files.len(), 2);
        let (x, b) = (&p.files[0], &p.files[1]);
        assert_eq!(
            (x.rel.as_str(), x.label.as_deref(), x.fps),
            ("a/x.amc", Some("jump"), Some(60.0))
        );
        assert_eq!(x.skeleton, Some(r.join("s/actor.asf")));
        // BVH: the file carries its rate; its own path in the skeleton column is not an ASF.
        assert_eq!(
            (b.label.as_deref(), b.fps, b.skeleton.clone()),
            (Some("bow"), None, None)
        );

        touch(&r.join("bad.csv"), "file,label\nx,y\n");
        let e = plan(
            r,
            &IngestOptions {
                labels: LabelSource::Csv(r.join("bad.csv")),
                ..IngestOptions::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("bad.csv:1: header"), "{e}");
        touch(&r.join("bad2.csv"), "path,fps\na/x.amc,fast\n");
        let e = plan(
            r,
            &IngestOptions {
                labels: LabelSource::Csv(r.join("bad2.csv")),
                ..IngestOptions::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("bad2.csv:2: fps \"fast\""), "{e}");
    }

    #[test]
    fn batches_share_skeleton_label_rate_and_have_distinct_names() {
        let f = |rel: &str, skel: Option<&str>, label: Option<&str>| PlannedFile {
            path: PathBuf::from(rel),
            rel: rel.into(),
            skeleton: skel.map(PathBuf::from),
            label: label.map(str::to_string),
            fps: None,
            hash: String::new(),
        };
        let files = vec![
            f("a/1.amc", Some("s.asf"), None),
            f("a/2.amc", Some("s.asf"), None),
            f("b/1.amc", Some("s.asf"), None), // same base name as a/1.amc
            f("c/3.amc", Some("t.asf"), None),
            f("a/4.amc", Some("s.asf"), None),
            f("a/5.amc", Some("s.asf"), Some("x")),
        ];
        let b = make_batches(files, 3);
        let names: Vec<Vec<&str>> = b
            .iter()
            .map(|b| b.files.iter().map(|f| f.rel.as_str()).collect())
            .collect();
        assert_eq!(
            names,
            vec![
                vec!["a/1.amc", "a/2.amc"],
                vec!["b/1.amc", "a/4.amc"],
                vec!["c/3.amc"],
                vec!["a/5.amc"],
            ]
        );
    }

    #[test]
    fn messages_lose_the_repeated_prefix() {
        assert_eq!(
            strip_prefix("x.amc:7: bad bone", "x.amc", Some(7)),
            "bad bone"
        );
        assert_eq!(strip_prefix("x.amc: no frames", "x.amc", None), "no frames");
        assert_eq!(strip_prefix("other", "x.amc", Some(3)), "other");
        let f = Failure {
            file: "d/x.amc".into(),
            line: Some(7),
            code: "parse_error".into(),
            message: "bad bone".into(),
        };
        assert_eq!(f.to_string(), "d/x.amc:7: bad bone");
    }
}
