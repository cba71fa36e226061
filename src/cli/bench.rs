//! `relmo bench …`: throughput measurements on a corpus (single thread, so
//! the figures are per core).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::mocap::load::{load_amc, load_skeleton, Source};
use crate::mocap::{bvh, io, Motion};

/// Benchmarks.
#[derive(Debug, clap::Subcommand)]
pub enum BenchCommand {
    /// Parse + forward kinematics throughput, AMC and BVH separately (frames/s per core).
    Parse(CorpusArgs),
    /// The 39 features on trajectories, and the whole parse → FK → features path (frames/s per core).
    Features(CorpusArgs),
    /// Motion templates: subsequence-DTW cells/s per core, full-DP retrieval time, keyframe fraction and recall.
    Templates(super::templates::BenchTemplatesArgs),
    /// The inverted-list index on an augmented corpus: build time, size, query latency vs a linear scan.
    Index(super::bench_index::BenchIndexArgs),
    /// The server over HTTP on loopback: queries/s and latency with 1, 8, 64 clients vs /healthz.
    Http(super::bench_http::BenchHttpArgs),
    /// A lab-scale corpus (`build`: the shared files augmented to --hours or --scale) and a running server's figures on it (`measure`).
    #[command(subcommand)]
    Corpus(super::bench_corpus::CorpusCommand),
}

/// Where the corpus is.
#[derive(Debug, clap::Args)]
pub struct CorpusArgs {
    /// Corpus folder with a `labels.csv` (path,format,skeleton,…), e.g. ../shared/data.
    #[arg(long, default_value = "../shared/data", env = "RELMO_DATA_DIR")]
    pub data: PathBuf,
    /// Repetitions over the whole corpus (the best pass is reported).
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
}

/// Runs a benchmark.
pub fn run(cmd: &BenchCommand) -> anyhow::Result<()> {
    match cmd {
        BenchCommand::Parse(a) => bench_parse(a),
        BenchCommand::Features(a) => bench_features(a),
        BenchCommand::Templates(a) => super::templates::run_bench(a),
        BenchCommand::Index(a) => super::bench_index::bench_index(a),
        BenchCommand::Http(a) => super::bench_http::run(a),
        BenchCommand::Corpus(c) => super::bench_corpus::run(c),
    }
}

/// One corpus file: (motion path, skeleton path, format).
pub(crate) fn corpus_files(data: &Path) -> anyhow::Result<Vec<(PathBuf, Option<PathBuf>, String)>> {
    let labels = data.join("labels.csv");
    let text = std::fs::read_to_string(&labels)
        .map_err(|e| anyhow::anyhow!("{}: {e}", labels.display()))?;
    let mut out = Vec::new();
    for line in text.lines().skip(1) {
        let cols: Vec<&str> = line.split(',').collect();
        if cols.len() < 3 {
            continue;
        }
        let fmt = cols[1].to_string();
        if fmt == "amc" {
            out.push((data.join(cols[0]), Some(data.join(cols[2])), fmt));
        } else if fmt == "bvh" {
            out.push((data.join(cols[0]), None, fmt));
        }
    }
    Ok(out)
}

/// A corpus file read into memory (with its ASF for AMC), so that the
/// benchmarks time parsing, not the disk.
struct Loaded {
    bytes: Vec<u8>,
    name: String,
    skel: Option<(Vec<u8>, String)>,
}

impl Loaded {
    fn read_all(
        files: &[(PathBuf, Option<PathBuf>, String)],
        format: Option<&str>,
    ) -> anyhow::Result<Vec<Loaded>> {
        files
            .iter()
            .filter(|f| format.is_none_or(|fmt| f.2 == fmt))
            .map(|(m, s, _)| {
                Ok(Loaded {
                    bytes: io::read_file(m)?,
                    name: m.display().to_string(),
                    skel: match s {
                        Some(s) => Some((io::read_file(s)?, s.display().to_string())),
                        None => None,
                    },
                })
            })
            .collect()
    }

    /// Parses the motion (and its skeleton) from memory.
    fn motion(&self) -> anyhow::Result<Motion> {
        let src = Source {
            name: &self.name,
            bytes: &self.bytes,
        };
        Ok(match &self.skel {
            Some((sb, sn)) => {
                let limits = crate::mocap::Limits::default();
                let skel = load_skeleton(
                    Source {
                        name: sn,
                        bytes: sb,
                    },
                    &limits,
                )?;
                load_amc(src, skel.value, Vec::new(), &limits)?.value
            }
            None => bvh::parse_bvh(&self.bytes, &self.name, None)?.value,
        })
    }
}

fn bench_parse(a: &CorpusArgs) -> anyhow::Result<()> {
    let files = corpus_files(&a.data)?;
    for fmt in ["amc", "bvh"] {
        let inputs = Loaded::read_all(&files, Some(fmt))?;
        let bytes: usize = inputs.iter().map(|l| l.bytes.len()).sum();
        let (mut best_parse, mut best_fk) = (f64::INFINITY, f64::INFINITY);
        let mut frames = 0usize;
        for _ in 0..a.repeat.max(1) {
            let t0 = Instant::now();
            let motions: Vec<Motion> = inputs
                .iter()
                .map(Loaded::motion)
                .collect::<anyhow::Result<_>>()?;
            let parse = t0.elapsed().as_secs_f64();
            let t1 = Instant::now();
            let mut check = 0.0f32;
            for m in &motions {
                let tr = m.trajectories();
                check += tr.get(tr.n_frames() - 1, 0)[1];
            }
            let fk = t1.elapsed().as_secs_f64();
            std::hint::black_box(check);
            frames = motions.iter().map(|m| m.n_frames()).sum();
            best_parse = best_parse.min(parse);
            best_fk = best_fk.min(fk);
        }
        let f = frames as f64;
        outln!(
            "{fmt}: {} files, {frames} frames, {:.1} MB | parse {:.0} frames/s ({:.0} MB/s) | FK {:.0} frames/s | parse+FK {:.0} frames/s per core",
            inputs.len(),
            bytes as f64 / 1e6,
            f / best_parse,
            bytes as f64 / 1e6 / best_parse,
            f / best_fk,
            f / (best_parse + best_fk)
        );
    }
    Ok(())
}

fn bench_features(a: &CorpusArgs) -> anyhow::Result<()> {
    use crate::features::FeatureSet;
    use crate::mocap::load::standard_trajectories;
    let inputs = Loaded::read_all(&corpus_files(&a.data)?, None)?;
    let load_all = || -> anyhow::Result<Vec<crate::mocap::StandardTrajectories>> {
        inputs
            .iter()
            .map(|l| Ok(standard_trajectories(&l.motion()?, None)?))
            .collect()
    };
    let motions = load_all()?;
    let (frames, fps) = super::features::bench(&motions, a.repeat);
    outln!(
        "features: {} motions, {frames} frames | 39 features on trajectories: {fps:.0} frames/s per core",
        motions.len()
    );
    let set = FeatureSet::standard();
    let mut best = f64::INFINITY;
    for _ in 0..a.repeat.max(1) {
        let t0 = Instant::now();
        let mut check = 0u64;
        for st in load_all()? {
            check ^= set.compute(&st).iter().fold(0, |x, r| x ^ r);
        }
        std::hint::black_box(check);
        best = best.min(t0.elapsed().as_secs_f64());
    }
    outln!(
        "pipeline: parse → FK → standard joints → 39 features: {:.0} frames/s per core",
        frames as f64 / best
    );
    Ok(())
}
