//! `relmo-bench templates`: the subsequence DTW's cells/s on one core, the
//! full retrieval's time, and the keyframe pre-selection against the full
//! DP (the keyframe part is `keyframes.rs`).

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use rayon::prelude::*;

use relmo::cli::load_labelled_hdm05;
use relmo::features::FeatureMatrix;
use relmo::templates::{learn_template, retrieve, HitParams, LearnOptions, Matcher, DEFAULT_DELTA};

/// Arguments of `relmo-bench templates`.
#[derive(Debug, clap::Args)]
pub struct BenchTemplatesArgs {
    /// Corpus folder with `labels.csv` and the HDM05 clips.
    #[arg(long, default_value = "../shared/data", env = "RELMO_DATA_DIR")]
    pub data: PathBuf,
    /// Times the database is repeated (a larger corpus).
    #[arg(long, default_value_t = 20)]
    pub copies: usize,
    /// Hit threshold τ.
    #[arg(long, default_value_t = 0.1)]
    pub tau: f64,
}

/// Runs `relmo-bench templates`: DP throughput on one core, the full
/// retrieval's time, and the keyframe pre-selection against the full DP.
pub fn run_bench(a: &BenchTemplatesArgs) -> anyhow::Result<()> {
    let clips = load_labelled_hdm05(&a.data.join("labels.csv"))?;
    let mut classes: Vec<String> = clips.iter().map(|c| c.label.clone()).collect();
    classes.sort();
    classes.dedup();
    // Templates learnt on all clips of each class (bd, bk, dg), as in the golden set.
    let ms: Vec<Matcher> = classes
        .par_iter()
        .map(|c| {
            let train: Vec<FeatureMatrix> = clips
                .iter()
                .filter(|x| &x.label == c)
                .map(|x| x.features.clone())
                .collect();
            learn_template(c, &train, &LearnOptions::default())
                .map(|(t, _)| Matcher::new(&t.quantize(DEFAULT_DELTA)))
        })
        .collect::<Result<_, _>>()?;
    let docs: Vec<&[u64]> = (0..a.copies.max(1))
        .flat_map(|_| clips.iter().map(|c| c.features.rows()))
        .collect();
    let frames: usize = docs.iter().map(|d| d.len()).sum();
    let mut out = std::io::stdout().lock();
    writeln!(
        out,
        "database: {} documents, {frames} frames at 30 Hz ({:.1} min); {} class MTs",
        docs.len(),
        frames as f64 / 30.0 / 60.0,
        ms.len()
    )?;
    // Single-core DP throughput.
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
    let mut cells = 0u64;
    let mut best = f64::INFINITY;
    for _ in 0..7 {
        let t0 = Instant::now();
        let mut check = 0.0;
        cells = 0;
        for m in &ms {
            let mut scratch = relmo::templates::matching::MatchScratch::default();
            let mut curve = relmo::templates::DistanceCurve::default();
            for d in &docs {
                m.curve_with(d, &mut scratch, &mut curve);
                check += curve.values.last().copied().unwrap_or(0.0).min(1e9);
                cells += (d.len() * m.len()) as u64;
            }
        }
        std::hint::black_box(check);
        best = best.min(t0.elapsed().as_secs_f64());
    }
    writeln!(
        out,
        "subsequence DTW (Δ_C only): {cells} cells in {best:.3} s: {:.2e} cells/s per core",
        cells as f64 / best
    )?;
    // Full retrieval, one core.
    let params = HitParams::with_tau(a.tau);
    let mut t_full = 0.0;
    let mut hits_full = 0usize;
    let mut lines = Vec::new();
    pool.install(|| {
        for m in &ms {
            let t0 = Instant::now();
            let full = retrieve(m, &docs, &params);
            t_full += t0.elapsed().as_secs_f64();
            hits_full += full.len();
            lines.push(format!(
                "  {:<30} K = {:>3}: {:>4} hits",
                m.name(),
                m.len(),
                full.len()
            ));
        }
    });
    for l in lines {
        writeln!(out, "{l}")?;
    }
    // The same material as one long stream (a recording session).
    let stream: Vec<u64> = docs.iter().flat_map(|d| d.iter().copied()).collect();
    let one: Vec<&[u64]> = vec![&stream];
    let (mut s_full, mut s_hits) = (0.0, 0usize);
    pool.install(|| {
        for m in &ms {
            let t0 = Instant::now();
            let full = retrieve(m, &one, &params);
            s_full += t0.elapsed().as_secs_f64();
            s_hits += full.len();
        }
    });
    writeln!(
        out,
        "one long stream ({} frames), τ = {}, one core: full DP {s_full:.3} s, {s_hits} hits",
        stream.len(),
        a.tau
    )?;
    writeln!(
        out,
        "retrieval at τ = {} over all classes, one core: full DP {t_full:.3} s, {hits_full} hits",
        a.tau
    )?;
    crate::keyframes::run(&clips, &classes, a.copies, a.tau, &mut out)?;
    Ok(())
}
