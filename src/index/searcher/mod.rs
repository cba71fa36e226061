//! The query side: [`Searcher`], the immutable snapshot of a whole
//! [`MotionIndex`](crate::index::MotionIndex) that answers a [`Query`] with
//! ranked [`IndexHit`]s (§6.3–6.7), and [`SubIndexSearcher`], the snapshot of one
//! sub-index with the hit algorithms of algorithms.md §6.3–6.5 on it.
//!
//! The sub-index snapshot holds the inverted lists decoded into one flat
//! array (`postings`, sliced per code, each slice sorted) and the segment
//! table indexed by global segment id (`codes`, `starts`, `lens`, with the
//! sentinel [`GAP`] at the gap ids between documents and at removed
//! documents). Membership in a fuzzy list, m ∈ L(V) ⇔ w_m ∈ V, is therefore
//! an O(1) lookup, which lets every algorithm start from its *smallest* list
//! and test the other positions by lookup instead of materialising large
//! unions. All results are identical to the set formulas; the tests compare
//! them with the linear scans of [`crate::index::scan`].
//!
//! Two more views of the same lists make every query type cheap whatever its
//! selectivity; a [`QueryPlan`] picks one per query (all give identical hits):
//!
//! * **pair lists** for exact queries: for every pair of codes (a, b) that
//!   occur at consecutive ids, the sorted ids k with w_k = a, w_{k+1} = b —
//!   a next-word index as used for phrase queries in text retrieval.
//!   Candidates come from the rarest pair of the query, usually far fewer
//!   than from its rarest code;
//! * **bit columns** (`bitmaps`) for admissible sets too large to
//!   walk: Eq. (1.7)'s shifted intersection evaluated 64 ids per word.
//!
//! # Files
//!
//! * `mod.rs`: [`Searcher`] — parts ordered by selectivity, answered as a
//!   semi-join ([`Searcher::matches`]), ranked ([`Searcher::search_top`]).
//! * `sub_index.rs`: [`SubIndexSearcher`], its segment table and the
//!   lookups every query type shares; `build.rs`: the snapshot built from
//!   an [`InvertedIndex`](crate::index::InvertedIndex) or updated by a change.
//! * `plan.rs`: [`QueryPlan`] and the cost model behind [`QueryPlan::Auto`].
//! * `exact.rs`, `fuzzy.rs`, `mismatch.rs`, `adaptive.rs`: one query type
//!   each, every plan of it.
//! * `window.rs`: fixed-length windows — the window filter of the
//!   semi-join, and windows made into scored hits.

mod adaptive;
mod build;
mod exact;
mod fuzzy;
mod mismatch;
mod plan;
mod sub_index;
mod window;

use std::collections::BTreeMap;

use crate::segment::BitProjection;

use super::combine::{combine_and, keep_best, rank_key};
use super::error::QueryError;
use super::query::{Mode, Query, QueryPart};
use super::rank::dtw_score;
use super::writer::{DocInfo, IndexDelta, MAX_SUB_INDICES};
use super::{DocId, DocSegments};

pub use plan::QueryPlan;
pub use sub_index::{DocSpan, SubIndexHit, SubIndexSearcher, GAP};

/// A document's matched segments in one sub-index.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SegmentRange {
    /// First segment.
    pub first: u32,
    /// Last segment (inclusive).
    pub last: u32,
}

/// A ranked hit: document, frame range at 30 Hz and at the native rate, the
/// matched segments per sub-index, and the score (higher is better).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IndexHit {
    /// The document.
    pub doc: DocId,
    /// First frame, 30 Hz.
    pub start_frame: u32,
    /// Last frame (inclusive), 30 Hz.
    pub end_frame: u32,
    /// First frame at the document's native rate.
    pub native_start_frame: u32,
    /// Last frame (inclusive) at the native rate.
    pub native_end_frame: u32,
    /// Matched segments, indexed by sub-index (`None` where not queried).
    pub segments: [Option<SegmentRange>; MAX_SUB_INDICES],
    /// Score: the product of the parts' segment-length scores
    /// ([`crate::index::rank::length_score`]), or the DTW score when re-ranked.
    pub score: f64,
}

/// A query part's hits on its sub-index before fixed-length hits are made
/// ([`Searcher::part_hits`]).
enum PartHits {
    /// The first segments of the windows (exact, fuzzy, k-mismatch).
    Windows(Vec<u32>),
    /// Adaptive hits.
    Adaptive(Vec<SubIndexHit>),
}

/// A query snapshot of a [`MotionIndex`](crate::index::MotionIndex).
#[derive(Debug, Clone, PartialEq)]
pub struct Searcher {
    pub(in crate::index) layout: Vec<BitProjection>,
    pub(in crate::index) parts: Vec<SubIndexSearcher>,
    pub(in crate::index) docs: BTreeMap<DocId, DocInfo>,
}

impl Searcher {
    /// This snapshot with `delta` applied: equal to [`MotionIndex::searcher`](crate::index::MotionIndex::searcher)
    /// of the changed index, built from this one by
    /// [`SubIndexSearcher::updated`] (the sub-indices in parallel). `None`
    /// when the delta does not apply to it (another layout; the index was
    /// compacted or rebuilt since): build the snapshot anew.
    pub fn updated(&self, delta: &IndexDelta) -> Option<Searcher> {
        use rayon::prelude::*;
        if delta.id_spaces.len() != self.parts.len()
            || delta.added.iter().any(|a| a.2.len() != self.parts.len())
        {
            return None;
        }
        let (parts, docs) = rayon::join(
            || {
                self.parts
                    .par_iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let added: Vec<(DocId, &DocSegments)> =
                            delta.added.iter().map(|a| (a.0, &a.2[i])).collect();
                        p.updated(&delta.removed, &added, delta.id_spaces[i])
                    })
                    .collect::<Option<Vec<_>>>()
            },
            || {
                let mut docs = self.docs.clone();
                for d in &delta.removed {
                    docs.remove(d);
                }
                for (d, info, _) in &delta.added {
                    docs.insert(*d, info.clone());
                }
                docs
            },
        );
        Some(Searcher {
            layout: self.layout.clone(),
            parts: parts?,
            docs,
        })
    }

    /// The sub-index projections.
    pub fn layout(&self) -> &[BitProjection] {
        &self.layout
    }

    /// A sub-index snapshot.
    pub fn part(&self, i: usize) -> Option<&SubIndexSearcher> {
        self.parts.get(i)
    }

    /// The documents.
    pub fn documents(&self) -> &BTreeMap<DocId, DocInfo> {
        &self.docs
    }

    /// The hits of one part on its sub-index (unranked, by document and
    /// first segment for exact/fuzzy/mismatch) under a plan, restricted to `allowed`
    /// ([`SubIndexSearcher::window_filter`]): the first segments of
    /// fixed-length hits; for adaptive hits, whose length is not known in
    /// advance, some segment of the hit.
    fn search_part_within(
        &self,
        part: &QueryPart,
        mode: Mode,
        plan: QueryPlan,
        allowed: Option<&[u64]>,
    ) -> Result<Vec<SubIndexHit>, QueryError> {
        Ok(match self.part_hits(part, mode, plan, allowed)? {
            (s, PartHits::Windows(ids)) => s.window_hits(&part.query, &ids),
            (_, PartHits::Adaptive(hits)) => hits,
        })
    }

    /// [`Self::search_part_within`] before fixed-length hits are made: the
    /// sub-index and the first segments of its windows, or its adaptive hits.
    fn part_hits(
        &self,
        part: &QueryPart,
        mode: Mode,
        plan: QueryPlan,
        allowed: Option<&[u64]>,
    ) -> Result<(&SubIndexSearcher, PartHits), QueryError> {
        let s = self
            .parts
            .get(part.sub_index)
            .ok_or(QueryError::UnknownSubIndex {
                index: part.sub_index,
                n: self.parts.len(),
            })?;
        let q = &part.query;
        let ids = match mode {
            Mode::Exact => {
                let codes = q
                    .as_exact(s.n_bits())
                    .map_err(|position| QueryError::NotExact {
                        sub_index: part.sub_index,
                        position,
                    })?;
                s.exact_ids(&codes, plan, allowed)
            }
            Mode::Fuzzy => s.fuzzy_ids(q.positions(), plan, allowed),
            Mode::Adaptive => {
                return Ok((s, PartHits::Adaptive(s.adaptive_within(q, plan, allowed))))
            }
            Mode::Mismatch { k } => {
                if k >= q.len() {
                    return Err(QueryError::TooManyMismatches {
                        mismatches: k,
                        sub_index: part.sub_index,
                        n_positions: q.len(),
                    });
                }
                s.mismatch_ids(q.positions(), k, plan, allowed)
            }
        };
        Ok((s, PartHits::Windows(ids)))
    }

    /// The unranked hits of a query under a plan: the parts most selective
    /// first (smallest fuzzy list), each on its sub-index; after the first,
    /// a part is answered only where the hits so far lie
    /// ([`SubIndexSearcher::window_filter`]) and
    /// AND-combined with them on frame intervals ([`combine_and`]). The
    /// same hits as combining every part answered in full; sorted by
    /// (document, start, end), scores without re-ranking, no native frames.
    pub fn matches(&self, q: &Query, plan: QueryPlan) -> Result<Vec<IndexHit>, QueryError> {
        q.validate(&self.layout)?;
        let mut order: Vec<(usize, usize)> = q
            .parts
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let s = &self.parts[p.sub_index];
                let min = p
                    .query
                    .positions()
                    .iter()
                    .map(|v| s.fuzzy_list_len(v))
                    .min();
                (min.unwrap_or(0), i)
            })
            .collect();
        order.sort_unstable();
        let mut hits: Option<Vec<IndexHit>> = None;
        for (_, i) in order {
            let part = &q.parts[i];
            let allowed = hits.as_ref().map(|h| {
                let ranges: Vec<(DocId, u32, u32)> = h
                    .iter()
                    .map(|h| (h.doc, h.start_frame, h.end_frame))
                    .collect();
                // adaptive hits: one of their segments overlaps a range
                let width = match q.mode {
                    Mode::Adaptive => 1,
                    _ => part.query.len(),
                };
                self.parts[part.sub_index].window_filter(&ranges, width)
            });
            let seg = self.search_part_within(part, q.mode, plan, allowed.as_deref())?;
            let mine: Vec<IndexHit> = seg.iter().map(|h| self.to_hit(h, part.sub_index)).collect();
            hits = Some(match hits {
                None => mine,
                Some(prev) => combine_and(&prev, &mine),
            });
            if hits.as_ref().is_some_and(Vec::is_empty) {
                break;
            }
        }
        Ok(hits.unwrap_or_default())
    }

    /// Answers a query: every part on its sub-index, AND-combined on frame
    /// intervals ([`combine_and`]), optionally DTW re-ranked, sorted by score
    /// (descending), then document and start frame.
    pub fn search(&self, q: &Query) -> Result<Vec<IndexHit>, QueryError> {
        Ok(self.search_top(q, usize::MAX)?.0)
    }

    /// The `limit` best hits of [`Self::search`] (the same hits in the same
    /// order as its first `limit`) and the number of all hits. Selecting
    /// the best is linear in the number of hits; only they are sorted and
    /// given native frame ranges. A query of one part without re-ranking
    /// ranks that part's segment hits as they come (a third of a [`IndexHit`]'s
    /// bytes) and makes hits of the best only: for a broad mask that is
    /// tens of thousands of hits never built. Its fixed-length windows are
    /// not even made into segment hits: they are scored into (key, id)
    /// pairs and only the best become hits
    /// (`SubIndexSearcher::best_window_hits`).
    pub fn search_top(
        &self,
        q: &Query,
        limit: usize,
    ) -> Result<(Vec<IndexHit>, usize), QueryError> {
        if let ([part], None) = (&q.parts[..], &q.rerank) {
            q.validate(&self.layout)?;
            let by_rank = |mut seg: Vec<SubIndexHit>| {
                keep_best(&mut seg, limit, |h| {
                    rank_key(h.score, h.doc, h.start_frame, h.end_frame)
                });
                seg
            };
            let (seg, total) = match self.part_hits(part, q.mode, QueryPlan::Auto, None)? {
                // only the best windows are made into hits
                (s, PartHits::Windows(ids)) if s.docs_in_id_order() => {
                    (s.best_window_hits(&part.query, &ids, limit), ids.len())
                }
                (s, PartHits::Windows(ids)) => {
                    (by_rank(s.window_hits(&part.query, &ids)), ids.len())
                }
                (_, PartHits::Adaptive(seg)) => {
                    let total = seg.len();
                    (by_rank(seg), total)
                }
            };
            let hits = seg
                .iter()
                .map(|h| self.with_native_range(self.to_hit(h, part.sub_index)))
                .collect();
            return Ok((hits, total));
        }
        let mut hits = self.matches(q, QueryPlan::Auto)?;
        if let Some(r) = &q.rerank {
            use rayon::prelude::*;
            let score = |h: &mut IndexHit| {
                let rows = self.frame_rows(h.doc, h.start_frame, h.end_frame);
                h.score = dtw_score(&r.rows, &rows, r.mask);
            };
            if hits.len() > 32 {
                hits.par_iter_mut().for_each(score);
            } else {
                hits.iter_mut().for_each(score);
            }
        }
        let total = hits.len();
        keep_best(&mut hits, limit, |h| {
            rank_key(h.score, h.doc, h.start_frame, h.end_frame)
        });
        let hits = hits
            .into_iter()
            .map(|h| self.with_native_range(h))
            .collect();
        Ok((hits, total))
    }

    /// `h` with its frame range at the document's native rate.
    fn with_native_range(&self, mut h: IndexHit) -> IndexHit {
        let (s, e) = self.docs[&h.doc].native_range(h.start_frame, h.end_frame);
        h.native_start_frame = s;
        h.native_end_frame = e;
        h
    }

    fn to_hit(&self, h: &SubIndexHit, sub: usize) -> IndexHit {
        let mut segments = [None; MAX_SUB_INDICES];
        segments[sub] = Some(SegmentRange {
            first: h.first_segment,
            last: h.last_segment,
        });
        IndexHit {
            doc: h.doc,
            start_frame: h.start_frame,
            end_frame: h.end_frame,
            native_start_frame: 0,
            native_end_frame: 0,
            segments,
            score: h.score,
        }
    }

    /// A document's 30 Hz feature rows `from..=to`, rebuilt from the
    /// segments of every sub-index (bits outside the sub-indices are 0).
    pub fn frame_rows(&self, doc: DocId, from: u32, to: u32) -> Vec<u64> {
        let Some(info) = self.docs.get(&doc) else {
            return Vec::new();
        };
        let to = to.min(info.n_frames_30.saturating_sub(1));
        if from > to {
            return Vec::new();
        }
        let mut rows = vec![0u64; (to - from + 1) as usize];
        let mut codes = Vec::with_capacity(rows.len());
        for (p, s) in self.layout.iter().zip(&self.parts) {
            codes.clear();
            s.frame_codes(doc, from, to, &mut codes);
            for (r, &c) in rows.iter_mut().zip(&codes) {
                *r |= p.unpack(c);
            }
        }
        rows
    }
}
