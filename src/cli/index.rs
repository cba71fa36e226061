//! `relmo index build`, `relmo query` and `relmo bench index` (issue 4,
//! items 6–7): build an inverted-list index from motion files, query it by
//! example, and measure it on an augmented corpus.
//!
//! ```text
//! relmo index build --out INDEX_DIR [--skeleton S.asf] FILES…   (FILES: .amc, .bvh, or manifest .csv with path,skeleton)
//! relmo query --index INDEX_DIR --example MOTION [--skeleton S.asf] [--from F --to F]
//!             [--features 15,16,17,18 | --body-part legs] [--mode exact|fuzzy|adaptive]
//!             [--mismatches K] [--limit N] [--rerank-dtw]
//! relmo query --server URL (--motion ID | --example MOTION) …   (the server's index; see cli::client)
//! relmo bench index [--data ../shared/data]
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
use crate::index::{scan, FeatureMask, Hit, Mode, MotionIndex, Query, Searcher};
use crate::mocap::io::load_standard;
use crate::mocap::{StandardJoint, StandardTrajectories};
use crate::segment::feature_sequence;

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
    /// Motion files (.amc, .bvh) and/or manifest CSVs with columns path,skeleton
    /// (paths relative to the manifest; an empty skeleton for BVH).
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

/// The motion files to index: (motion, skeleton).
fn expand_inputs(a: &BuildArgs) -> anyhow::Result<Vec<(PathBuf, Option<PathBuf>)>> {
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
                out.push((f.clone(), Some(s.clone())));
            }
            _ => out.push((f.clone(), None)),
        }
    }
    if out.is_empty() {
        bail!("no motion files to index");
    }
    Ok(out)
}

/// A manifest: a header naming `path` and `skeleton` columns (any order, more
/// columns allowed, so `labels.csv` of the shared corpus works), or no header
/// and the columns path,skeleton. Rows of .asf/.c3d files are skipped.
fn read_manifest(path: &Path) -> anyhow::Result<Vec<(PathBuf, Option<PathBuf>)>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading manifest {}", path.display()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut lines = text.lines().filter(|l| !l.trim().is_empty()).peekable();
    let (mut pi, mut si) = (0, 1);
    if let Some(h) = lines.peek() {
        let cols: Vec<String> = h
            .split(',')
            .map(|c| c.trim().to_ascii_lowercase())
            .collect();
        if let Some(p) = cols.iter().position(|c| c == "path") {
            pi = p;
            si = cols
                .iter()
                .position(|c| c == "skeleton")
                .unwrap_or(usize::MAX);
            lines.next();
        }
    }
    let mut out = Vec::new();
    for (n, line) in lines.enumerate() {
        let cols: Vec<&str> = line.split(',').map(str::trim).collect();
        let Some(p) = cols.get(pi).filter(|p| !p.is_empty()) else {
            bail!(
                "{}: row {}: no path in column {}",
                path.display(),
                n + 2,
                pi + 1
            );
        };
        let lower = p.to_ascii_lowercase();
        if lower.ends_with(".asf") || lower.ends_with(".c3d") {
            continue;
        }
        let skel = cols
            .get(si)
            .filter(|s| !s.is_empty() && *s != p)
            .map(|s| dir.join(s));
        out.push((dir.join(p), skel));
    }
    Ok(out)
}

fn build(a: &BuildArgs) -> anyhow::Result<()> {
    let t0 = Instant::now();
    let inputs = expand_inputs(a)?;
    let set = FeatureSet::standard();
    // Files parsed and frames computed, on stderr when it is a terminal.
    let pb = super::progress::bar(inputs.len() as u64, "index");
    let frames = std::sync::atomic::AtomicUsize::new(0);
    let computed: Vec<anyhow::Result<FeatureMatrix>> = inputs
        .par_iter()
        .map(|(m, s)| {
            let st = load_standard(m, s.as_deref(), None)
                .with_context(|| format!("loading {}", m.display()))?;
            let f = set.compute(&st);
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
    for ((m, s), f) in inputs.iter().zip(computed) {
        let f = f?;
        let name = m.display().to_string();
        let id = index.add_motion(&name, &f)?;
        rows.push(DocumentRow {
            id,
            path: name,
            skeleton: s.as_ref().map(|s| s.display().to_string()),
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
    let hits = searcher.search(&q)?;
    let took_us = t.elapsed().as_micros() as u64;
    let docs = searcher.documents();
    let shown: Vec<serde_json::Value> = hits
        .iter()
        .take(a.limit)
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
        serde_json::json!({"hits": shown, "n_hits": hits.len(), "took_us": took_us})
    );
    Ok(())
}

// ---------------------------------------------------------------------------
// benchmark

/// Arguments of `relmo bench index`.
#[derive(Debug, clap::Args)]
pub struct BenchIndexArgs {
    /// Corpus folder with a `labels.csv`, e.g. ../shared/data.
    #[arg(long, default_value = "../shared/data", env = "RELMO_DATA_DIR")]
    pub data: PathBuf,
    /// Minutes of augmented motion to index (at 120 Hz).
    #[arg(long, default_value_t = 180.0)]
    pub minutes: f64,
    /// Queries per query type.
    #[arg(long, default_value_t = 200)]
    pub queries: usize,
}

/// Resamples to 120 Hz with the duration scaled by `scale` (linear
/// interpolation of the positions), after rotating by `angle_deg` about Y
/// and optionally mirroring.
fn augment(
    st: &StandardTrajectories,
    mirror: bool,
    angle_deg: f32,
    scale: f64,
) -> StandardTrajectories {
    let mut src = if mirror { st.mirrored() } else { st.clone() };
    let (s, c) = angle_deg.to_radians().sin_cos();
    src.map_positions(|[x, y, z]| [c * x + s * z, y, -s * x + c * z]);
    let n_src = src.n_frames();
    let dur = n_src as f64 / src.fps();
    let n = ((dur * scale * 120.0).round() as usize).max(1);
    let mut frames = vec![[[0f32; 3]; 22]; n];
    for (i, f) in frames.iter_mut().enumerate() {
        let t = i as f64 / (120.0 * scale) * src.fps();
        let a = (t.floor() as usize).min(n_src - 1);
        let b = (a + 1).min(n_src - 1);
        let w = (t - a as f64).clamp(0.0, 1.0) as f32;
        for j in StandardJoint::ALL {
            let (p, q) = (src.get(a, j), src.get(b, j));
            f[j.index()] = [0, 1, 2].map(|k| p[k] + w * (q[k] - p[k]));
        }
    }
    StandardTrajectories::from_frames(120.0, &frames)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

/// Runs `relmo bench index`.
pub fn bench_index(a: &BenchIndexArgs) -> anyhow::Result<()> {
    let files = super::bench::corpus_files(&a.data)?;
    let set = FeatureSet::standard();
    let t0 = Instant::now();
    let clips: Vec<(StandardTrajectories, u64)> = files
        .par_iter()
        .map(|(m, s, _)| {
            let st = load_standard(m, s.as_deref(), None)
                .with_context(|| format!("loading {}", m.display()))?;
            let bytes = std::fs::metadata(m)?.len();
            Ok((st, bytes))
        })
        .collect::<anyhow::Result<_>>()?;
    let raw_bytes: u64 = clips.iter().map(|c| c.1).sum();
    let src_minutes: f64 = clips
        .iter()
        .map(|(c, _)| c.n_frames() as f64 / c.fps())
        .sum::<f64>()
        / 60.0;
    // 2 mirrorings × 3 rotations × 5 time scales = 30 variants per clip
    let mut variants = Vec::new();
    'fill: loop {
        for &scale in &[1.0, 0.8, 1.25, 0.9, 1.1] {
            for &mirror in &[false, true] {
                for &angle in &[0.0f32, 120.0, 240.0] {
                    variants.push((mirror, angle, scale));
                    let est: f64 = variants.iter().map(|v| v.2).sum::<f64>() * src_minutes;
                    if est >= a.minutes {
                        break 'fill;
                    }
                }
            }
        }
    }
    // features per augmented clip (the seams of concatenated trajectories
    // would add velocity spikes), concatenated into ~10-minute documents
    let mut jobs: Vec<(usize, (bool, f32, f64))> = Vec::new();
    for v in &variants {
        for i in 0..clips.len() {
            jobs.push((i, *v));
        }
    }
    let feats: Vec<(Vec<u64>, u64)> = jobs
        .par_iter()
        .map(|&(i, (mirror, angle, scale))| {
            let (st, bytes) = &clips[i];
            let aug = augment(st, mirror, angle, scale);
            // the raw bytes such a file would have: the source's bytes per
            // frame, at 120 Hz
            let est = (*bytes as f64 * aug.n_frames() as f64 / st.n_frames() as f64) as u64;
            (set.compute(&aug).rows().to_vec(), est)
        })
        .collect();
    let prep_s = t0.elapsed().as_secs_f64();
    let aug_bytes: u64 = feats.iter().map(|f| f.1).sum();
    let mut docs: Vec<Vec<u64>> = vec![Vec::new()];
    for (rows, _) in &feats {
        if docs.last().is_some_and(|d| d.len() >= 10 * 60 * 120) {
            docs.push(Vec::new());
        }
        docs.last_mut()
            .expect("one document")
            .extend_from_slice(rows);
    }
    let n_frames: usize = docs.iter().map(Vec::len).sum();
    let matrices: Vec<FeatureMatrix> = docs
        .into_iter()
        .map(|rows| FeatureMatrix::from_rows(120.0, rows, set.mask(), set.mirror_permutation()))
        .collect();
    println!(
        "corpus: {} files, {:.1} min, {:.1} MB; augmented: {} variants, {} documents, {n_frames} frames at 120 Hz ({:.1} min), raw-equivalent {:.1} MB; load + augment + features {prep_s:.1} s",
        clips.len(),
        src_minutes,
        raw_bytes as f64 / 1e6,
        variants.len(),
        matrices.len(),
        n_frames as f64 / 120.0 / 60.0,
        aug_bytes as f64 / 1e6,
    );

    // build
    let t = Instant::now();
    let mut index = MotionIndex::standard();
    for (i, m) in matrices.iter().enumerate() {
        index.add_motion(&format!("aug{i}"), m)?;
    }
    let build_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let bytes = index.to_bytes();
    let ser_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let searcher = index.searcher();
    let snap_s = t.elapsed().as_secs_f64();
    let segs: Vec<u64> = index.parts().iter().map(|p| p.n_segments()).collect();
    let lists: Vec<usize> = index.parts().iter().map(|p| p.n_lists()).collect();
    println!(
        "build: {:.3} s (decimation, segmentation, lists) + {:.3} s serialise + {:.3} s snapshot; segments upper/lower/mix {:?}, lists {:?}",
        build_s, ser_s, snap_s, segs, lists
    );
    println!(
        "index: {} bytes = {:.3} % of the raw-equivalent {:.1} MB ({:.1}× the source corpus's {:.1} MB)",
        bytes.len(),
        100.0 * bytes.len() as f64 / aug_bytes as f64,
        aug_bytes as f64 / 1e6,
        aug_bytes as f64 / raw_bytes as f64,
        raw_bytes as f64 / 1e6
    );

    // the same feature sequences for the linear scan
    let seqs: Vec<Vec<(u32, Vec<u32>)>> = index
        .parts()
        .iter()
        .map(|p| {
            p.documents()
                .map(|(d, e)| (d, feature_sequence(&e.segments)))
                .collect()
        })
        .collect();
    // examples: clips of 0.5–2 s from the original (unaugmented) corpus
    let originals: Vec<Vec<u64>> = feats[..clips.len()]
        .iter()
        .map(|(r, _)| {
            FeatureMatrix::from_rows(120.0, r.clone(), set.mask(), set.mirror_permutation())
                .decimate_to(30.0)
                .rows()
                .to_vec()
        })
        .collect();
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut examples: Vec<Vec<u64>> = Vec::new();
    while examples.len() < a.queries {
        let o = &originals[(next() % originals.len() as u64) as usize];
        let len = 15 + (next() % 46) as usize;
        if o.len() <= len {
            continue;
        }
        let s = (next() % (o.len() - len) as u64) as usize;
        examples.push(o[s..s + len].to_vec());
    }
    let kick = FeatureMask::from_ids(&[17, 18, 20, 21])?;
    let legs = FeatureMask::parse("legs")?;
    let lower = FeatureMask::parse("lower")?;
    let types: [(&str, FeatureMask, Mode); 6] = [
        ("exact (lower, 12 bits)", lower, Mode::Exact),
        ("fuzzy (F17,F18,F20,F21)", kick, Mode::Fuzzy),
        ("adaptive (F17,F18,F20,F21)", kick, Mode::Adaptive),
        (
            "1-mismatch (F17,F18,F20,F21)",
            kick,
            Mode::Mismatch { k: 1 },
        ),
        ("1-mismatch exact (lower)", lower, Mode::Mismatch { k: 1 }),
        ("adaptive legs (lower AND mix)", legs, Mode::Adaptive),
    ];
    println!(
        "queries: {} examples of 0.5–2 s per type, one thread; latency p50 / p99",
        a.queries
    );
    for (name, mask, mode) in types {
        let mut ix_t = Vec::new();
        let mut scan_t = Vec::new();
        let (mut sel_ix, mut sel_scan) = (Vec::new(), Vec::new());
        let (mut n_hits, mut n_q) = (0usize, 0usize);
        for ex in &examples {
            let Ok(q) = Query::from_example(searcher.layout(), ex, mask, mode) else {
                continue;
            };
            let t = Instant::now();
            let hits = searcher.search(&q)?;
            let ti = t.elapsed().as_secs_f64() * 1e3;
            let t = Instant::now();
            let scanned = scan_query(&searcher, &seqs, &q);
            let ts = t.elapsed().as_secs_f64() * 1e3;
            if scanned != hits.len() {
                bail!(
                    "{name}: the index found {} hits, the scan {scanned}",
                    hits.len()
                );
            }
            ix_t.push(ti);
            scan_t.push(ts);
            if hits.len() <= 100 {
                sel_ix.push(ti);
                sel_scan.push(ts);
            }
            n_hits += hits.len();
            n_q += 1;
        }
        for v in [&mut ix_t, &mut scan_t, &mut sel_ix, &mut sel_scan] {
            v.sort_by(f64::total_cmp);
        }
        let (p50, p99) = (percentile(&ix_t, 0.5), percentile(&ix_t, 0.99));
        let (s50, s99) = (percentile(&scan_t, 0.5), percentile(&scan_t, 0.99));
        println!(
            "  {name:30} {n_q:4} q, {:7.0} hits/q | index {p50:7.4} / {p99:7.4} ms | scan {s50:6.3} / {s99:6.3} ms | p50 speed-up {:5.0}× | {:3} queries with ≤ 100 hits: index p50 {:7.4} ms, scan {:6.3} ms, {:5.0}×",
            n_hits as f64 / n_q.max(1) as f64,
            s50 / p50,
            sel_ix.len(),
            percentile(&sel_ix, 0.5),
            percentile(&sel_scan, 0.5),
            percentile(&sel_scan, 0.5) / percentile(&sel_ix, 0.5),
        );
    }
    Ok(())
}

/// The hit count of a query by linear scans of the feature sequences,
/// combined like the index does.
fn scan_query(searcher: &Searcher, seqs: &[Vec<(u32, Vec<u32>)>], q: &Query) -> usize {
    let mut acc: Option<Vec<Hit>> = None;
    for part in &q.parts {
        let refs: Vec<(u32, &[u32])> = seqs[part.sub_index]
            .iter()
            .map(|(d, w)| (*d, w.as_slice()))
            .collect();
        let pos = part.query.positions();
        let found = match q.mode {
            Mode::Exact => {
                let p = searcher.part(part.sub_index).expect("validated");
                scan::exact(&refs, &part.query.as_exact(p.n_bits()).unwrap_or_default())
            }
            Mode::Fuzzy => scan::fuzzy(&refs, pos),
            Mode::Adaptive => scan::adaptive(&refs, pos),
            Mode::Mismatch { k } => scan::mismatch(&refs, pos, k),
        };
        if q.parts.len() == 1 {
            return found.len();
        }
        let p = searcher.part(part.sub_index).expect("validated");
        let hits: Vec<Hit> = found
            .iter()
            .map(|&(d, a, b)| {
                let base = p.span(d).expect("document").base;
                let (s, _) = p.segment(base + a).expect("segment");
                let (s2, l2) = p.segment(base + b).expect("segment");
                Hit {
                    doc: d,
                    start_frame: s,
                    end_frame: s2 + l2 - 1,
                    native_start_frame: 0,
                    native_end_frame: 0,
                    segments: Default::default(),
                    score: 1.0,
                }
            })
            .collect();
        acc = Some(match acc {
            None => hits,
            Some(prev) => crate::index::combine_and(&prev, &hits),
        });
    }
    acc.map_or(0, |h| h.len())
}
