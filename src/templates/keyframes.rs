//! Keyframe pre-selection of MT retrieval through the inverted-list index
//! (algorithms.md §7.6, the authors' `keyframesChoose2.m` and
//! `keyframeSequenceFindMultIndexMismatch.m`).
//!
//! The full retrieval of [`super::retrieve`] runs the subsequence DTW over
//! every frame of the database. Here a few characteristic template columns
//! (*keyframes*) are looked up in the index first, and the DTW runs only on
//! the frames around ordered chains of keyframe matches:
//!
//! 1. **Keyframes** ([`choose_keyframes`]). The (weight-expanded) template is
//!    quantised with δ (raised by 0.01 up to 0.2 until a keyframe is found),
//!    optionally smoothed over time with a [1 1 1]/3 box padded with 0.5 —
//!    an entry stays consistent only when it and both neighbours are the same
//!    0 or 1. Each column c and each sub-index s holding some of the
//!    template's features F_s gets the score
//!    (2·#ones + 1.2·#zeros)/|F_s|, times a Hann taper over the first and the
//!    last 20 % of the columns. Up to 8 (column, sub-index) pairs with score
//!    ≥ 0.9 are picked greedily, best first; each pick suppresses the
//!    columns within ±5 of it in *every* sub-index (our reading of "suppress
//!    ±5 frames around each pick": keyframes are spread over time).
//! 2. **Fuzzy lists.** Keyframe (c, s) admits every code of sub-index s that
//!    differs from the column's consistent bits in at most one feature
//!    (1 feature mismatch); its matches are the index segments with such
//!    codes, merged into maximal runs of frames.
//! 3. **Chains.** Inside one document, matches of the keyframes in column
//!    order at times t₁ ≤ t₂ ≤ … ≤ t_m with t_m − t₁ ≤ 2·(c_m − c₁ + 1)
//!    frames. For each run of the first keyframe the chain is followed
//!    greedily (each next keyframe at its earliest match not before the
//!    previous one), which finds the earliest possible t_m for that run.
//! 4. **Candidates.** Each chain gives the frames [t₁ − 3·c₁, t_m + 3·(K − c_m)]
//!    (K = template length). The paper's window ends at t₁ + 3·(K − c_m);
//!    ending it at t_m instead (our choice) never makes it shorter and keeps
//!    the end of slow performances inside it. Overlapping windows are
//!    merged.
//! 5. The subsequence DTW runs on each window's rows alone (rebuilt from the
//!    index segments, [`Searcher::frame_rows`]), so a match must lie inside
//!    a window; hits are extracted as in §7.5 with the caller's τ (the
//!    toolbox uses τ = 0.15 in this mode).
//!
//! This is a heuristic: it may miss hits whose performance lacks a
//! keyframe. `relmo-bench templates` reports the fraction of DP cells it
//! computes and the recall it keeps.
//!
//! Principal items: [`choose_keyframes`], [`candidate_windows`],
//! [`retrieve_keyframes`], [`KeyframeParams`], [`CandidateStats`].

use rayon::prelude::*;

use super::matching::{extract_hits, DistanceCurve, HitParams, MatchHit, MatchScratch, Matcher};
use super::template::{MotionTemplate, QuantizedTemplate};
use crate::cancel::{Cancel, Cancelled};
use crate::index::{DocId, Searcher};
use crate::segment::BitProjection;

/// Work done by a retrieval restricted to candidate windows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct CandidateStats {
    /// DP cells of the full retrieval (template length × frames).
    pub cells_total: u64,
    /// DP cells actually computed.
    pub cells_computed: u64,
    /// DP windows run.
    pub windows: usize,
}

impl CandidateStats {
    /// cells_computed / cells_total (0 for an empty database).
    pub fn fraction(&self) -> f64 {
        if self.cells_total == 0 {
            0.0
        } else {
            self.cells_computed as f64 / self.cells_total as f64
        }
    }
}

/// Parameters of the keyframe pre-selection; the defaults are §7.6's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframeParams {
    /// First quantisation threshold δ (0.1).
    pub delta: f64,
    /// Largest δ tried when no column qualifies (0.2, in steps of 0.01).
    pub max_delta: f64,
    /// Smooth the quantised template over time first (true).
    pub smooth: bool,
    /// Least keyframe score (0.9).
    pub min_score: f64,
    /// Most keyframes (8).
    pub max_keyframes: usize,
    /// Columns suppressed on each side of a pick (5).
    pub suppress: usize,
    /// Features that may be wrong in a keyframe match (1).
    pub mismatches: u32,
    /// Longest chain span, in units of the keyframes' column span + 1 (2).
    pub span_factor: f64,
    /// Window margin before the first / after the last keyframe, in units
    /// of the template columns outside the keyframes (3).
    pub margin_factor: f64,
}

impl Default for KeyframeParams {
    fn default() -> KeyframeParams {
        KeyframeParams {
            delta: 0.1,
            max_delta: 0.2,
            smooth: true,
            min_score: 0.9,
            max_keyframes: 8,
            suppress: 5,
            mismatches: 1,
            span_factor: 2.0,
            margin_factor: 3.0,
        }
    }
}

/// One keyframe: a column of the expanded template and a sub-index, with the
/// column's consistent bits packed into that sub-index's code space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Keyframe {
    /// Column of the weight-expanded template.
    pub column: usize,
    /// Sub-index (position in the index layout).
    pub sub_index: usize,
    /// Code bits of the consistent features.
    pub care: u32,
    /// Code bits of the features that are on.
    pub value: u32,
}

/// The keyframes of a template, in column order, and how they were found.
#[derive(Debug, Clone, PartialEq)]
pub struct Keyframes {
    /// Keyframes sorted by column (then sub-index).
    pub keyframes: Vec<Keyframe>,
    /// Length K of the expanded template.
    pub len: usize,
    /// The δ at which they were found.
    pub delta: f64,
}

/// The keyframes of `template` for an index with `layout` (step 1 of the
/// module docs). Empty when no column scores high enough even at
/// `max_delta`; [`retrieve_keyframes`] then falls back to the full DP.
pub fn choose_keyframes(
    template: &MotionTemplate,
    layout: &[BitProjection],
    params: &KeyframeParams,
) -> Keyframes {
    let mut delta = params.delta;
    loop {
        let q = template.quantize(delta).expanded();
        let keyframes = keyframes_at(&q, layout, params);
        // δ steps of 0.01 from a decimal start: compare with a little slack
        if !keyframes.is_empty() || delta + 0.005 >= params.max_delta {
            return Keyframes {
                keyframes,
                len: q.len(),
                delta,
            };
        }
        delta = ((delta + 0.01) * 100.0).round() / 100.0;
    }
}

fn keyframes_at(
    q: &QuantizedTemplate,
    layout: &[BitProjection],
    params: &KeyframeParams,
) -> Vec<Keyframe> {
    let k_len = q.len();
    let features = q.features().iter().fold(0u64, |m, &id| m | 1 << (id - 1));
    let (mut ones, mut zeros): (Vec<u64>, Vec<u64>) = (0..k_len)
        .map(|k| (q.ones()[k], q.care()[k] & !q.ones()[k]))
        .unzip();
    if params.smooth {
        // [1 1 1]/3 with 0.5 padding stays exactly 0 (1) only where the
        // entry and both neighbours are 0 (1); the padding is never 0 or 1.
        let at = |v: &[u64], k: isize| {
            if k < 0 || k as usize >= k_len {
                0
            } else {
                v[k as usize]
            }
        };
        let (o, z) = (ones.clone(), zeros.clone());
        for k in 0..k_len as isize {
            ones[k as usize] = at(&o, k - 1) & o[k as usize] & at(&o, k + 1);
            zeros[k as usize] = at(&z, k - 1) & z[k as usize] & at(&z, k + 1);
        }
    }
    let taper_len = (0.2 * k_len as f64).round().max(1.0) as usize;
    let taper = |k: usize| {
        let d = k.min(k_len - 1 - k);
        if d >= taper_len {
            1.0
        } else {
            let x = std::f64::consts::FRAC_PI_2 * (d as f64 + 0.5) / taper_len as f64;
            x.sin() * x.sin()
        }
    };
    let mut scored: Vec<(f64, usize, usize)> = Vec::new();
    for (s, proj) in layout.iter().enumerate() {
        let fs = features & proj.mask();
        let n = fs.count_ones();
        if n == 0 {
            continue;
        }
        for k in 0..k_len {
            let o = (ones[k] & fs).count_ones() as f64;
            let z = (zeros[k] & fs).count_ones() as f64;
            let score = (2.0 * o + 1.2 * z) / n as f64 * taper(k);
            if score >= params.min_score {
                scored.push((score, k, s));
            }
        }
    }
    // best first; ties by column, then sub-index (deterministic)
    scored.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut picked: Vec<Keyframe> = Vec::new();
    for (_, k, s) in scored {
        if picked.len() >= params.max_keyframes {
            break;
        }
        if picked
            .iter()
            .any(|p| p.column.abs_diff(k) <= params.suppress)
        {
            continue;
        }
        let proj = &layout[s];
        let fs = features & proj.mask();
        picked.push(Keyframe {
            column: k,
            sub_index: s,
            care: proj.pack((ones[k] | zeros[k]) & fs),
            value: proj.pack(ones[k] & fs),
        });
    }
    picked.sort_by_key(|p| (p.column, p.sub_index));
    picked
}

/// A DP window of one document: 30 Hz frames `start..end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeyframeWindow {
    /// The document.
    pub doc: DocId,
    /// First frame (30 Hz).
    pub start: u32,
    /// One past the last frame.
    pub end: u32,
}

/// Sorts half-open frame intervals `[start, end)` and merges the ones that
/// overlap or touch.
fn merge_intervals(v: &mut Vec<(u32, u32)>) {
    v.sort_unstable();
    let mut w = 0;
    for i in 0..v.len() {
        if w > 0 && v[i].0 <= v[w - 1].1 {
            v[w - 1].1 = v[w - 1].1.max(v[i].1);
        } else {
            v[w] = v[i];
            w += 1;
        }
    }
    v.truncate(w);
}

/// Runs of frames `[start, end)` of each document where a keyframe matches,
/// sorted and merged: `runs[d]` for the d-th document of `docs`.
fn keyframe_runs(
    searcher: &Searcher,
    kf: &Keyframe,
    mismatches: u32,
    docs: &[DocId],
) -> Vec<Vec<(u32, u32)>> {
    let mut runs: Vec<Vec<(u32, u32)>> = vec![Vec::new(); docs.len()];
    let Some(part) = searcher.part(kf.sub_index) else {
        return runs;
    };
    let admits = |c: u32| ((c ^ kf.value) & kf.care).count_ones() <= mismatches;
    for (_, list) in part.lists_where(admits) {
        for &id in list {
            if let Some((doc, start, len)) = part.locate(id) {
                if let Ok(d) = docs.binary_search(&doc) {
                    runs[d].push((start, start + len));
                }
            }
        }
    }
    runs.iter_mut().for_each(merge_intervals);
    runs
}

/// The earliest end of a chain through the keyframes `rest` (after the
/// first) that starts at frame `t` of document `d`: each keyframe at its
/// earliest match not before the previous one (which minimises every t_i).
fn chain_end(rest: &[Vec<Vec<(u32, u32)>>], d: usize, t: u32) -> Option<u32> {
    let mut t = t;
    for r in rest {
        let list = &r[d];
        let i = list.partition_point(|&(_, e)| e <= t);
        let &(s, _) = list.get(i)?;
        t = t.max(s);
    }
    Some(t)
}

/// The DP windows of every indexed document (steps 2–4 of the module docs),
/// sorted by document and start. No keyframes: every document whole.
pub fn candidate_windows(
    searcher: &Searcher,
    keyframes: &Keyframes,
    params: &KeyframeParams,
) -> Vec<KeyframeWindow> {
    let docs: Vec<(DocId, u32)> = searcher
        .documents()
        .iter()
        .map(|(&d, info)| (d, info.n_frames_30))
        .collect();
    let kfs = &keyframes.keyframes;
    if kfs.is_empty() {
        return docs
            .iter()
            .filter(|&&(_, n)| n > 0)
            .map(|&(doc, n)| KeyframeWindow {
                doc,
                start: 0,
                end: n,
            })
            .collect();
    }
    let ids: Vec<DocId> = docs.iter().map(|d| d.0).collect();
    let runs: Vec<Vec<Vec<(u32, u32)>>> = kfs
        .iter()
        .map(|kf| keyframe_runs(searcher, kf, params.mismatches, &ids))
        .collect();
    let (c1, cm) = (kfs[0].column, kfs[kfs.len() - 1].column);
    let limit = (params.span_factor * (cm - c1 + 1) as f64).floor() as u32;
    let before = (params.margin_factor * c1 as f64).ceil() as u32;
    let after = (params.margin_factor * (keyframes.len - cm) as f64).ceil() as u32;
    let mut out = Vec::new();
    let mut cuts: Vec<u32> = Vec::new();
    for (d, &(doc, n)) in docs.iter().enumerate() {
        let mut windows: Vec<(u32, u32)> = Vec::new();
        for &(s1, e1) in &runs[0][d] {
            // The earliest chain end g(t) from a start t is constant or t
            // between two consecutive run boundaries of any keyframe, so
            // evaluating it at each boundary inside [s1, e1) gives every
            // valid start. The runs are sorted and disjoint: only those
            // reaching into (s1, e1) have such boundaries.
            cuts.clear();
            cuts.extend([s1, e1]);
            for r in &runs[1..] {
                let list = &r[d];
                let first = list.partition_point(|&(_, e)| e <= s1);
                for &(s, e) in list[first..].iter().take_while(|&&(s, _)| s < e1) {
                    cuts.extend([s, e].into_iter().filter(|&b| b > s1 && b < e1));
                }
            }
            cuts.sort_unstable();
            cuts.dedup();
            for c in cuts.windows(2) {
                let (a, b) = (c[0], c[1] - 1); // elementary interval [a, b]
                let Some(g) = chain_end(&runs[1..], d, a) else {
                    continue;
                };
                let (lo, g_hi) = if g == a {
                    (a, b) // every keyframe matches throughout: g(t) = t
                } else {
                    (a.max(g.saturating_sub(limit)), g)
                };
                if lo > b {
                    continue;
                }
                let start = lo.saturating_sub(before);
                let end = (g_hi.max(b) + after + 1).min(n);
                if start < end {
                    windows.push((start, end));
                }
            }
        }
        merge_intervals(&mut windows);
        out.extend(
            windows
                .into_iter()
                .map(|(start, end)| KeyframeWindow { doc, start, end }),
        );
    }
    out
}

/// A hit of [`retrieve_keyframes`]: an index document and the match (frames
/// at 30 Hz).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct KeyframeHit {
    /// The index document.
    pub doc: DocId,
    /// The match.
    pub hit: MatchHit,
}

/// MT retrieval over an index with keyframe pre-selection (module docs):
/// the hits (sorted by cost, then document and frames; at most
/// `params.max_hits`), and the DP cells computed next to those of a full
/// retrieval. `template` is the real-valued MT the `matcher` was quantised
/// from (keyframes may need another δ).
pub fn retrieve_keyframes(
    template: &MotionTemplate,
    matcher: &Matcher,
    searcher: &Searcher,
    params: &HitParams,
    kp: &KeyframeParams,
) -> (Vec<KeyframeHit>, CandidateStats) {
    let windows = keyframe_windows(template, searcher, kp);
    match retrieve_in_windows(matcher, searcher, &windows, params, &Cancel::never()) {
        Ok(r) => r,
        Err(_) => unreachable!("never cancelled"),
    }
}

/// Steps 1–4 of [`retrieve_keyframes`]: the keyframes of `template` and
/// the candidate windows of their chains (index work only, no DP).
pub fn keyframe_windows(
    template: &MotionTemplate,
    searcher: &Searcher,
    kp: &KeyframeParams,
) -> Vec<KeyframeWindow> {
    let kfs = choose_keyframes(template, searcher.layout(), kp);
    candidate_windows(searcher, &kfs, kp)
}

/// The DP cells step 5 computes on `windows` for a template of `n`
/// (expanded) columns: known before the DP runs, for size limits.
pub fn window_cells(windows: &[KeyframeWindow], n: usize) -> u64 {
    windows
        .iter()
        .map(|w| u64::from(w.end - w.start))
        .sum::<u64>()
        .saturating_mul(n as u64)
}

/// Step 5 of [`retrieve_keyframes`] on the windows of [`keyframe_windows`],
/// checking `cancel` before every document and between blocks of DP cells.
pub fn retrieve_in_windows(
    matcher: &Matcher,
    searcher: &Searcher,
    windows: &[KeyframeWindow],
    params: &HitParams,
    cancel: &Cancel,
) -> Result<(Vec<KeyframeHit>, CandidateStats), Cancelled> {
    let n = matcher.len();
    // windows grouped by document, in document order
    let mut groups: Vec<&[KeyframeWindow]> = Vec::new();
    let mut i = 0;
    while i < windows.len() {
        let j = i + windows[i..].partition_point(|w| w.doc == windows[i].doc);
        groups.push(&windows[i..j]);
        i = j;
    }
    let per_doc: Vec<(Vec<KeyframeHit>, u64)> = groups
        .par_iter()
        .map_init(
            || (MatchScratch::default(), DistanceCurve::default()),
            |(scratch, part), ws| {
                cancel.check()?;
                let doc = ws[0].doc;
                let m = searcher.documents()[&doc].n_frames_30 as usize;
                let mut curve = DistanceCurve {
                    values: vec![f64::INFINITY; m],
                    starts: vec![0; m],
                };
                let mut cells = 0u64;
                for w in ws.iter() {
                    let rows = searcher.frame_rows(doc, w.start, w.end - 1);
                    matcher.curve_with_cancel(&rows, scratch, part, cancel)?;
                    cells += (rows.len() * n) as u64;
                    for (k, (&v, &s)) in part.values.iter().zip(&part.starts).enumerate() {
                        curve.values[w.start as usize + k] = v;
                        curve.starts[w.start as usize + k] = s + w.start;
                    }
                }
                let hits = extract_hits(&curve, params)
                    .into_iter()
                    .map(|hit| KeyframeHit { doc, hit })
                    .collect();
                Ok((hits, cells))
            },
        )
        .collect::<Result<_, Cancelled>>()?;
    let mut stats = CandidateStats {
        cells_total: searcher
            .documents()
            .values()
            .map(|d| d.n_frames_30 as u64 * n as u64)
            .sum(),
        cells_computed: 0,
        windows: windows.len(),
    };
    let mut hits = Vec::new();
    for (h, c) in per_doc {
        hits.extend(h);
        stats.cells_computed += c;
    }
    hits.sort_by(|a, b| {
        a.hit
            .cost
            .total_cmp(&b.hit.cost)
            .then(a.doc.cmp(&b.doc))
            .then(a.hit.start_frame.cmp(&b.hit.start_frame))
            .then(a.hit.end_frame.cmp(&b.hit.end_frame))
    });
    hits.truncate(params.max_hits);
    Ok((hits, stats))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::SubIndex;
    use crate::index::MotionIndex;

    fn layout() -> Vec<BitProjection> {
        [SubIndex::Upper, SubIndex::Lower, SubIndex::Mix]
            .map(BitProjection::sub_index)
            .to_vec()
    }

    /// A template on F15–F26 (the lower sub-index) whose columns are the rows.
    fn template_of(rows: &[u64]) -> MotionTemplate {
        let ids: Vec<u8> = (15..=26).collect();
        let cols = rows
            .iter()
            .map(|r| ids.iter().map(|&id| ((r >> (id - 1)) & 1) as f64).collect())
            .collect();
        MotionTemplate::new("t", ids, 30.0, cols, vec![1.0; rows.len()]).unwrap()
    }

    #[test]
    fn a_constant_template_has_spread_keyframes_in_its_sub_index() {
        let row = 1u64 << 14 | 1 << 16; // F15, F17 on; F16, F18–F26 off
        let t = template_of(&vec![row; 40]);
        let k = choose_keyframes(&t, &layout(), &KeyframeParams::default());
        assert!(!k.keyframes.is_empty() && k.keyframes.len() <= 8);
        assert_eq!(k.len, 40);
        let lower = layout()[1];
        for w in k.keyframes.windows(2) {
            assert!(w[1].column - w[0].column > 5, "{:?}", k.keyframes);
        }
        for kf in &k.keyframes {
            assert_eq!(kf.sub_index, 1, "only the lower sub-index has features");
            assert_eq!(lower.unpack(kf.care), 0xfff << 14);
            assert_eq!(lower.unpack(kf.value), row);
            // smoothing and the taper keep the border columns out
            assert!(kf.column > 0 && kf.column < 39);
        }
    }

    #[test]
    fn a_gray_template_has_no_keyframes_and_retrieval_falls_back_to_every_frame() {
        let t = MotionTemplate::new(
            "g",
            vec![15, 16],
            30.0,
            vec![vec![0.5, 0.5]; 12],
            vec![1.0; 12],
        )
        .unwrap();
        let k = choose_keyframes(&t, &layout(), &KeyframeParams::default());
        assert!(k.keyframes.is_empty());
        assert!((k.delta - 0.2).abs() < 1e-9, "δ was raised to its limit");
        let mut index = MotionIndex::standard();
        index.add_rows_30hz("a", 30.0, 50, 1, &[0u64; 50]).unwrap();
        let w = candidate_windows(&index.searcher(), &k, &KeyframeParams::default());
        assert_eq!(w.len(), 1);
        assert_eq!((w[0].start, w[0].end), (0, 50));
    }

    #[test]
    fn windows_surround_the_planted_motion_and_skip_the_rest() {
        // the motion: F15, F17, F19 on for 20 frames, then F16, F18, F20
        // (quiet frames differ from both in three features)
        let a = 0b10101u64 << 14;
        let b = 0b101010u64 << 14;
        let motion: Vec<u64> = [vec![a; 20], vec![b; 20]].concat();
        let t = template_of(&motion);
        // a long document of quiet frames with the motion at 500 and at 1200
        let mut doc = vec![0u64; 2000];
        doc[500..540].copy_from_slice(&motion);
        doc[1200..1240].copy_from_slice(&motion);
        let mut index = MotionIndex::standard();
        let d = index.add_rows_30hz("doc", 30.0, 2000, 1, &doc).unwrap();
        index
            .add_rows_30hz("quiet", 30.0, 800, 1, &[0u64; 800])
            .unwrap();
        let searcher = index.searcher();
        let kp = KeyframeParams::default();
        let kfs = choose_keyframes(&t, searcher.layout(), &kp);
        assert!(kfs.keyframes.len() >= 2, "{kfs:?}");
        let windows = candidate_windows(&searcher, &kfs, &kp);
        assert_eq!(windows.len(), 2, "{windows:?}");
        for (w, at) in windows.iter().zip([500u32, 1200]) {
            assert_eq!(w.doc, d);
            assert!(w.start <= at && w.end >= at + 40, "{w:?} around {at}");
            assert!(w.end - w.start < 300, "{w:?} is not selective");
        }
        // the retrieval finds both performances with zero cost (a 2:1
        // compression of the second half also costs 0, so a hit may end
        // before frame 40 of the performance), computing a small fraction
        // of the cells, and the full DP finds the same zero-cost hits
        let m = Matcher::new(&t.quantize(0.1));
        let params = HitParams::with_tau(0.1);
        let (hits, stats) = retrieve_keyframes(&t, &m, &searcher, &params, &kp);
        let zero = |v: Vec<(usize, usize, usize)>| {
            let mut v: Vec<_> = v.into_iter().collect();
            v.sort();
            v
        };
        let found = zero(
            hits.iter()
                .filter(|h| h.hit.cost == 0.0)
                .map(|h| (h.doc as usize, h.hit.start_frame, h.hit.end_frame))
                .collect(),
        );
        assert_eq!(found.len(), 2, "{found:?}");
        assert_eq!((found[0].1, found[1].1), (500, 1200));
        assert!(stats.fraction() < 0.2, "{stats:?}");
        let quiet = [0u64; 800];
        let full = super::super::retrieve(&m, &[&doc, &quiet], &params);
        let full_zero = zero(
            full.iter()
                .filter(|h| h.hit.cost == 0.0)
                .map(|h| (h.doc, h.hit.start_frame, h.hit.end_frame))
                .collect(),
        );
        assert_eq!(found, full_zero);
    }
}
