//! `relmo-bench index` (issue 4, item 7): the inverted-list index on an
//! augmented corpus (the shared files mirrored, rotated about Y and
//! time-scaled to ≥ 180 minutes at 120 Hz): build time, index bytes next to
//! the raw bytes, and query latency next to a linear scan of the same
//! feature sequences, in the same run.
//!
//! Two latencies per query type:
//!
//! * **hit set** — what the scan computes too: the set of hits as
//!   (document, first segment, last segment), or frame intervals AND-combined
//!   for a mask over several sub-indices; the speed-up is the ratio of
//!   their medians. That the two are the same sets is a test
//!   (`tests/index_queries.rs`, `real_data_queries_equal_the_scan`), not
//!   checked here.
//! * **ranked** — the whole answer of [`Searcher::search`]: the hit set plus
//!   scores (§6.7), native frame ranges and the sort by score; and the best
//!   50 of it by [`Searcher::search_top`], what the server returns by
//!   default (`limit` 50).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::Context;
use rayon::prelude::*;

use relmo::features::{FeatureMatrix, FeatureSet};
use relmo::index::{
    combine_and, scan, DocId, FeatureMask, IndexHit, Mode, MotionIndex, Query, QueryPlan, Searcher,
    SubIndexSearcher,
};
use relmo::mocap::io::load_standard;
use relmo::mocap::{StandardJoint, StandardTrajectories};
use relmo::segment::feature_sequence;

/// Arguments of `relmo-bench index`.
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
    /// Run only the query types whose name contains this text (e.g. `exact`).
    #[arg(long)]
    pub only: Option<String>,
    /// Also time every evaluation plan (lists, pairs, bitmaps) of the hit sets.
    #[arg(long)]
    pub plans: bool,
    /// Runs of every query per method; the fastest counts (warm caches for
    /// the index and the scan alike, as in a busy server).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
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

fn pct(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

/// Runs `relmo-bench index`.
pub fn bench_index(a: &BenchIndexArgs) -> anyhow::Result<()> {
    let files = crate::parse::corpus_files(&a.data)?;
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
    let snapshot_bytes: usize = (0..index.parts().len())
        .filter_map(|i| searcher.part(i))
        .map(SubIndexSearcher::heap_bytes)
        .sum();
    let segs: Vec<u64> = index.parts().iter().map(|p| p.n_segments()).collect();
    let lists: Vec<usize> = index.parts().iter().map(|p| p.n_lists()).collect();
    println!(
        "build: {:.3} s (decimation, segmentation, lists) + {:.3} s serialise + {:.3} s snapshot; segments upper/lower/mix {:?}, lists {:?}",
        build_s, ser_s, snap_s, segs, lists
    );
    println!(
        "index: {} bytes = {:.3} % of the raw-equivalent {:.1} MB ({:.1}× the source corpus's {:.1} MB); query snapshot in memory {:.1} MB (segment tables, lists, pair lists, bit columns)",
        bytes.len(),
        100.0 * bytes.len() as f64 / aug_bytes as f64,
        aug_bytes as f64 / 1e6,
        aug_bytes as f64 / raw_bytes as f64,
        raw_bytes as f64 / 1e6,
        snapshot_bytes as f64 / 1e6
    );

    snapshot_updates(&index, &searcher, &matrices[0], a.repeat.max(1))?;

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
    let right_leg = FeatureMask::parse("right-leg")?;
    let types: [(&str, FeatureMask, Mode); 8] = [
        ("exact (lower, 12 bits)", lower, Mode::Exact),
        ("fuzzy (F17,F18,F20,F21)", kick, Mode::Fuzzy),
        ("fuzzy (right leg)", right_leg, Mode::Fuzzy),
        ("adaptive (F17,F18,F20,F21)", kick, Mode::Adaptive),
        (
            "1-mismatch (F17,F18,F20,F21)",
            kick,
            Mode::Mismatch { k: 1 },
        ),
        ("1-mismatch exact (lower)", lower, Mode::Mismatch { k: 1 }),
        ("adaptive legs (lower AND mix)", legs, Mode::Adaptive),
        ("fuzzy legs (lower AND mix)", legs, Mode::Fuzzy),
    ];
    println!(
        "queries: {} examples of 0.5–2 s per type, one thread, best of {} runs each; p50 / p99 in ms; speed-up = scan p50 / index p50 of the hit sets",
        a.queries, a.repeat
    );
    for (name, mask, mode) in types {
        if a.only.as_ref().is_some_and(|o| !name.contains(o.as_str())) {
            continue;
        }
        let mut t = Timings::default();
        let mut plan_t: [Vec<f64>; 3] = Default::default();
        let mut n_hits: Vec<usize> = Vec::new();
        for ex in &examples {
            let Ok(q) = Query::from_example(searcher.layout(), ex, mask, mode) else {
                continue;
            };
            let r = a.repeat;
            // the hit sets are the tests' business (tests/index_queries.rs,
            // real_data_queries_equal_the_scan: every plan, the semi-join, the
            // top N); here they are timed
            let (_, ti) = best(r, || index_hit_set(&searcher, &q, QueryPlan::Auto));
            let (want, ts) = best(r, || scan_hit_set(&searcher, &seqs, &q));
            let (_, tr) = best(r, || searcher.search(&q));
            let (_, tt) = best(r, || searcher.search_top(&q, 50));
            if a.plans {
                for (i, plan) in [QueryPlan::Lists, QueryPlan::Pairs, QueryPlan::Bitmaps]
                    .into_iter()
                    .enumerate()
                {
                    let (_, t) = best(r, || index_hit_set(&searcher, &q, plan));
                    plan_t[i].push(t);
                }
            }
            t.push([ti, ts, tr, tt], want.len() <= 100);
            n_hits.push(want.len());
        }
        n_hits.sort_unstable();
        let n_q = n_hits.len();
        let mean = n_hits.iter().sum::<usize>() as f64 / n_q.max(1) as f64;
        t.sort();
        println!(
            "  {name:30} {n_q:4} q, hits/q mean {mean:6.0} median {:5} | hit set: index {:7.4} / {:7.4}, scan {:6.3} / {:6.3}, speed-up {:5.0}× | ranked: all {:7.4} / {:7.4}, top 50 {:7.4} / {:7.4} | {:3} q with ≤ 100 hits: {:5.0}×",
            n_hits.get(n_q / 2).copied().unwrap_or(0),
            pct(&t.index, 0.5),
            pct(&t.index, 0.99),
            pct(&t.scan, 0.5),
            pct(&t.scan, 0.99),
            pct(&t.scan, 0.5) / pct(&t.index, 0.5),
            pct(&t.ranked, 0.5),
            pct(&t.ranked, 0.99),
            pct(&t.top, 0.5),
            pct(&t.top, 0.99),
            t.sel_index.len(),
            pct(&t.sel_scan, 0.5) / pct(&t.sel_index, 0.5),
        );
        if a.plans {
            for v in &mut plan_t {
                v.sort_by(f64::total_cmp);
            }
            println!(
                "  {:30} plans, hit set p50: lists {:7.4}, pairs {:7.4}, bitmaps {:7.4}",
                "",
                pct(&plan_t[0], 0.5),
                pct(&plan_t[1], 0.5),
                pct(&plan_t[2], 0.5)
            );
        }
    }
    Ok(())
}

/// The result of `f` and its fastest time in ms over `runs` runs.
fn best<T>(runs: usize, mut f: impl FnMut() -> T) -> (T, f64) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..runs.max(1) {
        let t0 = Instant::now();
        let v = f();
        best = best.min(t0.elapsed().as_secs_f64() * 1e3);
        out = Some(v);
    }
    (out.expect("one run"), best)
}

/// Latencies of one query type.
#[derive(Default)]
struct Timings {
    index: Vec<f64>,
    scan: Vec<f64>,
    ranked: Vec<f64>,
    top: Vec<f64>,
    sel_index: Vec<f64>,
    sel_scan: Vec<f64>,
}

impl Timings {
    fn push(&mut self, [index, scan, ranked, top]: [f64; 4], selective: bool) {
        self.index.push(index);
        self.scan.push(scan);
        self.ranked.push(ranked);
        self.top.push(top);
        if selective {
            self.sel_index.push(index);
            self.sel_scan.push(scan);
        }
    }

    fn sort(&mut self) {
        for v in [
            &mut self.index,
            &mut self.scan,
            &mut self.ranked,
            &mut self.top,
            &mut self.sel_index,
            &mut self.sel_scan,
        ] {
            v.sort_by(f64::total_cmp);
        }
    }
}

/// A hit set: (document, first, last) — segments for one sub-index, 30 Hz
/// frames when several are AND-combined.
type HitSet = Vec<(DocId, u32, u32)>;

/// The index's hit set of a query under `plan`: for one sub-index the hit
/// ids of [`SubIndexSearcher`], mapped to documents by one pass over the
/// document spans (the ids come sorted); for several, the frame intervals
/// of [`Searcher::matches`] (the parts as a semi-join).
fn index_hit_set(searcher: &Searcher, q: &Query, plan: QueryPlan) -> HitSet {
    if q.parts.len() > 1 {
        return frames_of(searcher.matches(q, plan).ok());
    }
    let Some(part) = q.parts.first() else {
        return Vec::new();
    };
    let s = searcher.part(part.sub_index).expect("validated");
    let pos = part.query.positions();
    let last = pos.len().saturating_sub(1) as u32;
    let docs = s.spans();
    let mut i = 0;
    let mut to_doc = |a: u32, b: u32| {
        while docs[i].base + docs[i].n_segments <= a {
            i += 1;
        }
        (docs[i].doc, a - docs[i].base, b - docs[i].base)
    };
    let found: HitSet = match q.mode {
        Mode::Adaptive => s
            .adaptive_spans(pos, plan)
            .into_iter()
            .map(|(a, b)| to_doc(a, b))
            .collect(),
        mode => {
            let ids = match mode {
                Mode::Exact => s.exact_ids(
                    &part.query.as_exact(s.n_bits()).unwrap_or_default(),
                    plan,
                    None,
                ),
                Mode::Mismatch { k } => s.mismatch_ids(pos, k, plan, None),
                _ => s.fuzzy_ids(pos, plan, None),
            };
            ids.into_iter().map(|k| to_doc(k, k + last)).collect()
        }
    };
    found
}

/// The scan's hit set of a query, combined like the index's: every part
/// scanned in full, in query order, stopping when the AND is empty.
fn scan_hit_set(searcher: &Searcher, seqs: &[Vec<(u32, Vec<u32>)>], q: &Query) -> HitSet {
    let mut acc: Option<Vec<IndexHit>> = None;
    for part in &q.parts {
        let refs: Vec<(u32, &[u32])> = seqs[part.sub_index]
            .iter()
            .map(|(d, w)| (*d, w.as_slice()))
            .collect();
        let pos = part.query.positions();
        let s = searcher.part(part.sub_index).expect("validated");
        let found = match q.mode {
            Mode::Exact => scan::exact(&refs, &part.query.as_exact(s.n_bits()).unwrap_or_default()),
            Mode::Fuzzy => scan::fuzzy(&refs, pos),
            Mode::Adaptive => scan::adaptive(&refs, pos),
            Mode::Mismatch { k } => scan::mismatch(&refs, pos, k),
        };
        if q.parts.len() == 1 {
            return found;
        }
        let combined = and_frames(acc, s, &found);
        if combined.is_empty() {
            // nothing can survive the AND (the index stops here too)
            return Vec::new();
        }
        acc = Some(combined);
    }
    frames_of(acc)
}

/// One part's hits as frame intervals, ANDed with the previous parts'.
fn and_frames(
    acc: Option<Vec<IndexHit>>,
    s: &SubIndexSearcher,
    found: &[(DocId, u32, u32)],
) -> Vec<IndexHit> {
    let hits: Vec<IndexHit> = found
        .iter()
        .map(|&(d, a, b)| {
            let base = s.span(d).expect("document").base;
            let (start, _) = s.segment(base + a).expect("segment");
            let (s2, l2) = s.segment(base + b).expect("segment");
            IndexHit {
                doc: d,
                start_frame: start,
                end_frame: s2 + l2 - 1,
                native_start_frame: 0,
                native_end_frame: 0,
                segments: Default::default(),
                score: 1.0,
            }
        })
        .collect();
    match acc {
        None => hits,
        Some(prev) => combine_and(&prev, &hits),
    }
}

fn frames_of(acc: Option<Vec<IndexHit>>) -> HitSet {
    acc.unwrap_or_default()
        .iter()
        .map(|h| (h.doc, h.start_frame, h.end_frame))
        .collect()
}

/// The published snapshot's update ([`Searcher::updated`]) against a build
/// anew ([`MotionIndex::searcher`]), on a copy of the index: one document
/// added, one removed. Times the fastest of `repeat` runs, with the slowest.
fn snapshot_updates(
    index: &MotionIndex,
    searcher: &Searcher,
    extra: &FeatureMatrix,
    repeat: usize,
) -> anyhow::Result<()> {
    let time = |f: &dyn Fn() -> Searcher| {
        let mut t: Vec<f64> = (0..repeat)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(f());
                t.elapsed().as_secs_f64()
            })
            .collect();
        t.sort_by(f64::total_cmp);
        (t[0], t[t.len() - 1])
    };
    let mut changed = index.clone();
    changed.add_motion("extra", extra)?;
    let delta = changed.delta_since(searcher).context("same layout")?;
    let (anew, anew_max) = time(&|| changed.searcher());
    let (add, add_max) = time(&|| searcher.updated(&delta).expect("an append applies"));
    anyhow::ensure!(
        searcher.updated(&delta).as_ref() == Some(&changed.searcher()),
        "the updated snapshot differs from the one built anew"
    );
    let mut removed = index.clone();
    let first = *index.documents().keys().next().context("documents")?;
    removed.remove(first);
    let delta = removed.delta_since(searcher).context("same layout")?;
    let (del, del_max) = time(&|| searcher.updated(&delta).expect("a removal applies"));
    println!(
        "snapshot: built anew {:.1} ms (slowest {:.1}); updated, 1 document added ({} frames at 120 Hz) {:.1} ms (slowest {:.1}), 1 removed {:.1} ms (slowest {:.1}); fastest of {repeat}",
        anew * 1e3,
        anew_max * 1e3,
        extra.n_frames(),
        add * 1e3,
        add_max * 1e3,
        del * 1e3,
        del_max * 1e3,
    );
    Ok(())
}
