//! The keyframe part of `relmo-bench templates`: MT retrieval with keyframe
//! pre-selection through the index (algorithms.md §7.6,
//! [`relmo::templates::keyframes`]) next to the full subsequence DTW, on the
//! same database in the same run: the fraction of DP cells computed, the
//! time, the full DP's hits kept, and — leave one actor out — the relevant
//! clips found by each.

use std::io::Write;
use std::time::Instant;

use rayon::prelude::*;

use relmo::index::MotionIndex;
use relmo::templates::eval::Clip;
use relmo::templates::keyframes::{retrieve_keyframes, KeyframeHit, KeyframeParams};
use relmo::templates::{
    learn_template, retrieve, HitParams, LearnOptions, Matcher, MotionTemplate, RetrievalHit,
    DEFAULT_DELTA,
};

fn index_of(docs: &[&[u64]]) -> anyhow::Result<MotionIndex> {
    let mut index = MotionIndex::standard();
    for (i, rows) in docs.iter().enumerate() {
        let doc = index.add_rows_30hz(&format!("d{i}"), 30.0, rows.len() as u32, 1, rows)?;
        anyhow::ensure!(doc as usize == i, "index documents are numbered in order");
    }
    Ok(index)
}

fn learn(clips: &[&Clip], class: &str) -> anyhow::Result<(MotionTemplate, Matcher)> {
    let train: Vec<_> = clips.iter().map(|c| c.features.clone()).collect();
    let (t, _) = learn_template(class, &train, &LearnOptions::default())?;
    let m = Matcher::new(&t.quantize(DEFAULT_DELTA));
    Ok((t, m))
}

/// A full-DP hit is kept when a keyframe hit in the same document overlaps it.
fn kept(full: &[RetrievalHit], fast: &[KeyframeHit]) -> usize {
    full.iter()
        .filter(|f| {
            fast.iter().any(|k| {
                k.doc as usize == f.doc
                    && k.hit.start_frame <= f.hit.end_frame
                    && f.hit.start_frame <= k.hit.end_frame
            })
        })
        .count()
}

/// Full and keyframe retrieval of every template on one database, one run.
struct Comparison {
    t_full: f64,
    t_kf: f64,
    total: u64,
    computed: u64,
    n_full: usize,
    n_kept: usize,
    /// One report line per template.
    lines: Vec<String>,
}

impl Comparison {
    /// "full DP … s; keyframes … s (…× faster), … % of the DP cells, k/n of
    /// the full DP's hits kept (… %)".
    fn summary(&self) -> String {
        format!(
            "full DP {:.3} s; keyframes {:.3} s ({:.1}× faster), {:.1} % of the DP cells, {}/{} of the full DP's hits kept ({:.1} %)",
            self.t_full,
            self.t_kf,
            self.t_full / self.t_kf.max(1e-12),
            100.0 * self.computed as f64 / self.total.max(1) as f64,
            self.n_kept,
            self.n_full,
            100.0 * self.n_kept as f64 / self.n_full.max(1) as f64
        )
    }
}

fn compare(
    templates: &[(MotionTemplate, Matcher)],
    docs: &[&[u64]],
    searcher: &relmo::index::Searcher,
    params: &HitParams,
    kp: &KeyframeParams,
) -> Comparison {
    let mut c = Comparison {
        t_full: 0.0,
        t_kf: 0.0,
        total: 0,
        computed: 0,
        n_full: 0,
        n_kept: 0,
        lines: Vec::new(),
    };
    for (t, m) in templates {
        let s = Instant::now();
        let full = retrieve(m, docs, params);
        c.t_full += s.elapsed().as_secs_f64();
        let s = Instant::now();
        let (fast, stats) = retrieve_keyframes(t, m, searcher, params, kp);
        c.t_kf += s.elapsed().as_secs_f64();
        c.total += stats.cells_total;
        c.computed += stats.cells_computed;
        let k = kept(&full, &fast);
        c.n_full += full.len();
        c.n_kept += k;
        c.lines.push(format!(
            "  {:<30} K = {:>3}: keyframes compute {:>5.1} % of the cells in {:>4} windows, keep {k}/{} hits of the full DP",
            m.name(),
            m.len(),
            100.0 * stats.fraction(),
            stats.windows,
            full.len()
        ));
    }
    c
}

/// Runs the keyframe comparison and writes its report to `out`.
pub fn run(
    clips: &[Clip],
    classes: &[String],
    copies: usize,
    tau: f64,
    out: &mut impl Write,
) -> anyhow::Result<()> {
    let kp = KeyframeParams::default();
    let params = HitParams::with_tau(tau);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;

    // 1. The bench database (every clip, `copies` times), all-clip templates.
    let docs: Vec<&[u64]> = (0..copies.max(1))
        .flat_map(|_| clips.iter().map(|c| c.features.rows()))
        .collect();
    let t0 = Instant::now();
    let index = index_of(&docs)?;
    let searcher = index.searcher();
    let index_s = t0.elapsed().as_secs_f64();
    let all: Vec<&Clip> = clips.iter().collect();
    let templates: Vec<(MotionTemplate, Matcher)> = classes
        .par_iter()
        .map(|c| {
            let mine: Vec<&Clip> = all.iter().copied().filter(|x| &x.label == c).collect();
            learn(&mine, c)
        })
        .collect::<anyhow::Result<_>>()?;
    let c = pool.install(|| compare(&templates, &docs, &searcher, &params, &kp));
    writeln!(
        out,
        "keyframe pre-selection through the index (§7.6; index of the same {} documents built in {index_s:.3} s):",
        docs.len()
    )?;
    for l in &c.lines {
        writeln!(out, "{l}")?;
    }
    writeln!(
        out,
        "retrieval at τ = {tau} over all classes, one core: {}",
        c.summary()
    )?;

    // 2. The same material as one long stream (a recording session).
    let stream: Vec<u64> = docs.iter().flat_map(|d| d.iter().copied()).collect();
    let one: Vec<&[u64]> = vec![&stream];
    let index = index_of(&one)?;
    let searcher = index.searcher();
    let c = pool.install(|| compare(&templates, &one, &searcher, &params, &kp));
    writeln!(
        out,
        "one long stream ({} frames), one core: {}",
        stream.len(),
        c.summary()
    )?;

    // 3. Leave one actor out: relevant clips found by the full DP and by the
    //    keyframe retrieval, with templates that never saw the test actor.
    let mut groups: Vec<&str> = clips.iter().map(|c| c.group.as_str()).collect();
    groups.sort_unstable();
    groups.dedup();
    let (mut rel, mut found_full, mut found_kf) = (0usize, 0usize, 0usize);
    let (mut hits_full, mut good_full, mut hits_kf, mut good_kf) = (0usize, 0usize, 0usize, 0usize);
    let (mut cells_kf, mut cells_all) = (0u64, 0u64);
    for g in &groups {
        let test: Vec<&Clip> = clips.iter().filter(|c| c.group == *g).collect();
        let docs: Vec<&[u64]> = test.iter().map(|c| c.features.rows()).collect();
        let index = index_of(&docs)?;
        let searcher = index.searcher();
        for c in classes {
            let train: Vec<&Clip> = clips
                .iter()
                .filter(|x| x.group != *g && &x.label == c)
                .collect();
            if train.is_empty() {
                continue;
            }
            let (t, m) = learn(&train, c)?;
            let full = retrieve(&m, &docs, &params);
            let (fast, stats) = retrieve_keyframes(&t, &m, &searcher, &params, &kp);
            cells_kf += stats.cells_computed;
            cells_all += stats.cells_total;
            let relevant = |d: usize| test[d].label == *c;
            rel += test.iter().filter(|x| x.label == *c).count();
            let mut f1 = vec![false; test.len()];
            let mut f2 = vec![false; test.len()];
            for h in &full {
                hits_full += 1;
                if relevant(h.doc) {
                    good_full += 1;
                    f1[h.doc] = true;
                }
            }
            for h in &fast {
                hits_kf += 1;
                if relevant(h.doc as usize) {
                    good_kf += 1;
                    f2[h.doc as usize] = true;
                }
            }
            found_full += f1.iter().filter(|&&x| x).count();
            found_kf += f2.iter().filter(|&&x| x).count();
        }
    }
    let ratio = |a: usize, b: usize| a as f64 / b.max(1) as f64;
    writeln!(
        out,
        "leave one actor out at τ = {tau}: relevant clips found: full DP {found_full}/{rel} (recall {:.3}, precision {:.3}); keyframes {found_kf}/{rel} (recall {:.3}, precision {:.3}) with {:.1} % of the DP cells",
        ratio(found_full, rel),
        ratio(good_full, hits_full),
        ratio(found_kf, rel),
        ratio(good_kf, hits_kf),
        100.0 * cells_kf as f64 / cells_all.max(1) as f64
    )?;
    Ok(())
}
