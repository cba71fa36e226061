//! Combining and ranking hits: the AND of two hit sets on frame intervals
//! (algorithms.md §6.6), the rank key of [`Searcher::search`](super::Searcher::search)
//! and the selection of the best.

use super::{DocId, IndexHit};

/// The ranking order of [`Searcher::search`]: score descending, then
/// document, start and end frame. Scores are ≥ 0, so their bits order like
/// the values, and integer keys compare much faster than a chain of float
/// comparisons. The key is unique per hit of one query, so the order is
/// total and deterministic.
pub(super) fn rank_key(score: f64, doc: DocId, start: u32, end: u32) -> (u64, DocId, u32, u32) {
    (u64::MAX - score.max(0.0).to_bits(), doc, start, end)
}

/// Keeps the `limit` smallest of `v` by `key`, sorted: a linear selection,
/// then a sort of only those.
pub(super) fn keep_best<T, K: Ord>(v: &mut Vec<T>, limit: usize, key: impl Fn(&T) -> K + Copy) {
    if limit < v.len() {
        v.select_nth_unstable_by_key(limit, key);
        v.truncate(limit);
    }
    v.sort_unstable_by_key(key);
}

/// AND of two hit sets on frame intervals (algorithms.md §6.6): for every
/// pair of hits in the same document whose 30 Hz frame ranges overlap, the
/// intersection of the ranges, with the product of the scores and the
/// segment ranges of both. Identical intervals are reported once: the best
/// score, and among equal scores the pair first by its positions in `a`,
/// then `b`. Output sorted by (document, start, end).
pub fn combine_and(a: &[IndexHit], b: &[IndexHit]) -> Vec<IndexHit> {
    let key = |h: &IndexHit| (h.doc, h.start_frame, h.end_frame);
    let by_key = |v: &[IndexHit]| -> Vec<usize> {
        let mut order: Vec<usize> = (0..v.len()).collect();
        if !v.is_sorted_by_key(key) {
            order.sort_unstable_by_key(|&i| key(&v[i]));
        }
        order
    };
    let (oa, ob) = (by_key(a), by_key(b));
    // reach[j]: the largest end frame of b's hits up to j in j's document.
    // a's hits come by (document, start), so the first b of x's document
    // and the first b whose reach gets to x's start only move forward: two
    // cursors, and the overlap join is linear in |a| + |b| + the pairs (and
    // the b in between that end before x starts), not |a| × |b|
    let mut reach = Vec::with_capacity(ob.len());
    for (j, &i) in ob.iter().enumerate() {
        let y = &b[i];
        let r = match reach.last() {
            Some(&r) if b[ob[j - 1]].doc == y.doc => y.end_frame.max(r),
            _ => y.end_frame,
        };
        reach.push(r);
    }
    // the overlapping pairs as (document, start, end, score, a, b), the
    // score's bits inverted (scores are ≥ 0: their bits order like the
    // values), so that sorting puts every interval's best pair first; ties
    // go to the first pair in (a, b). Sorting these small keys, not the
    // hits, keeps the AND cheap when there are thousands of pairs.
    let mut pairs: Vec<(DocId, u32, u32, u64, u32, u32)> = Vec::with_capacity(a.len().max(b.len()));
    let (mut doc_start, mut first) = (0, 0);
    for (n, &ia) in oa.iter().enumerate() {
        let x = &a[ia];
        if n == 0 || a[oa[n - 1]].doc != x.doc {
            while doc_start < ob.len() && b[ob[doc_start]].doc < x.doc {
                doc_start += 1;
            }
            first = doc_start;
        }
        while first < ob.len() && b[ob[first]].doc == x.doc && reach[first] < x.start_frame {
            first += 1;
        }
        for &ib in &ob[first..] {
            let y = &b[ib];
            if y.doc != x.doc || y.start_frame > x.end_frame {
                break;
            }
            if y.end_frame < x.start_frame {
                continue;
            }
            pairs.push((
                x.doc,
                x.start_frame.max(y.start_frame),
                x.end_frame.min(y.end_frame),
                u64::MAX - (x.score * y.score).max(0.0).to_bits(),
                ia as u32,
                ib as u32,
            ));
        }
    }
    // the keys are unique ((a, b) ends them), so the unstable sort gives
    // one order; it finds an already sorted input in one pass
    pairs.sort_unstable();
    pairs.dedup_by_key(|p| (p.0, p.1, p.2));
    pairs
        .iter()
        .map(|&(doc, start_frame, end_frame, _, ia, ib)| {
            let (x, y) = (&a[ia as usize], &b[ib as usize]);
            let mut segments = x.segments;
            for (s, o) in segments.iter_mut().zip(y.segments) {
                if s.is_none() {
                    *s = o;
                }
            }
            IndexHit {
                doc,
                start_frame,
                end_frame,
                native_start_frame: 0,
                native_end_frame: 0,
                segments,
                score: x.score * y.score,
            }
        })
        .collect()
}
