//! The client mode of the command line: commands that talk to a running
//! `relmo serve` over plain HTTP ([`crate::client`]).
//!
//! ```text
//! relmo ingest DIR --server URL [--label-from-dir | --labels CSV] [--skeleton S.asf] [--fps F]
//!              [--marker-map NAME] [--batch N] [--jobs J] [--api-key K] [--quiet] [--json]
//! relmo query    --server URL (--motion ID | --example FILE [--skeleton-id ID]) [--from F --to F] …
//! relmo annotate --server URL MOTION [--template-id ID…] [--tau T] [--no-curves]
//! relmo classify --server URL MOTION [--template-id ID…]
//! ```
//!
//! `MOTION` of `annotate`/`classify` with `--server` is a stored motion's id,
//! or a local file whose content the server already stores (found by its
//! SHA-256). The commands print the server's JSON.

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{bail, Context};
use base64::Engine as _;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use serde_json::{json, Value};

use crate::client::ingest::{self, IngestOptions, LabelSource, Observer, Summary};
use crate::client::Client;
use crate::store::sha256_hex;

/// `--server URL` and `--api-key K`, shared by the commands that have a client mode.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct ServerArgs {
    /// Run against the relmo server at this http:// URL instead of local files (no TLS: lab intranet).
    #[arg(long, value_name = "URL")]
    pub server: Option<String>,
    /// API key for a server that requires one on writes (sent as x-api-key).
    #[arg(
        long,
        env = "RELMO_API_KEY",
        hide_env_values = true,
        requires = "server"
    )]
    pub api_key: Option<String>,
}

impl ServerArgs {
    /// The client, when `--server` was given.
    pub fn client(&self) -> anyhow::Result<Option<Client>> {
        match &self.server {
            None => Ok(None),
            Some(url) => Ok(Some(Client::new(url, self.api_key.clone())?)),
        }
    }
}

/// Arguments of `relmo ingest`.
#[derive(Debug, clap::Args)]
pub struct IngestArgs {
    /// Folder to ingest, searched recursively for .amc and .bvh files.
    pub dir: PathBuf,
    /// The relmo server (http://HOST:PORT).
    #[arg(long, value_name = "URL")]
    pub server: String,
    /// API key for a server that requires one on writes (sent as x-api-key).
    #[arg(long, env = "RELMO_API_KEY", hide_env_values = true)]
    pub api_key: Option<String>,
    /// Label every motion with the name of the folder it is in.
    #[arg(long, conflicts_with = "labels")]
    pub label_from_dir: bool,
    /// A CSV with columns path (relative to the CSV) and label, and optionally skeleton, fps, format
    /// (e.g. the shared corpus' labels.csv).
    #[arg(long, value_name = "CSV")]
    pub labels: Option<PathBuf>,
    /// The ASF of every AMC file (default: the .asf beside it or in the nearest parent folder).
    #[arg(long, short = 's')]
    pub skeleton: Option<PathBuf>,
    /// Frame rate of AMC files (default: from --labels, else the server's 120 Hz).
    #[arg(long)]
    pub fps: Option<f64>,
    /// The built-in marker map of the C3D files (plug-in-gait, hdm05; default:
    /// the one whose markers each file has).
    #[arg(long, value_name = "NAME")]
    pub marker_map: Option<String>,
    /// Most files per upload request.
    #[arg(long, default_value_t = 32)]
    pub batch: usize,
    /// Upload requests in flight at once (each waits for its task, so a few
    /// per server core keep the server busy).
    #[arg(long, default_value_t = 8)]
    pub jobs: usize,
    /// Plain log lines on stderr instead of progress bars.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// Progress of an ingest: an indicatif bar on a terminal, log lines otherwise.
struct IngestProgress {
    bar: Option<ProgressBar>,
    t0: Instant,
    state: Mutex<(usize, usize, usize)>, // files done, frames, files in all
}

impl IngestProgress {
    fn new(bars: bool) -> IngestProgress {
        let bar = bars.then(|| {
            // Hidden until `start` knows how many files there are.
            let pb = ProgressBar::with_draw_target(Some(0), ProgressDrawTarget::hidden());
            pb.set_style(
                ProgressStyle::with_template(
                    "{prefix:>8} [{bar:30.cyan/blue}] {pos}/{len} files  {msg}  ({elapsed}, ETA {eta})",
                )
                .expect("a valid template")
                .progress_chars("=> "),
            );
            pb.set_prefix("ingest");
            pb
        });
        IngestProgress {
            bar,
            t0: Instant::now(),
            state: Mutex::new((0, 0, 0)),
        }
    }

    fn rate(&self, frames: usize) -> f64 {
        frames as f64 / self.t0.elapsed().as_secs_f64().max(1e-3)
    }

    fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}

impl Observer for IngestProgress {
    fn start(&self, to_upload: usize, present: usize) {
        self.state.lock().expect("lock").2 = to_upload;
        match &self.bar {
            Some(b) => {
                b.set_length(to_upload as u64);
                b.set_draw_target(ProgressDrawTarget::stderr());
                b.set_message(format!("0 frames ({present} already stored)"));
            }
            None => eprintln!(
                "ingest: {to_upload} files to upload, {present} already stored on the server"
            ),
        }
    }

    fn advance(&self, files: usize, frames: usize) {
        let (done, total_frames, all) = {
            let mut s = self.state.lock().expect("lock");
            s.0 += files;
            s.1 += frames;
            *s
        };
        let msg = format!(
            "{total_frames} frames, {:.0} frames/s",
            self.rate(total_frames)
        );
        match &self.bar {
            Some(b) => {
                b.inc(files as u64);
                b.set_message(msg);
            }
            None if files > 0 => eprintln!("ingest: {done}/{all} files, {msg}"),
            None => {}
        }
    }

    fn log(&self, line: &str) {
        match &self.bar {
            Some(b) => b.println(line),
            None => eprintln!("ingest: {line}"),
        }
    }
}

/// Runs `relmo ingest`: prints a summary; fails (exit 1) if any file failed.
pub fn run_ingest(a: &IngestArgs) -> anyhow::Result<()> {
    let client = Client::new(&a.server, a.api_key.clone())?;
    let opts = IngestOptions {
        skeleton: a.skeleton.clone(),
        labels: match (&a.labels, a.label_from_dir) {
            (Some(csv), _) => LabelSource::Csv(csv.clone()),
            (None, true) => LabelSource::FromDir,
            (None, false) => LabelSource::None,
        },
        fps: a.fps,
        marker_map: a.marker_map.clone(),
        batch: a.batch,
        jobs: a.jobs,
        ..IngestOptions::default()
    };
    if a.batch == 0 || a.jobs == 0 {
        bail!("--batch and --jobs must be at least 1");
    }
    client
        .health()
        .with_context(|| format!("the server at {} does not answer", client.base_url()))?;
    let plan = ingest::plan(&a.dir, &opts)?;
    let progress = IngestProgress::new(!a.quiet && super::progress::enabled());
    let t0 = Instant::now();
    let result = ingest::run(&client, plan, &opts, &progress);
    progress.finish();
    let summary = result?;
    print_summary(a, &summary, t0.elapsed().as_secs_f64())?;
    if !summary.failures.is_empty() {
        bail!(
            "{} of {} files failed",
            summary.failures.len(),
            summary.found
        );
    }
    Ok(())
}

fn print_summary(a: &IngestArgs, s: &Summary, secs: f64) -> anyhow::Result<()> {
    if a.json {
        outln!(
            "{}",
            json!({
                "found": s.found, "stored": s.stored,
                "already_present": s.already_present + s.duplicates,
                "skipped_before_upload": s.already_present,
                "uploaded": s.uploaded, "duplicates": s.duplicates,
                "failed": s.failures.len(), "frames": s.frames,
                "seconds": (secs * 1000.0).round() / 1000.0,
                "failures": s.failures,
            })
        );
        return Ok(());
    }
    outln!(
        "ingest {} → {}: {} motion files",
        a.dir.display(),
        a.server,
        s.found
    );
    outln!(
        "stored {}, already present {}, failed {}",
        s.stored,
        s.already_present + s.duplicates,
        s.failures.len()
    );
    outln!(
        "({} uploaded, {} skipped before upload, {} frames in {:.1} s, {:.0} frames/s)",
        s.uploaded,
        s.already_present,
        s.frames,
        secs,
        s.frames as f64 / secs.max(1e-3)
    );
    for f in &s.failures {
        outln!("failed: {f}");
    }
    Ok(())
}

fn print_json(v: &Value) -> anyhow::Result<()> {
    outln!("{}", serde_json::to_string_pretty(v)?);
    Ok(())
}

/// The id of the stored motion with the contents of `path`.
fn stored_id_of_file(client: &Client, path: &Path) -> anyhow::Result<Option<String>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let hash = sha256_hex(&bytes);
    Ok(client
        .motions()?
        .into_iter()
        .find(|m| m.motion_blob == hash)
        .map(|m| m.id))
}

/// `MOTION` of annotate/classify in client mode: a local file already stored, or an id.
fn resolve_motion(client: &Client, motion: &Path) -> anyhow::Result<String> {
    if motion.is_file() {
        return stored_id_of_file(client, motion)?.ok_or_else(|| {
            anyhow::anyhow!(
                "{}: the server at {} does not store this file; ingest it first (relmo ingest) or give a motion id",
                motion.display(),
                client.base_url()
            )
        });
    }
    let id = motion.to_string_lossy().into_owned();
    if id.is_empty() || id.contains(['/', '\\']) {
        bail!("{}: no such file, and not a motion id", motion.display());
    }
    Ok(id)
}

/// `relmo query --server`: builds the `POST /v1/queries` body from the local flags.
pub fn run_query(a: &super::index::QueryArgs, client: &Client) -> anyhow::Result<()> {
    if a.index.is_some() {
        bail!(
            "--index and --server exclude each other: with --server the server's index is queried"
        );
    }
    let mut example = serde_json::Map::new();
    match (&a.motion, &a.example) {
        (Some(id), _) => {
            example.insert("motion_id".into(), json!(id));
        }
        (None, Some(file)) => match stored_id_of_file(client, file)? {
            Some(id) => {
                eprintln!("query: {} is stored as motion {id}", file.display());
                example.insert("motion_id".into(), json!(id));
            }
            None => {
                let bytes =
                    std::fs::read(file).with_context(|| format!("reading {}", file.display()))?;
                let name = file
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "clip".into());
                let is_amc = name.to_ascii_lowercase().ends_with(".amc");
                if is_amc && a.skeleton_id.is_none() {
                    bail!("{}: an AMC example the server does not store needs --skeleton-id ID (the skeleton_id of a stored motion with the same ASF), or ingest it first", file.display());
                }
                let mut clip = json!({
                    "file_name": name,
                    "content_base64": base64::engine::general_purpose::STANDARD.encode(&bytes),
                });
                if let Some(s) = &a.skeleton_id {
                    clip["skeleton_id"] = json!(s);
                }
                if let Some(j) = &a.joint_map {
                    clip["joint_map"] = json!(std::fs::read_to_string(j)
                        .with_context(|| format!("reading {}", j.display()))?);
                }
                example.insert("clip".into(), clip);
            }
        },
        (None, None) => bail!("give --motion ID (a stored motion) or --example FILE"),
    }
    if let Some(f) = a.from {
        example.insert("from_frame".into(), json!(f));
    }
    if let Some(t) = a.to {
        example.insert("to_frame".into(), json!(t));
    }
    let mut body = json!({
        "example": example,
        "mode": match a.mode {
            super::index::QueryMode::Exact => "exact",
            super::index::QueryMode::Fuzzy => "fuzzy",
            super::index::QueryMode::Adaptive => "adaptive",
        },
        "limit": a.limit,
    });
    let numeric = |s: &str| {
        s.split(',')
            .map(|t| t.trim().trim_start_matches(['F', 'f']).parse::<u32>())
            .collect::<Result<Vec<_>, _>>()
            .ok()
    };
    match (&a.features, &a.body_part) {
        (Some(f), _) => match numeric(f) {
            Some(ids) => body["features"] = json!(ids),
            None => body["body_part"] = json!(f),
        },
        (None, Some(b)) => body["body_part"] = json!(b),
        (None, None) => {}
    }
    if a.mismatches > 0 {
        body["mismatches"] = json!(a.mismatches);
    }
    if a.rerank_dtw {
        body["rank"] = json!("dtw");
    }
    print_json(&client.query(&body)?)
}

/// `relmo annotate --server`.
pub fn run_annotate(
    motion: &Path,
    template_ids: &[String],
    tau: Option<f64>,
    competitive: bool,
    no_curves: bool,
    client: &Client,
) -> anyhow::Result<()> {
    let id = resolve_motion(client, motion)?;
    let mut body = json!({"motion_id": id, "competitive": competitive});
    if let Some(t) = tau {
        body["tau"] = json!(t);
    }
    if !template_ids.is_empty() {
        body["template_ids"] = json!(template_ids);
    }
    let mut v = client.annotate(&body)?;
    if no_curves {
        if let Some(o) = v.as_object_mut() {
            o.remove("curves");
        }
    }
    print_json(&v)
}

/// `relmo classify --server`.
pub fn run_classify(
    motion: &Path,
    template_ids: &[String],
    tau: Option<f64>,
    competitive: bool,
    client: &Client,
) -> anyhow::Result<()> {
    let id = resolve_motion(client, motion)?;
    let mut body = json!({"motion_id": id, "competitive": competitive});
    if let Some(t) = tau {
        body["tau"] = json!(t);
    }
    if !template_ids.is_empty() {
        body["template_ids"] = json!(template_ids);
    }
    print_json(&client.classify(&body)?)
}
