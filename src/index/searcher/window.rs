//! Fixed-length windows (exact, fuzzy, k-mismatch hits): the window filter
//! of the semi-join over sub-indices, and windows made into scored hits.

use super::exact::gallop;
use super::{DocSpan, SubIndexHit, SubIndexSearcher};
use crate::index::bitmaps;
use crate::index::query::FuzzyQuery;
use crate::index::rank::{length_score, LengthScorer};
use crate::index::DocId;

impl SubIndexSearcher {
    /// The ids k where a window of `n_pos` consecutive segments k … k +
    /// n_pos − 1 overlaps one of the 30 Hz frame ranges `(document, first,
    /// last)`, as a bitmap over the ids: the `allowed` filter of
    /// [`Self::fuzzy_ids`] that answers a query part only where the parts
    /// before it have hits (the AND on frame intervals of §6.6 evaluated
    /// as a semi-join; windows outside the ranges could not survive it).
    pub fn window_filter(&self, ranges: &[(DocId, u32, u32)], n_pos: usize) -> Vec<u64> {
        let mut out = vec![0u64; self.columns.n_words()];
        let back = n_pos.saturating_sub(1);
        // the current document (its span's base and segment starts) and the
        // segment found for the previous range's first frame: ranges
        // usually come sorted by (document, first), so each search gallops
        // on from there
        let mut doc_at: Option<DocId> = None;
        let mut segments: Option<(usize, &[u32])> = None;
        let mut prev: Option<(u32, usize)> = None;
        let mut mark = |doc: DocId, first: u32, last: u32| {
            if doc_at != Some(doc) {
                segments = self.span(doc).filter(|s| s.n_segments > 0).map(|s| {
                    let (b, n) = (s.base as usize, s.n_segments as usize);
                    (b, &self.starts[b..b + n])
                });
                doc_at = Some(doc);
                prev = None;
            }
            let Some((b, starts)) = segments else {
                return;
            };
            // the segment holding a frame: the last one starting at or before it
            let holding = |from: usize, f: u32| match f.checked_add(1) {
                Some(f1) => gallop(starts, from, f1).saturating_sub(1),
                None => starts.len() - 1,
            };
            let from = match prev {
                Some((f, lo)) if f <= first => lo,
                _ => 0,
            };
            let lo = holding(from, first);
            prev = Some((first, lo));
            let hi = holding(lo, last).max(lo);
            bitmaps::set_range(&mut out, b + lo.saturating_sub(back), b + hi);
        };
        // overlapping or touching ranges of one document are marked as
        // their union: the segments meeting a union of frame ranges are
        // the union of the segments meeting each (hits overlap heavily)
        let mut run: Option<(DocId, u32, u32)> = None;
        for &(doc, first, last) in ranges {
            match &mut run {
                Some((d, f, l))
                    if *d == doc
                        && first <= l.saturating_add(1)
                        && last.saturating_add(1) >= *f =>
                {
                    *f = (*f).min(first);
                    *l = (*l).max(last);
                }
                _ => {
                    if let Some((d, f, l)) = run {
                        mark(d, f, l);
                    }
                    run = Some((doc, first, last));
                }
            }
        }
        if let Some((d, f, l)) = run {
            mark(d, f, l);
        }
        out
    }

    pub(super) fn hit(&self, first: u32, last: u32, score: f64) -> SubIndexHit {
        self.hit_in(self.doc_of(first), first, last, score)
    }

    fn hit_in(&self, span: &DocSpan, first: u32, last: u32, score: f64) -> SubIndexHit {
        debug_assert!(first >= span.base && last < span.base + span.n_segments);
        SubIndexHit {
            doc: span.doc,
            first_segment: first - span.base,
            last_segment: last - span.base,
            start_frame: self.starts[first as usize],
            end_frame: self.starts[last as usize] + self.lens[last as usize] - 1,
            score,
        }
    }

    /// The hit of a fixed-length window of `q` (exact, fuzzy, k-mismatch):
    /// global segments `first ..= last`, scored by segment-length agreement.
    pub fn window_hit(&self, q: &FuzzyQuery, first: u32, last: u32) -> SubIndexHit {
        self.hit(first, last, self.sync_score(q, first))
    }

    /// [`Self::window_hit`] of every id in `firsts` (windows of `q.len()`
    /// segments), in order: the documents found by one walk over the spans
    /// when the ids ascend (as every hit set does), the query's log
    /// durations taken once.
    pub fn window_hits(&self, q: &FuzzyQuery, firsts: &[u32]) -> Vec<SubIndexHit> {
        self.scored_windows(firsts, q.len(), q.durations())
    }

    /// The hits of the windows of `n` segments starting at `firsts`, in
    /// order, scored against `d` (the query frames per position, or none:
    /// score 1); the body of [`Self::window_hits`] and of exact hits.
    pub(super) fn scored_windows(&self, firsts: &[u32], n: usize, d: &[u32]) -> Vec<SubIndexHit> {
        let scorer = LengthScorer::new(d);
        let last = n.saturating_sub(1) as u32;
        let mut i = 0;
        firsts
            .iter()
            .map(|&k| {
                if self.spans[i].base > k {
                    i = self.spans.partition_point(|s| s.base <= k) - 1;
                }
                while i + 1 < self.spans.len() && self.spans[i + 1].base <= k {
                    i += 1;
                }
                let f = k as usize;
                let score = scorer.score(self.lens[f..f + d.len()].iter().copied());
                self.hit_in(&self.spans[i], k, k + last, score)
            })
            .collect()
    }

    /// The best `limit` of [`Self::window_hits`]`(q, firsts)`, best first:
    /// by score (descending), then segment id — which is the order by
    /// (document, start frame) when documents lie in id order
    /// ([`Self::docs_in_id_order`]; the caller checks). Only those `limit`
    /// windows are made into hits: the others are scored into 12-byte keys
    /// and selected in linear time, so a broad query's answer costs little
    /// more than its hit set.
    pub(crate) fn best_window_hits(
        &self,
        q: &FuzzyQuery,
        firsts: &[u32],
        limit: usize,
    ) -> Vec<SubIndexHit> {
        let (d, last) = (q.durations(), q.len().saturating_sub(1) as u32);
        // the rank key of a score in (0, 1]: smaller is better
        let key = |score: f64| u64::MAX - score.max(0.0).to_bits();
        let mut keyed: Vec<(u64, u32)> = if d.is_empty() && firsts.is_sorted() {
            // every score is 1: the first ids are the best
            firsts.iter().take(limit).map(|&k| (key(1.0), k)).collect()
        } else {
            let scorer = LengthScorer::new(d);
            firsts
                .iter()
                .map(|&k| {
                    let f = k as usize;
                    (
                        key(scorer.score(self.lens[f..f + d.len()].iter().copied())),
                        k,
                    )
                })
                .collect()
        };
        if limit < keyed.len() {
            keyed.select_nth_unstable(limit);
            keyed.truncate(limit);
        }
        keyed.sort_unstable();
        keyed
            .iter()
            .map(|&(kk, k)| self.hit(k, k + last, f64::from_bits(u64::MAX - kk)))
            .collect()
    }

    fn sync_score(&self, q: &FuzzyQuery, first: u32) -> f64 {
        let d = q.durations();
        if d.is_empty() {
            return 1.0;
        }
        let f = first as usize;
        length_score(d, self.lens[f..f + d.len()].iter().copied())
    }
}
