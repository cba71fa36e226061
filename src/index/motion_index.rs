//! [`MotionIndex`]: the documents and one [`InvertedIndex`] per sub-index
//! (standard layout: upper F1–F14, lower F15–F26, mix F27–F39, §6.1), and
//! [`Searcher`], its immutable query snapshot that answers a [`Query`] with
//! ranked [`Hit`]s (§6.3–6.7).

use std::collections::BTreeMap;

use crate::features::{FeatureMatrix, SubIndex};
use crate::segment::BitProjection;

use super::error::{IndexError, QueryError};
use super::lists::{DocSegments, InvertedIndex};
use super::query::{Mode, Query, QueryPart};
use super::rank::dtw_score;
use super::searcher::{Plan, SegmentHit, SubIndexSearcher};
use super::DocId;

/// Most sub-indices an index may have.
pub const MAX_SUB_INDICES: usize = 4;

/// What the index knows about a document.
#[derive(Debug, Clone, PartialEq)]
pub struct DocInfo {
    /// Display name (the file path for the CLI).
    pub name: String,
    /// Native frame rate.
    pub fps: f64,
    /// Native number of frames.
    pub n_frames: u32,
    /// Decimation step to 30 Hz: 30 Hz frame t is native frame t · step.
    pub step: u32,
    /// Number of 30 Hz frames.
    pub n_frames_30: u32,
}

impl DocInfo {
    /// The native frame range of the 30 Hz frames `start..=end`:
    /// [start · step, min((end + 1) · step − 1, n_frames − 1)].
    pub fn native_range(&self, start: u32, end: u32) -> (u32, u32) {
        let s = start.saturating_mul(self.step);
        let e = (end.saturating_add(1))
            .saturating_mul(self.step)
            .saturating_sub(1)
            .min(self.n_frames.saturating_sub(1));
        (s.min(e), e)
    }
}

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
pub struct Hit {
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
    /// ([`super::rank::length_score`]), or the DTW score when re-ranked.
    pub score: f64,
}

/// Documents and their sub-indices; the writer side (add, remove, compact,
/// serialise). Queries run on a [`Searcher`].
#[derive(Debug, Clone, PartialEq)]
pub struct MotionIndex {
    pub(crate) parts: Vec<InvertedIndex>,
    pub(crate) docs: BTreeMap<DocId, DocInfo>,
    pub(crate) next_doc: DocId,
}

impl MotionIndex {
    /// An empty index with the three standard sub-indices (upper, lower, mix).
    pub fn standard() -> MotionIndex {
        MotionIndex::with_layout(&SubIndex::ALL.map(SubIndex::standard_mask))
            .expect("the standard masks are a valid layout")
    }

    /// An empty index with one sub-index per mask (disjoint, 1–31 bits each,
    /// at most [`MAX_SUB_INDICES`]).
    pub fn with_layout(masks: &[u64]) -> Result<MotionIndex, IndexError> {
        if masks.is_empty() || masks.len() > MAX_SUB_INDICES {
            return Err(IndexError::Layout(format!(
                "{} sub-indices, expected 1..={MAX_SUB_INDICES}",
                masks.len()
            )));
        }
        let mut seen = 0u64;
        let mut parts = Vec::with_capacity(masks.len());
        for &m in masks {
            let p = BitProjection::new(m)
                .ok_or_else(|| IndexError::Layout(format!("mask {m:#x} must have 1 to 31 bits")))?;
            if seen & m != 0 {
                return Err(IndexError::Layout(format!(
                    "mask {m:#x} overlaps another sub-index"
                )));
            }
            seen |= m;
            parts.push(InvertedIndex::new(p));
        }
        Ok(MotionIndex {
            parts,
            docs: BTreeMap::new(),
            next_doc: 0,
        })
    }

    /// The sub-indices' projections, in order.
    pub fn layout(&self) -> Vec<BitProjection> {
        self.parts.iter().map(|p| *p.projection()).collect()
    }

    /// Adds a motion from its native-rate feature matrix (decimated to 30 Hz
    /// here, §5.2) and returns its id.
    pub fn add_motion(
        &mut self,
        name: &str,
        features: &FeatureMatrix,
    ) -> Result<DocId, IndexError> {
        let d = features.decimate_to(30.0);
        let step = (features.fps() / d.fps()).round().max(1.0) as u32;
        let n_frames = u32::try_from(features.n_frames())
            .map_err(|_| IndexError::Layout(format!("{name}: too many frames")))?;
        self.add_rows_30hz(name, features.fps(), n_frames, step, d.rows())
    }

    /// Adds a motion from 30 Hz rows, with its native rate, frame count and
    /// decimation step.
    pub fn add_rows_30hz(
        &mut self,
        name: &str,
        fps: f64,
        n_frames: u32,
        step: u32,
        rows_30hz: &[u64],
    ) -> Result<DocId, IndexError> {
        let doc = self.next_doc;
        let n30 = u32::try_from(rows_30hz.len())
            .map_err(|_| IndexError::Layout(format!("{name}: too many frames")))?;
        self.add_document(
            doc,
            DocInfo {
                name: name.to_string(),
                fps,
                n_frames,
                step: step.max(1),
                n_frames_30: n30,
            },
            |part, _| part.add_rows(doc, rows_30hz),
        )?;
        Ok(doc)
    }

    /// Adds document `doc` to every sub-index with `add(part, i)`; a
    /// failure takes it out of the parts it was added to.
    pub(crate) fn add_document(
        &mut self,
        doc: DocId,
        info: DocInfo,
        mut add: impl FnMut(&mut InvertedIndex, usize) -> Result<(), IndexError>,
    ) -> Result<(), IndexError> {
        for i in 0..self.parts.len() {
            if let Err(e) = add(&mut self.parts[i], i) {
                for p in &mut self.parts[..i] {
                    p.remove_document(doc);
                }
                return Err(e);
            }
        }
        self.docs.insert(doc, info);
        self.next_doc = self.next_doc.max(doc + 1);
        Ok(())
    }

    /// Removes a document from every sub-index; whether it was there.
    pub fn remove(&mut self, doc: DocId) -> bool {
        for p in &mut self.parts {
            p.remove_document(doc);
        }
        self.docs.remove(&doc).is_some()
    }

    /// Renumbers segment ids densely in every sub-index (document ids stay).
    pub fn compact(&mut self) {
        for p in &mut self.parts {
            p.compact();
        }
    }

    /// The documents.
    pub fn documents(&self) -> &BTreeMap<DocId, DocInfo> {
        &self.docs
    }

    /// The sub-indices.
    pub fn parts(&self) -> &[InvertedIndex] {
        &self.parts
    }

    /// What changed since `searcher` was built from this index (an earlier
    /// state of it): the documents it has that this index no longer has (or
    /// has with other information), and the documents this index has that
    /// it does not, with their segment tables. Linear in the number of
    /// documents, plus the added documents' segments; `None` when the
    /// layouts differ.
    pub fn delta_since(&self, searcher: &Searcher) -> Option<IndexDelta> {
        if searcher.layout != self.layout() {
            return None;
        }
        let mut removed = Vec::new();
        let mut added = Vec::new();
        let (mut old, mut new) = (searcher.docs.iter().peekable(), self.docs.iter().peekable());
        loop {
            match (old.peek(), new.peek()) {
                (None, None) => break,
                (Some((d, _)), None) => {
                    removed.push(**d);
                    old.next();
                }
                (None, Some(_)) => added.push(new.next().expect("peeked")),
                (Some((a, ia)), Some((b, ib))) => {
                    if a < b {
                        removed.push(**a);
                        old.next();
                    } else if b < a {
                        added.push(new.next().expect("peeked"));
                    } else {
                        if ia != ib {
                            removed.push(**a);
                            added.push((*b, *ib));
                        }
                        old.next();
                        new.next();
                    }
                }
            }
        }
        let added = added
            .into_iter()
            .map(|(&d, info)| {
                let segs = self
                    .parts
                    .iter()
                    .map(|p| p.document(d).cloned())
                    .collect::<Option<Vec<_>>>()?;
                Some((d, info.clone(), segs))
            })
            .collect::<Option<Vec<_>>>()?;
        Some(IndexDelta {
            removed,
            added,
            id_spaces: self.parts.iter().map(|p| p.id_space()).collect(),
        })
    }

    /// An immutable snapshot for queries. The sub-indices' searchers and
    /// the document table are built in parallel (rayon; each is built the
    /// same way whatever the thread, and collected in sub-index order).
    pub fn searcher(&self) -> Searcher {
        use rayon::prelude::*;
        let (parts, docs) = rayon::join(
            || self.parts.par_iter().map(SubIndexSearcher::new).collect(),
            || self.docs.clone(),
        );
        Searcher {
            layout: self.layout(),
            parts,
            docs,
        }
    }
}

/// A query part's hits on its sub-index before fixed-length hits are made
/// ([`Searcher::part_hits`]).
enum PartHits {
    /// The first segments of the windows (exact, fuzzy, k-mismatch).
    Windows(Vec<u32>),
    /// Adaptive hits.
    Adaptive(Vec<SegmentHit>),
}

/// What changed in a [`MotionIndex`] since a [`Searcher`] was built from
/// it ([`MotionIndex::delta_since`]): the documents taken out, and the
/// documents put in with their segment tables. It owns what it needs, so a
/// writer can take it under its lock and [`Searcher::updated`] can run
/// after the lock is released.
#[derive(Debug, Clone, PartialEq)]
pub struct IndexDelta {
    removed: Vec<DocId>,
    added: Vec<(DocId, DocInfo, Vec<DocSegments>)>,
    id_spaces: Vec<u32>,
}

impl IndexDelta {
    /// Documents taken out.
    pub fn n_removed(&self) -> usize {
        self.removed.len()
    }

    /// Documents put in.
    pub fn n_added(&self) -> usize {
        self.added.len()
    }
}

/// A query snapshot of a [`MotionIndex`].
#[derive(Debug, Clone, PartialEq)]
pub struct Searcher {
    layout: Vec<BitProjection>,
    parts: Vec<SubIndexSearcher>,
    docs: BTreeMap<DocId, DocInfo>,
}

impl Searcher {
    /// This snapshot with `delta` applied: equal to [`MotionIndex::searcher`]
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
    /// first segment for exact/fuzzy/mismatch).
    pub fn search_part(&self, part: &QueryPart, mode: Mode) -> Result<Vec<SegmentHit>, QueryError> {
        self.search_part_within(part, mode, Plan::Auto, None)
    }

    /// [`Self::search_part`] under a plan, restricted to `allowed`
    /// ([`SubIndexSearcher::window_filter`]): the first segments of
    /// fixed-length hits; for adaptive hits, whose length is not known in
    /// advance, some segment of the hit.
    fn search_part_within(
        &self,
        part: &QueryPart,
        mode: Mode,
        plan: Plan,
        allowed: Option<&[u64]>,
    ) -> Result<Vec<SegmentHit>, QueryError> {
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
        plan: Plan,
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
    pub fn matches(&self, q: &Query, plan: Plan) -> Result<Vec<Hit>, QueryError> {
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
        let mut hits: Option<Vec<Hit>> = None;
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
            let mine: Vec<Hit> = seg.iter().map(|h| self.to_hit(h, part.sub_index)).collect();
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
    pub fn search(&self, q: &Query) -> Result<Vec<Hit>, QueryError> {
        Ok(self.search_top(q, usize::MAX)?.0)
    }

    /// The `limit` best hits of [`Self::search`] (the same hits in the same
    /// order as its first `limit`) and the number of all hits. Selecting
    /// the best is linear in the number of hits; only they are sorted and
    /// given native frame ranges. A query of one part without re-ranking
    /// ranks that part's segment hits as they come (a third of a [`Hit`]'s
    /// bytes) and makes hits of the best only: for a broad mask that is
    /// tens of thousands of hits never built. Its fixed-length windows are
    /// not even made into segment hits: they are scored into (key, id)
    /// pairs and only the best become hits
    /// ([`SubIndexSearcher::best_window_hits`]).
    pub fn search_top(&self, q: &Query, limit: usize) -> Result<(Vec<Hit>, usize), QueryError> {
        if let ([part], None) = (&q.parts[..], &q.rerank) {
            q.validate(&self.layout)?;
            let by_rank = |mut seg: Vec<SegmentHit>| {
                keep_best(&mut seg, limit, |h| {
                    rank_key(h.score, h.doc, h.start_frame, h.end_frame)
                });
                seg
            };
            let (seg, total) = match self.part_hits(part, q.mode, Plan::Auto, None)? {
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
        let mut hits = self.matches(q, Plan::Auto)?;
        if let Some(r) = &q.rerank {
            use rayon::prelude::*;
            let score = |h: &mut Hit| {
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
    fn with_native_range(&self, mut h: Hit) -> Hit {
        let (s, e) = self.docs[&h.doc].native_range(h.start_frame, h.end_frame);
        h.native_start_frame = s;
        h.native_end_frame = e;
        h
    }

    fn to_hit(&self, h: &SegmentHit, sub: usize) -> Hit {
        let mut segments = [None; MAX_SUB_INDICES];
        segments[sub] = Some(SegmentRange {
            first: h.first_segment,
            last: h.last_segment,
        });
        Hit {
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

/// The ranking order of [`Searcher::search`]: score descending, then
/// document, start and end frame. Scores are ≥ 0, so their bits order like
/// the values, and integer keys compare much faster than a chain of float
/// comparisons. The key is unique per hit of one query, so the order is
/// total and deterministic.
fn rank_key(score: f64, doc: DocId, start: u32, end: u32) -> (u64, DocId, u32, u32) {
    (u64::MAX - score.max(0.0).to_bits(), doc, start, end)
}

/// Keeps the `limit` smallest of `v` by `key`, sorted: a linear selection,
/// then a sort of only those.
fn keep_best<T, K: Ord>(v: &mut Vec<T>, limit: usize, key: impl Fn(&T) -> K + Copy) {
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
pub fn combine_and(a: &[Hit], b: &[Hit]) -> Vec<Hit> {
    let key = |h: &Hit| (h.doc, h.start_frame, h.end_frame);
    let by_key = |v: &[Hit]| -> Vec<usize> {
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
            Hit {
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
