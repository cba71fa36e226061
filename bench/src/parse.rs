//! `relmo-bench parse|features`: throughput of the readers, forward
//! kinematics and the features on a corpus (single thread, so the figures
//! are per core).

use std::path::{Path, PathBuf};
use std::time::Instant;

use relmo::features::FeatureSet;
use relmo::mocap::load::Source;
use relmo::mocap::{io, Motion, StandardTrajectories};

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
        let skel = self.skel.as_ref().map(|(sb, sn)| Source {
            name: sn,
            bytes: sb,
        });
        let loaded = relmo::mocap::load(src, skel.into(), &Default::default())?;
        Ok(loaded.into_motion().expect("AMC or BVH"))
    }
}

/// Runs `relmo-bench parse`.
pub(crate) fn parse(a: &CorpusArgs) -> anyhow::Result<()> {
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
    bench_c3d(a)
}

/// The best of `repeat` timings of `f`, seconds.
fn best_of(repeat: usize, mut f: impl FnMut() -> anyhow::Result<()>) -> anyhow::Result<f64> {
    let mut best = f64::INFINITY;
    for _ in 0..repeat.max(1) {
        let t0 = Instant::now();
        f()?;
        best = best.min(t0.elapsed().as_secs_f64());
    }
    Ok(best)
}

/// C3D: parsing the corpus's files (`c3d/*.c3d`), and parsing plus the
/// Plug-in Gait map (gaps filled) on a synthetic 120 Hz file of the 39
/// full-body markers, 100 000 frames, float and integer.
fn bench_c3d(a: &CorpusArgs) -> anyhow::Result<()> {
    use relmo::mocap::c3d::write::{write_c3d, WriteOptions};
    use relmo::mocap::c3d::{parse_c3d, MarkerMotion};
    use relmo::mocap::load::{load_c3d, C3dOptions, LoadOptions};
    use relmo::mocap::MarkerMap;
    let mut paths: Vec<PathBuf> = match std::fs::read_dir(a.data.join("c3d")) {
        Ok(d) => d.filter_map(|e| Some(e.ok()?.path())).collect(),
        Err(_) => Vec::new(),
    };
    paths.retain(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("c3d")));
    paths.sort();
    for p in &paths {
        let bytes = io::read_file(p)?;
        let name = p.display().to_string();
        let m = parse_c3d(&bytes, &name)?.value;
        let reps = 200;
        let t = best_of(a.repeat, || {
            for _ in 0..reps {
                std::hint::black_box(parse_c3d(&bytes, &name)?.value.n_gaps());
            }
            Ok(())
        })? / reps as f64;
        outln!(
            "c3d {}: {} markers, {} frames | parse {:.0} frames/s per core",
            p.file_name().unwrap_or_default().to_string_lossy(),
            m.n_markers(),
            m.n_frames(),
            m.n_frames() as f64 / t
        );
    }
    let map = MarkerMap::by_name("plug-in-gait").expect("built-in map");
    // The map's markers and the rest of the full-body set (wands, RBAK): 39.
    let mut labels: Vec<String> = map.markers().iter().map(|s| s.to_string()).collect();
    for l in [
        "LTHI", "RTHI", "LTIB", "RTIB", "LUPA", "RUPA", "LFRM", "RFRM", "RBAK",
    ] {
        labels.push(l.to_string());
    }
    let n = 100_000;
    let mut m = MarkerMotion::new(120.0, labels, "mm", n);
    for t in 0..n {
        for k in 0..m.n_markers() {
            let w = t as f32 / 120.0 + k as f32;
            let p = [
                300.0 * w.sin() + 10.0,
                300.0 * w.cos() + 10.0,
                50.0 * k as f32 + 80.0,
            ];
            // One sample in 97 is a gap (most filled, as the gaps are short).
            m.set(t, k, ((t * 31 + k) % 97 != 0).then_some(p));
        }
    }
    let c3d = C3dOptions {
        marker_map: Some(map),
        ..C3dOptions::default()
    };
    for (kind, o) in [
        ("float", WriteOptions::default()),
        (
            "integer",
            WriteOptions {
                integer_scale: Some(0.1),
                ..WriteOptions::default()
            },
        ),
    ] {
        let bytes = write_c3d(&m, &o);
        let src = relmo::mocap::Source {
            name: "synthetic.c3d",
            bytes: &bytes,
        };
        let parse = best_of(a.repeat, || {
            std::hint::black_box(parse_c3d(&bytes, src.name)?.value.n_gaps());
            Ok(())
        })?;
        let whole = best_of(a.repeat, || {
            let j = load_c3d(src, &LoadOptions::default(), &c3d)?.value;
            std::hint::black_box(j.n_unknown());
            Ok(())
        })?;
        outln!(
            "c3d synthetic plug-in-gait {kind}: {} markers, {n} frames, {:.1} MB | parse {:.0} frames/s | parse + gap filling + marker map {:.0} frames/s per core",
            m.n_markers(),
            bytes.len() as f64 / 1e6,
            n as f64 / parse,
            n as f64 / whole
        );
    }
    Ok(())
}

/// Runs `relmo-bench features`.
pub(crate) fn features(a: &CorpusArgs) -> anyhow::Result<()> {
    use relmo::mocap::load::standard_trajectories;
    let inputs = Loaded::read_all(&corpus_files(&a.data)?, None)?;
    let load_all = || -> anyhow::Result<Vec<StandardTrajectories>> {
        inputs
            .iter()
            .map(|l| Ok(standard_trajectories(&l.motion()?, None)?))
            .collect()
    };
    let motions = load_all()?;
    let (frames, fps) = bench(&motions, a.repeat);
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

/// Throughput of the standard 39 features on trajectories, single thread
/// (so per core): computes [`FeatureSet::compute`] on every motion, `repeat`
/// times, and returns the best pass as (total frames, frames per second).
/// For `relmo-bench features`.
fn bench(motions: &[StandardTrajectories], repeat: usize) -> (usize, f64) {
    let set = FeatureSet::standard();
    let frames: usize = motions.iter().map(|m| m.n_frames()).sum();
    let mut best = f64::INFINITY;
    let mut checksum = 0u64;
    for _ in 0..repeat.max(1) {
        let start = Instant::now();
        for m in motions {
            let f = set.compute(m);
            checksum = checksum.wrapping_add(f.iter().fold(0u64, |a, r| a ^ r));
        }
        best = best.min(start.elapsed().as_secs_f64());
    }
    std::hint::black_box(checksum);
    (frames, frames as f64 / best)
}
