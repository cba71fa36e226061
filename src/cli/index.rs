//! `relmo index build` and `relmo query` (issue 4, items 6–7): build an
//! inverted-list index from motion files and query it by example (its
//! benchmark is `relmo-bench index`, in `bench/`).
//!
//! ```text
//! relmo index build --out INDEX_DIR [--skeleton S.asf] [--marker-map M] [--max-gap S] FILES…
//!                   (FILES: .amc, .bvh, .c3d, or manifest .csv with path,skeleton)
//! relmo query --index INDEX_DIR --example MOTION [--skeleton S.asf] [--from F --to F]
//!             [--features 15,16,17,18 | --body-part legs] [--mode exact|fuzzy|adaptive]
//!             [--mismatches K] [--limit N] [--rerank-dtw]
//! relmo query --server URL (--motion ID | --example MOTION) …   (the server's index; see cli::client)
//! ```
//!
//! The index directory holds `index.bin` ([`MotionIndex::to_bytes`]) and
//! `documents.json` (id, path, skeleton, fps, frames per document).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context};
use indicatif::ParallelProgressIterator;
use rayon::prelude::*;

use crate::features::{FeatureMatrix, FeatureSet};
use crate::index::{FeatureMask, Mode, MotionIndex, Query};
use crate::mocap::io::load_standard;
use crate::mocap::MocapFormat;

/// `relmo index …`.
#[derive(Debug, clap::Subcommand)]
pub enum IndexCommand {
    /// Build an index from motion files (AMC with --skeleton, BVH, or a manifest CSV).
    Build(BuildArgs),
}

/// Arguments of `relmo index build`.
#[derive(Debug, clap::Args)]
pub struct BuildArgs {
    /// Output folder (created; index.bin and documents.json are overwritten).
    #[arg(long)]
    pub out: PathBuf,
    /// The ASF skeleton of the AMC files given directly.
    #[arg(long, short = 's')]
    pub skeleton: Option<PathBuf>,
    /// C3D files: the marker map, a built-in name (plug-in-gait, hdm05) or a
    /// TOML file (default: the built-in map that fits each file's labels).
    #[arg(long)]
    pub marker_map: Option<PathBuf>,
    /// C3D files: longest marker gap filled by linear interpolation, seconds.
    #[arg(long, default_value_t = 0.1)]
    pub max_gap: f64,
    /// Motion files (.amc, .bvh, .c3d) and/or manifest CSVs: rows
    /// path,skeleton, or a header naming path and any of skeleton, fps,
    /// format (paths relative to the manifest; an empty skeleton for BVH;
    /// AMC rows at their fps; C3D rows are skipped).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

/// Arguments of `relmo query`.
#[derive(Debug, clap::Args)]
pub struct QueryArgs {
    /// The index folder written by `relmo index build` (not with --server).
    #[arg(long, required_unless_present = "server", conflicts_with = "server")]
    pub index: Option<PathBuf>,
    /// The example motion (.amc with --skeleton, or .bvh). With --server: sent
    /// as the query clip, or the stored motion with the same content.
    #[arg(long, required_unless_present = "motion")]
    pub example: Option<PathBuf>,
    /// With --server: the id of a stored motion as the example.
    #[arg(long, conflicts_with = "example", requires = "server")]
    pub motion: Option<String>,
    /// With --server: the stored skeleton of an AMC example the server does not store.
    #[arg(long, requires = "server")]
    pub skeleton_id: Option<String>,
    /// Query a running server instead of a local index.
    #[command(flatten)]
    pub remote: super::client::ServerArgs,
    /// The ASF skeleton of an AMC example.
    #[arg(long, short = 's')]
    pub skeleton: Option<PathBuf>,
    /// A joint map (TOML or JSON) for a BVH example.
    #[arg(long)]
    pub joint_map: Option<PathBuf>,
    /// First frame of the example clip (native rate, 0-based).
    #[arg(long)]
    pub from: Option<usize>,
    /// Last frame of the example clip (native rate, inclusive).
    #[arg(long)]
    pub to: Option<usize>,
    /// Selected features: ids (15,16,17,18) or names (legs, upper, left-arm+torso, all).
    #[arg(long, conflicts_with = "body_part")]
    pub features: Option<String>,
    /// Selected body part: left-arm, right-arm, arms, left-leg, right-leg, legs, torso.
    #[arg(long)]
    pub body_part: Option<String>,
    /// Kind of hits.
    #[arg(long, value_enum, default_value = "adaptive")]
    pub mode: QueryMode,
    /// Query positions allowed to fail (exact and fuzzy modes).
    #[arg(long, default_value_t = 0)]
    pub mismatches: usize,
    /// Most hits printed (best first).
    #[arg(long, default_value_t = 20)]
    pub limit: usize,
    /// Re-rank the hits by frame-level DTW on the selected features.
    #[arg(long)]
    pub rerank_dtw: bool,
}

/// `--mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum QueryMode {
    /// Exact hits (whole sub-indices; Eq. (1.7)).
    Exact,
    /// Fuzzy hits (don't-care bits; one database segment per position).
    Fuzzy,
    /// Adaptive fuzzy hits (runs of database segments per position).
    Adaptive,
}

/// Runs `relmo index …`.
pub fn run(cmd: &IndexCommand) -> anyhow::Result<()> {
    match cmd {
        IndexCommand::Build(a) => build(a),
    }
}

#[derive(serde::Serialize, serde::Deserialize)]
struct DocumentRow {
    id: u32,
    path: String,
    skeleton: Option<String>,
    fps: f64,
    frames: u32,
}

/// A motion file to index.
struct Input {
    path: PathBuf,
    /// Its ASF (AMC).
    skeleton: Option<PathBuf>,
    /// The frame rate to read it at (a manifest's `fps` of an AMC row).
    fps: Option<f64>,
}

/// The motion files to index.
fn expand_inputs(a: &BuildArgs) -> anyhow::Result<Vec<Input>> {
    let mut out = Vec::new();
    for f in &a.files {
        let ext = f
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "csv" => out.extend(read_manifest(f)?),
            "amc" => {
                let Some(s) = &a.skeleton else {
                    bail!(
                        "{}: an AMC file needs --skeleton FILE.asf (or list it in a manifest CSV)",
                        f.display()
                    );
                };
                out.push(Input {
                    path: f.clone(),
                    skeleton: Some(s.clone()),
                    fps: None,
                });
            }
            _ => out.push(Input {
                path: f.clone(),
                skeleton: None,
                fps: None,
            }),
        }
    }
    if out.is_empty() {
        bail!("no motion files to index");
    }
    Ok(out)
}

/// The motion rows of a manifest ([`crate::corpus`]: `path,skeleton`
/// rows, or a header naming `path` and any of `skeleton`, `fps`, `format`,
/// so `labels.csv` of the shared corpus works), AMC rows at their `fps`.
/// Rows of .asf and .c3d files are skipped.
fn read_manifest(path: &Path) -> anyhow::Result<Vec<Input>> {
    Ok(crate::corpus::read(path)?
        .into_iter()
        .filter(|r| !matches!(r.format, Some(MocapFormat::Asf | MocapFormat::C3d)))
        .map(|r| Input {
            fps: r.fps_override(),
            path: r.path,
            skeleton: r.skeleton,
        })
        .collect())
}

fn build(a: &BuildArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let inputs = expand_inputs(a)?;
    let set = FeatureSet::standard();
    let opts = crate::mocap::LoadOptions {
        c3d: crate::mocap::C3dOptions {
            marker_map: a
                .marker_map
                .as_deref()
                .map(crate::mocap::io::read_marker_map)
                .transpose()?,
            max_gap_s: a.max_gap,
        },
        ..Default::default()
    };
    // Files parsed and frames computed, on stderr when it is a terminal.
    let pb = super::progress::bar(inputs.len() as u64, "index");
    let frames = std::sync::atomic::AtomicUsize::new(0);
    let computed: Vec<anyhow::Result<FeatureMatrix>> = inputs
        .par_iter()
        .map(|input| {
            let opts = crate::mocap::LoadOptions {
                fps: input.fps,
                ..opts.clone()
            };
            let m = &input.path;
            let f = crate::mocap::io::load_path(m, input.skeleton.as_deref(), &opts)
                .map(|l| set.compute_loaded(&l))
                .with_context(|| format!("loading {}", m.display()))?;
            let n =
                f.n_frames() + frames.fetch_add(f.n_frames(), std::sync::atomic::Ordering::Relaxed);
            pb.set_message(format!("files, {n} frames"));
            Ok(f)
        })
        .progress_with(pb.clone())
        .collect();
    pb.finish_and_clear();
    let mut index = MotionIndex::standard();
    let mut rows = Vec::new();
    for (input, f) in inputs.iter().zip(computed) {
        let f = f?;
        let name = input.path.display().to_string();
        let id = index.add_motion(&name, &f)?;
        rows.push(DocumentRow {
            id,
            path: name,
            skeleton: input.skeleton.as_ref().map(|s| s.display().to_string()),
            fps: f.fps(),
            frames: f.n_frames() as u32,
        });
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let bytes = index.to_bytes();
    let bin = a.out.join("index.bin");
    std::fs::write(&bin, &bytes).with_context(|| format!("writing {}", bin.display()))?;
    let table = a.out.join("documents.json");
    std::fs::write(&table, serde_json::to_vec_pretty(&rows)?)
        .with_context(|| format!("writing {}", table.display()))?;
    let segs: Vec<u64> = index.parts().iter().map(|p| p.n_segments()).collect();
    outln!(
        "{}",
        serde_json::json!({
            "documents": rows.len(),
            "segments": {"upper": segs[0], "lower": segs[1], "mix": segs[2]},
            "index_bytes": bytes.len(),
            "took_ms": t0.elapsed().as_millis() as u64,
        })
    );
    Ok(())
}

/// Reads `INDEX_DIR/index.bin`.
pub fn open_index(dir: &Path) -> anyhow::Result<MotionIndex> {
    let bin = dir.join("index.bin");
    let bytes = std::fs::read(&bin).with_context(|| format!("reading {}", bin.display()))?;
    MotionIndex::from_bytes(&bytes).with_context(|| bin.display().to_string())
}

/// Runs `relmo query`.
pub fn run_query(a: &QueryArgs) -> anyhow::Result<()> {
    if let Some(client) = a.remote.client()? {
        return super::client::run_query(a, &client);
    }
    let (Some(index_dir), Some(example)) = (&a.index, &a.example) else {
        bail!("give --index DIR and --example MOTION (or --server URL)");
    };
    let index = open_index(index_dir)?;
    let searcher = index.searcher();
    let st = load_standard(example, a.skeleton.as_deref(), a.joint_map.as_deref())
        .with_context(|| format!("loading {}", example.display()))?;
    let m = FeatureSet::standard().compute(&st);
    let n = m.n_frames();
    if n == 0 {
        bail!("{}: the example has no frames", example.display());
    }
    let from = a.from.unwrap_or(0);
    let to = a.to.unwrap_or(n - 1);
    if from > to || to >= n {
        bail!(crate::index::QueryError::BadRange {
            from,
            to,
            n_frames: n
        });
    }
    // the example's 30 Hz rows in the phase the index decimates documents
    // (native frames t · k), as the server takes a stored example
    let rows = m.decimated_rows(from, to, 30.0);
    let mask = match (&a.features, &a.body_part) {
        (Some(f), _) => FeatureMask::parse(f)?,
        (None, Some(b)) => FeatureMask::parse(b)?,
        (None, None) => FeatureMask::ALL,
    };
    let base = match a.mode {
        QueryMode::Exact => Mode::Exact,
        QueryMode::Fuzzy => Mode::Fuzzy,
        QueryMode::Adaptive => Mode::Adaptive,
    };
    let mut q = Query::from_example(searcher.layout(), &rows, mask, base)?;
    if a.mismatches > 0 {
        if base == Mode::Adaptive {
            bail!("--mismatches {} needs --mode exact or fuzzy: mismatches are undefined for adaptive hits (algorithms.md §6.5)", a.mismatches);
        }
        q.mode = Mode::Mismatch { k: a.mismatches };
        q.validate(searcher.layout())?;
    }
    if a.rerank_dtw {
        q = q.with_dtw_rerank(rows.clone(), mask);
    }
    let t = Instant::now();
    let (hits, n_hits) = searcher.search_top(&q, a.limit)?;
    let took_us = t.elapsed().as_micros() as u64;
    let docs = searcher.documents();
    let shown: Vec<serde_json::Value> = hits
        .iter()
        .map(|h| {
            serde_json::json!({
                "document": docs[&h.doc].name,
                "start_frame": h.native_start_frame,
                "end_frame": h.native_end_frame,
                "score": h.score,
            })
        })
        .collect();
    outln!(
        "{}",
        serde_json::json!({"hits": shown, "n_hits": n_hits, "took_us": took_us})
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A manifest's `fps` is the rate of its AMC rows (issue 20: this reader
    /// used to ignore the column, so the stick motion was indexed at the
    /// AMC default 120 Hz).
    #[test]
    fn a_manifest_fps_column_sets_the_rate_of_its_amc_rows() {
        let fixtures = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures");
        let dir = tempfile::tempdir().unwrap();
        let manifest = dir.path().join("labels.csv");
        std::fs::write(
            &manifest,
            format!(
                "path,format,skeleton,fps\n{0}/stick.amc,amc,{0}/stick.asf,60\n",
                fixtures.display()
            ),
        )
        .unwrap();
        let out = dir.path().join("index");
        build(&BuildArgs {
            out: out.clone(),
            skeleton: None,
            marker_map: None,
            max_gap: 0.1,
            files: vec![manifest],
        })
        .unwrap();
        let docs: Vec<DocumentRow> =
            serde_json::from_slice(&std::fs::read(out.join("documents.json")).unwrap()).unwrap();
        assert_eq!(docs.len(), 1);
        assert_eq!(docs[0].fps, 60.0);
        assert_eq!(
            docs[0].skeleton.as_deref(),
            Some(fixtures.join("stick.asf").display().to_string().as_str())
        );
    }
}
