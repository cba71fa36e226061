//! [`SubIndexSearcher`]: an immutable snapshot of one sub-index laid out for
//! queries, and the hit algorithms of algorithms.md §6.3–6.5 on it.
//!
//! The snapshot holds the inverted lists decoded into one flat array
//! (`postings`, sliced per code, each slice sorted) and the segment table
//! indexed by global segment id (`codes`, `starts`, `lens`, with the
//! sentinel [`GAP`] at the gap ids between documents and at removed
//! documents). Membership in a fuzzy list, m ∈ L(V) ⇔ w_m ∈ V, is therefore
//! an O(1) lookup, which lets every algorithm start from its *smallest* list
//! and test the other positions by lookup instead of materialising large
//! unions. All results are identical to the set formulas; the tests compare
//! them with the linear scans of [`super::scan`].
//!
//! Two more views of the same lists make every query type cheap whatever its
//! selectivity; a [`Plan`] picks one per query (all give identical hits):
//!
//! * **pair lists** for exact queries: for every pair of codes (a, b) that
//!   occur at consecutive ids, the sorted ids k with w_k = a, w_{k+1} = b —
//!   a next-word index as used for phrase queries in text retrieval.
//!   Candidates come from the rarest pair of the query, usually far fewer
//!   than from its rarest code;
//! * **bit columns** ([`super::bitmaps`]) for admissible sets too large to
//!   walk: Eq. (1.7)'s shifted intersection evaluated 64 ids per word.

use super::bitmaps::{self, BitColumns};
use super::query::{low_bits, CodeSet, FuzzyQuery};
use super::rank::{length_score, LengthScorer};
use super::{DocId, Mode};

/// The code stored at ids that belong to no segment (the gaps between
/// documents, removed documents). Never a valid code: codes have ≤ 31 bits.
pub const GAP: u32 = u32::MAX;

/// A hit on one sub-index: a document, the range of its segments that the
/// query positions matched, their frames at 30 Hz, and the score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentHit {
    /// The document.
    pub doc: DocId,
    /// First matched segment (index within the document).
    pub first_segment: u32,
    /// Last matched segment (inclusive).
    pub last_segment: u32,
    /// First frame (30 Hz) of the first segment.
    pub start_frame: u32,
    /// Last frame (30 Hz, inclusive) of the last segment.
    pub end_frame: u32,
    /// Segment-length agreement in (0, 1], 1 when the query has no durations
    /// ([`super::rank::length_score`]).
    pub score: f64,
}

/// Where one document's segments sit in the global id space.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DocSpan {
    /// The document.
    pub doc: DocId,
    /// Its first global segment id.
    pub base: u32,
    /// Its number of segments.
    pub n_segments: u32,
}

/// How a query is evaluated (module docs). Every plan gives the same hits;
/// they differ in cost only, and the tests run each one against the scans.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Plan {
    /// The cheapest plan by the cost model of [`SubIndexSearcher::plan`].
    #[default]
    Auto,
    /// The inverted lists L(v): candidates from the smallest (fuzzy) list,
    /// the other positions tested by lookup (exact: shifted intersection).
    Lists,
    /// Exact queries: candidates from the rarest consecutive code pair
    /// (other query types: as [`Plan::Lists`]).
    Pairs,
    /// Bit columns: word-parallel shifted intersection (exact, fuzzy,
    /// k-mismatch); adaptive queries take the run starts of their pivot
    /// position from them.
    Bitmaps,
}

/// An immutable, query-ready snapshot of one [`InvertedIndex`](super::InvertedIndex).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SubIndexSearcher {
    n_bits: u32,
    codes: Vec<u32>,
    starts: Vec<u32>,
    lens: Vec<u32>,
    list_codes: Vec<u32>,
    list_offsets: Vec<u32>,
    list_lens: Vec<u32>,
    postings: Vec<u32>,
    pair_keys: Vec<u64>,
    pair_offsets: Vec<u32>,
    pair_postings: Vec<u32>,
    columns: BitColumns,
    spans: Vec<DocSpan>,
    /// Indices into `spans`, by document id.
    by_doc: Vec<u32>,
    /// Whether `by_doc` is the identity ([`Self::docs_in_id_order`]).
    docs_in_id_order: bool,
}

/// The key of a code pair (a, b) in the pair lists.
#[inline]
fn pair_key(a: u32, b: u32) -> u64 {
    (a as u64) << 32 | b as u64
}

/// The indices of `spans` ordered by document id.
fn by_doc_order(spans: &[DocSpan]) -> Vec<u32> {
    let mut by_doc: Vec<u32> = (0..spans.len() as u32).collect();
    by_doc.sort_unstable_by_key(|&i| spans[i as usize].doc);
    by_doc
}

/// Whether the permutation `by_doc` is the identity.
fn in_id_order(by_doc: &[u32]) -> bool {
    by_doc.iter().enumerate().all(|(i, &j)| i as u32 == j)
}

/// Sorted lists given as (keys, offsets, postings) — list i is
/// `postings[offsets[i]..offsets[i + 1]]` — merged with `added` (sorted
/// (key, id) pairs whose ids are larger than every id of the lists): each
/// list keeps its ids that pass `keep` (all without it) followed by its
/// added ids; lists left empty are dropped.
fn merge_lists<K: Ord + Copy>(
    (keys, offsets, postings): (&[K], &[u32], &[u32]),
    added: &[(K, u32)],
    keep: Option<&dyn Fn(u32) -> bool>,
) -> (Vec<K>, Vec<u32>, Vec<u32>) {
    let mut out_keys = Vec::with_capacity(keys.len());
    let mut out_offsets = Vec::with_capacity(offsets.len() + 1);
    let mut out = Vec::with_capacity(postings.len() + added.len());
    out_offsets.push(0u32);
    let (mut i, mut j) = (0usize, 0usize);
    loop {
        let key = match (keys.get(i), added.get(j)) {
            (Some(&a), Some(&(b, _))) => a.min(b),
            (Some(&a), None) => a,
            (None, Some(&(b, _))) => b,
            (None, None) => break,
        };
        let at = out.len();
        if keys.get(i) == Some(&key) {
            let list = &postings[offsets[i] as usize..offsets[i + 1] as usize];
            match keep {
                Some(keep) => out.extend(list.iter().copied().filter(|&id| keep(id))),
                None => out.extend_from_slice(list),
            }
            i += 1;
        }
        while j < added.len() && added[j].0 == key {
            out.push(added[j].1);
            j += 1;
        }
        if out.len() > at {
            out_keys.push(key);
            out_offsets.push(out.len() as u32);
        }
    }
    (out_keys, out_offsets, out)
}

/// Relative cost of one pass of the bitmap plans over one word (64 ids),
/// in units of one list element handled by the list plans (a candidate
/// tested by lookup): ≈ 0.4 ns against ≈ 6 ns, from `relmo bench index
/// --plans` on a 2-core machine with AVX-512; twice that without AVX2 (the
/// kernels' SSE2 build). It only chooses between plans that give identical
/// hits. The kernels' build is the crate-wide [`crate::simd::level`], so a
/// level forced or capped there is the one costed here.
fn word_cost() -> f64 {
    if crate::simd::level() >= crate::simd::Level::Avx2 {
        0.07
    } else {
        0.14
    }
}

impl SubIndexSearcher {
    /// Builds the snapshot (linear in the id space and the number of segments).
    pub fn new(index: &super::InvertedIndex) -> SubIndexSearcher {
        let n = index.id_space() as usize;
        let mut codes = vec![GAP; n];
        let mut starts = vec![0u32; n];
        let mut lens = vec![0u32; n];
        let mut spans = Vec::with_capacity(index.n_documents());
        for (doc, e) in index.documents() {
            for (i, s) in e.segments.iter().enumerate() {
                let id = e.base as usize + i;
                codes[id] = s.code;
                starts[id] = s.start;
                lens[id] = s.len;
            }
            spans.push(DocSpan {
                doc,
                base: e.base,
                n_segments: e.segments.len() as u32,
            });
        }
        spans.sort_unstable_by_key(|s| s.base);
        let by_doc = by_doc_order(&spans);
        let mut list_codes = Vec::with_capacity(index.n_lists());
        let mut list_offsets = Vec::with_capacity(index.n_lists() + 1);
        let mut postings = Vec::with_capacity(index.n_segments() as usize);
        list_offsets.push(0);
        for (code, list) in index.lists() {
            list_codes.push(code);
            postings.extend(list.iter());
            list_offsets.push(postings.len() as u32);
        }
        // pair lists: every id k whose successor holds a segment too, keyed
        // by (w_k, w_{k+1}); a stable sort keeps each list's ids ascending
        let mut pairs: Vec<(u64, u32)> = codes
            .windows(2)
            .enumerate()
            .filter(|(_, w)| w[0] != GAP && w[1] != GAP)
            .map(|(k, w)| (pair_key(w[0], w[1]), k as u32))
            .collect();
        pairs.sort_by_key(|p| p.0);
        let mut pair_keys = Vec::new();
        let mut pair_offsets = vec![0u32];
        let mut pair_postings = Vec::with_capacity(pairs.len());
        for (i, &(key, id)) in pairs.iter().enumerate() {
            if i > 0 && pairs[i - 1].0 != key {
                pair_offsets.push(i as u32);
            }
            if i == 0 || pairs[i - 1].0 != key {
                pair_keys.push(key);
            }
            pair_postings.push(id);
        }
        pair_offsets.push(pair_postings.len() as u32);
        if pair_keys.is_empty() {
            pair_offsets.truncate(1);
        }
        let n_bits = index.projection().n_bits();
        SubIndexSearcher::assemble(
            n_bits,
            BitColumns::new(&codes, n_bits, GAP),
            (codes, starts, lens),
            (list_codes, list_offsets, postings),
            (pair_keys, pair_offsets, pair_postings),
            (spans, by_doc),
        )
    }

    /// The snapshot of its parts; the list lengths and whether documents
    /// lie in id order are derived here.
    fn assemble(
        n_bits: u32,
        columns: BitColumns,
        (codes, starts, lens): (Vec<u32>, Vec<u32>, Vec<u32>),
        (list_codes, list_offsets, postings): (Vec<u32>, Vec<u32>, Vec<u32>),
        (pair_keys, pair_offsets, pair_postings): (Vec<u64>, Vec<u32>, Vec<u32>),
        (spans, by_doc): (Vec<DocSpan>, Vec<u32>),
    ) -> SubIndexSearcher {
        SubIndexSearcher {
            n_bits,
            columns,
            codes,
            starts,
            lens,
            list_codes,
            list_lens: list_offsets.windows(2).map(|w| w[1] - w[0]).collect(),
            list_offsets,
            postings,
            pair_keys,
            pair_offsets,
            pair_postings,
            docs_in_id_order: in_id_order(&by_doc),
            spans,
            by_doc,
        }
    }

    /// This snapshot after the documents `removed` were taken out of its
    /// index and the documents `added` (their segment tables) were put in,
    /// for an index whose id space is now `id_space`: equal to
    /// [`SubIndexSearcher::new`] of the changed index, but built by copying
    /// the unchanged arrays — each list and pair list keeps its order, the
    /// added ids are larger than all of them and go at its end — so the cost
    /// is linear in the snapshot's size (a few memory passes, no sorting of
    /// the old lists) plus O(s log s) in the s added segments.
    ///
    /// `None` when the change cannot be applied this way: an added
    /// document's ids lie inside this snapshot's id space (the index was
    /// compacted or rebuilt since), overlap another's or exceed `id_space`;
    /// a removed document this snapshot does not have; a document given
    /// twice. The caller then builds the snapshot anew.
    pub fn updated(
        &self,
        removed: &[DocId],
        added: &[(DocId, &super::DocSegments)],
        id_space: u32,
    ) -> Option<SubIndexSearcher> {
        let (old_n, n) = (self.codes.len(), id_space as usize);
        if n < old_n {
            return None;
        }
        let mut removed: Vec<DocId> = removed.to_vec();
        removed.sort_unstable();
        if removed.windows(2).any(|w| w[0] == w[1]) {
            return None;
        }
        // one allocation and one copy each (a clone would be grown again)
        let extended = |v: &[u32], fill: u32| {
            let mut out = Vec::with_capacity(n);
            out.extend_from_slice(v);
            out.resize(n, fill);
            out
        };
        let mut codes = extended(&self.codes, GAP);
        let mut starts = extended(&self.starts, 0);
        let mut lens = extended(&self.lens, 0);
        let mut changed: Vec<std::ops::Range<u32>> = Vec::new();
        for &doc in &removed {
            let sp = *self.span(doc)?;
            let r = sp.base as usize..(sp.base + sp.n_segments) as usize;
            codes[r.clone()].fill(GAP);
            starts[r.clone()].fill(0);
            lens[r].fill(0);
            changed.push(sp.base..sp.base + sp.n_segments);
        }
        let mut added: Vec<&(DocId, &super::DocSegments)> = added.iter().collect();
        added.sort_unstable_by_key(|(_, e)| e.base);
        let mut next_free = old_n;
        let mut new_ids: Vec<(u32, u32)> = Vec::new();
        let mut new_pairs: Vec<(u64, u32)> = Vec::new();
        let mut spans: Vec<DocSpan> = self
            .spans
            .iter()
            .filter(|sp| removed.binary_search(&sp.doc).is_err())
            .copied()
            .collect();
        for (doc, e) in added {
            let (base, len) = (e.base as usize, e.segments.len());
            if base < next_free || base + len > n {
                return None;
            }
            next_free = base + len;
            for (i, sg) in e.segments.iter().enumerate() {
                let id = base + i;
                codes[id] = sg.code;
                starts[id] = sg.start;
                lens[id] = sg.len;
                new_ids.push((sg.code, id as u32));
                if i > 0 {
                    new_pairs.push((pair_key(codes[id - 1], sg.code), id as u32 - 1));
                }
            }
            changed.push(e.base..e.base + len as u32);
            spans.push(DocSpan {
                doc: *doc,
                base: e.base,
                n_segments: len as u32,
            });
        }
        let by_doc = by_doc_order(&spans);
        if by_doc
            .windows(2)
            .any(|w| spans[w[0] as usize].doc == spans[w[1] as usize].doc)
        {
            return None;
        }
        // ids are unique, so sorting by (code, id) is deterministic
        new_ids.sort_unstable();
        new_pairs.sort_unstable();

        // lists and pair lists: the old ones (without removed ids) merged
        // by key with the added ids; emptied lists are dropped, as the
        // index drops them
        let alive = |id: u32| codes[id as usize] != GAP;
        let filter = !removed.is_empty();
        let (list_codes, list_offsets, postings) = merge_lists(
            (&self.list_codes, &self.list_offsets, &self.postings),
            &new_ids,
            filter.then_some(&alive),
        );
        // (no pair keys: the offsets are [0], as `new` leaves them)
        let pairs = merge_lists(
            (&self.pair_keys, &self.pair_offsets, &self.pair_postings),
            &new_pairs,
            filter.then_some(&alive),
        );
        let columns = self.columns.updated(&codes, self.n_bits, GAP, &changed);
        Some(SubIndexSearcher::assemble(
            self.n_bits,
            columns,
            (codes, starts, lens),
            (list_codes, list_offsets, postings),
            pairs,
            (spans, by_doc),
        ))
    }

    /// Bytes the snapshot holds (segment table, lists, pair lists, bit
    /// columns).
    pub fn heap_bytes(&self) -> usize {
        4 * (self.codes.len()
            + self.starts.len()
            + self.lens.len()
            + self.list_codes.len()
            + self.list_offsets.len()
            + self.list_lens.len()
            + self.postings.len()
            + self.pair_offsets.len()
            + self.pair_postings.len())
            + 8 * self.pair_keys.len()
            + self.columns.heap_bytes()
            + std::mem::size_of::<DocSpan>() * self.spans.len()
    }

    /// The pair list of (a, b): the sorted ids k with w_k = a and
    /// w_{k+1} = b (empty when the pair does not occur).
    pub fn pair_list(&self, a: u32, b: u32) -> &[u32] {
        match self.pair_keys.binary_search(&pair_key(a, b)) {
            Ok(i) => {
                &self.pair_postings
                    [self.pair_offsets[i] as usize..self.pair_offsets[i + 1] as usize]
            }
            Err(_) => &[],
        }
    }

    /// Number of code bits f.
    pub fn n_bits(&self) -> u32 {
        self.n_bits
    }

    /// The documents' id ranges, by increasing base.
    pub fn spans(&self) -> &[DocSpan] {
        &self.spans
    }

    /// The span of a document.
    pub fn span(&self, doc: DocId) -> Option<&DocSpan> {
        let i = self
            .by_doc
            .binary_search_by_key(&doc, |&i| self.spans[i as usize].doc)
            .ok()?;
        Some(&self.spans[self.by_doc[i] as usize])
    }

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

    /// The sorted list L(v) (empty when v does not occur).
    pub fn list(&self, code: u32) -> &[u32] {
        match self.list_codes.binary_search(&code) {
            Ok(i) => self.list_at(i),
            Err(_) => &[],
        }
    }

    fn list_at(&self, i: usize) -> &[u32] {
        &self.postings[self.list_offsets[i] as usize..self.list_offsets[i + 1] as usize]
    }

    /// The code of global segment id `id` ([`GAP`] outside documents).
    #[inline]
    pub fn code(&self, id: u32) -> u32 {
        self.codes.get(id as usize).copied().unwrap_or(GAP)
    }

    /// The (start frame, length) of global segment id `id`, if it is one.
    pub fn segment(&self, id: u32) -> Option<(u32, u32)> {
        (self.code(id) != GAP).then(|| (self.starts[id as usize], self.lens[id as usize]))
    }

    #[inline]
    fn member(&self, id: u32, set: &CodeSet) -> bool {
        let c = self.code(id);
        c != GAP && set.contains(c)
    }

    /// Calls `f` with the index of every occurring code in `set`.
    fn for_each_list(&self, set: &CodeSet, mut f: impl FnMut(usize)) {
        if let Some(c) = set.as_single(self.n_bits) {
            if let Ok(i) = self.list_codes.binary_search(&c) {
                f(i);
            }
            return;
        }
        match set {
            CodeSet::Pattern { .. } => {
                for (i, &c) in self.list_codes.iter().enumerate() {
                    if set.contains(c) {
                        f(i);
                    }
                }
            }
            CodeSet::Set(v) => {
                for c in v {
                    if let Ok(i) = self.list_codes.binary_search(c) {
                        f(i);
                    }
                }
            }
        }
    }

    /// Every occurring code c with `keep(c)` and its sorted list L(c), by
    /// increasing code. For admissible sets that are not patterns, e.g. the
    /// "at most one feature wrong" sets of the keyframe pre-selection
    /// ([`crate::templates::keyframes`]).
    pub fn lists_where<'a>(
        &'a self,
        keep: impl Fn(u32) -> bool + 'a,
    ) -> impl Iterator<Item = (u32, &'a [u32])> + 'a {
        self.list_codes
            .iter()
            .enumerate()
            .filter(move |(_, &c)| keep(c))
            .map(move |(i, &c)| (c, self.list_at(i)))
    }

    /// The document, first 30 Hz frame and length of global segment id `id`
    /// (`None` for gap ids).
    pub fn locate(&self, id: u32) -> Option<(DocId, u32, u32)> {
        let (start, len) = self.segment(id)?;
        Some((self.doc_of(id).doc, start, len))
    }

    /// |L(V)| = Σ_{v∈V} |L(v)|.
    pub fn fuzzy_list_len(&self, set: &CodeSet) -> usize {
        if let (CodeSet::Pattern { care, value }, None) = (set, set.as_single(self.n_bits)) {
            return bitmaps::pattern_count(&self.list_codes, &self.list_lens, *care, *value);
        }
        let mut n = 0;
        self.for_each_list(set, |i| n += self.list_at(i).len());
        n
    }

    /// The fuzzy list L(V) = ⋃_{v∈V} L(v), sorted (§6.3). The lists are
    /// disjoint, so this is a gather and a sort.
    pub fn fuzzy_list(&self, set: &CodeSet) -> Vec<u32> {
        let mut out = Vec::with_capacity(self.fuzzy_list_len(set));
        let mut parts = 0;
        self.for_each_list(set, |i| {
            out.extend_from_slice(self.list_at(i));
            parts += 1;
        });
        if parts > 1 {
            out.sort_unstable();
        }
        out
    }

    fn doc_of(&self, id: u32) -> &DocSpan {
        let i = self.spans.partition_point(|s| s.base <= id) - 1;
        &self.spans[i]
    }

    fn hit(&self, first: u32, last: u32, score: f64) -> SegmentHit {
        self.hit_in(self.doc_of(first), first, last, score)
    }

    fn hit_in(&self, span: &DocSpan, first: u32, last: u32, score: f64) -> SegmentHit {
        debug_assert!(first >= span.base && last < span.base + span.n_segments);
        SegmentHit {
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
    pub fn window_hit(&self, q: &FuzzyQuery, first: u32, last: u32) -> SegmentHit {
        self.hit(first, last, self.sync_score(q, first))
    }

    /// [`Self::window_hit`] of every id in `firsts` (windows of `q.len()`
    /// segments), in order: the documents found by one walk over the spans
    /// when the ids ascend (as every hit set does), the query's log
    /// durations taken once.
    pub fn window_hits(&self, q: &FuzzyQuery, firsts: &[u32]) -> Vec<SegmentHit> {
        self.scored_windows(firsts, q.len(), q.durations())
    }

    /// The hits of the windows of `n` segments starting at `firsts`, in
    /// order, scored against `d` (the query frames per position, or none:
    /// score 1); the body of [`Self::window_hits`] and of exact hits.
    fn scored_windows(&self, firsts: &[u32], n: usize, d: &[u32]) -> Vec<SegmentHit> {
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
    pub fn best_window_hits(
        &self,
        q: &FuzzyQuery,
        firsts: &[u32],
        limit: usize,
    ) -> Vec<SegmentHit> {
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

    /// Whether the documents' segment ids ascend with their document ids
    /// (true of every index built by adding documents, whose ids and bases
    /// both grow, and of a compacted one).
    pub fn docs_in_id_order(&self) -> bool {
        self.docs_in_id_order
    }

    fn sync_score(&self, q: &FuzzyQuery, first: u32) -> f64 {
        let d = q.durations();
        if d.is_empty() {
            return 1.0;
        }
        let f = first as usize;
        length_score(d, self.lens[f..f + d.len()].iter().copied())
    }

    /// Exact hits, seed chapter Eq. (1.7): H(v) = ⋂ₙ (L(vₙ) − n)
    /// (algorithms.md §6.3). A hit k covers segments k … k + N of one
    /// document (the gap ids keep chains inside documents). `durations`
    /// (query frames per position) gives the score; pass `&[]` for none.
    /// The plan is chosen by [`Plan::Auto`]; see [`Self::exact_ids`].
    pub fn exact(&self, codes: &[u32], durations: &[u32]) -> Vec<SegmentHit> {
        self.exact_with(codes, durations, Plan::Auto)
    }

    /// [`Self::exact`] with a given plan.
    pub fn exact_with(&self, codes: &[u32], durations: &[u32], plan: Plan) -> Vec<SegmentHit> {
        let n = codes.len();
        // durations of another length than the query give no score
        let d = if durations.len() == n { durations } else { &[] };
        self.scored_windows(&self.exact_ids(codes, plan, None), n, d)
    }

    /// The exact hit set H(v) as the ascending global ids of the first
    /// segments. [`Plan::Lists`]: shifted intersection of the sorted lists,
    /// smallest first, with galloping search; [`Plan::Pairs`] (and `Auto`
    /// for N ≥ 1): candidates from the smallest pair list L(vₙ, vₙ₊₁) − n,
    /// the other positions tested by lookup; [`Plan::Bitmaps`]: the fuzzy
    /// bitmap plan on singleton sets.
    ///
    /// `allowed` (a bitmap over the ids, see [`Self::window_filter`])
    /// restricts the first segments; hits outside it are not reported.
    pub fn exact_ids(&self, codes: &[u32], plan: Plan, allowed: Option<&[u64]>) -> Vec<u32> {
        if codes.is_empty() {
            return Vec::new();
        }
        let mut ids = match plan {
            Plan::Bitmaps => {
                let sets: Vec<CodeSet> = codes.iter().map(|&c| CodeSet::single(c)).collect();
                let sizes: Vec<usize> = codes.iter().map(|&c| self.list(c).len()).collect();
                return self.fuzzy_ids_bitmaps(&sets, &sizes, allowed);
            }
            Plan::Pairs | Plan::Auto if codes.len() >= 2 => self.exact_ids_pairs(codes),
            _ => self.exact_ids_lists(codes),
        };
        if let Some(a) = allowed {
            ids.retain(|&k| bitmaps::test(a, k));
        }
        ids
    }

    fn exact_ids_lists(&self, codes: &[u32]) -> Vec<u32> {
        let lists: Vec<&[u32]> = codes.iter().map(|&c| self.list(c)).collect();
        let mut order: Vec<usize> = (0..lists.len()).collect();
        order.sort_by_key(|&n| lists[n].len());
        let p = order[0];
        let mut h: Vec<u32> = lists[p]
            .iter()
            .filter_map(|&x| x.checked_sub(p as u32))
            .collect();
        for &n in &order[1..] {
            if h.is_empty() {
                break;
            }
            retain_shifted(&mut h, lists[n], n as u32);
        }
        h
    }

    fn exact_ids_pairs(&self, codes: &[u32]) -> Vec<u32> {
        // the rarest pair; any pair that does not occur means no hit
        let mut best: Option<(usize, &[u32])> = None;
        for n in 0..codes.len() - 1 {
            let list = self.pair_list(codes[n], codes[n + 1]);
            if list.is_empty() {
                return Vec::new();
            }
            if best.is_none_or(|(_, b)| list.len() < b.len()) {
                best = Some((n, list));
            }
        }
        let Some((p, list)) = best else {
            return Vec::new();
        };
        let mut out = Vec::new();
        for &x in list {
            let Some(k) = x.checked_sub(p as u32) else {
                continue;
            };
            // codes[m] is never GAP here (every code is in an occurring pair)
            let ok = codes
                .iter()
                .enumerate()
                .all(|(m, &c)| m == p || m == p + 1 || self.code(k + m as u32) == c);
            if ok {
                out.push(k);
            }
        }
        out
    }

    /// Fuzzy hits, algorithms.md §6.3: H(V) = ⋂ₙ (L(Vₙ) − n) with
    /// L(Vₙ) = ⋃_{v∈Vₙ} L(v); database segment k + n has a code in Vₙ for
    /// every n. See [`Self::fuzzy_ids`] for the plans.
    pub fn fuzzy(&self, q: &FuzzyQuery) -> Vec<SegmentHit> {
        self.fuzzy_with(q, Plan::Auto)
    }

    /// [`Self::fuzzy`] with a given plan.
    pub fn fuzzy_with(&self, q: &FuzzyQuery, plan: Plan) -> Vec<SegmentHit> {
        self.window_hits(q, &self.fuzzy_ids(q.positions(), plan, None))
    }

    /// The fuzzy hit set H(V) as ascending global ids of first segments.
    /// [`Plan::Lists`] (and `Pairs`): from the smallest fuzzy list, one list
    /// L(v) at a time (no k-way merge), the other positions tested by
    /// lookup, most selective first, the surviving ids sorted at the end;
    /// [`Plan::Bitmaps`]: L(Vₙ) as bitmaps from the bit columns, ANDed
    /// shifted by n, most selective first, block by block with a block left
    /// as soon as nothing in it is left (the bit columns' `and_terms`).
    /// `allowed` restricts the first segments as in [`Self::exact_ids`].
    pub fn fuzzy_ids(&self, pos: &[CodeSet], plan: Plan, allowed: Option<&[u64]>) -> Vec<u32> {
        if pos.is_empty() {
            return Vec::new();
        }
        let (sizes, plan) = self.sizes_and_plan(pos, plan, Mode::Fuzzy);
        if plan == Plan::Bitmaps {
            return self.fuzzy_ids_bitmaps(pos, &sizes, allowed);
        }
        let order = order_by(&sizes);
        let p = order[0];
        let mut ids = Vec::new();
        self.for_each_list(&pos[p], |i| {
            for &x in self.list_at(i) {
                let Some(k) = x.checked_sub(p as u32) else {
                    continue;
                };
                if allowed.is_none_or(|a| bitmaps::test(a, k))
                    && order[1..]
                        .iter()
                        .all(|&n| self.member(k + n as u32, &pos[n]))
                {
                    ids.push(k);
                }
            }
        });
        ids.sort_unstable();
        ids
    }

    fn fuzzy_ids_bitmaps(
        &self,
        pos: &[CodeSet],
        sizes: &[usize],
        allowed: Option<&[u64]>,
    ) -> Vec<u32> {
        let words = self.columns.n_words();
        let order = order_by(sizes);
        // sets given by their codes are scattered into bitmaps; patterns
        // are read from the columns
        let mats: Vec<Vec<u64>> = order
            .iter()
            .filter(|&&n| matches!(pos[n], CodeSet::Set(_)))
            .map(|&n| {
                let mut m = vec![0u64; words + 1];
                self.admissible_into(&pos[n], &mut m);
                m
            })
            .collect();
        let mut mats = mats.iter();
        let mut terms = Vec::with_capacity(pos.len());
        for &n in &order {
            let term = match &pos[n] {
                CodeSet::Pattern { care, value } => {
                    self.columns.pattern_term(self.n_bits, *care, *value, n)
                }
                CodeSet::Set(_) => mats.next().map(|m| bitmaps::Term::bitmap(m, n)),
            };
            let Some(term) = term else {
                return Vec::new();
            };
            terms.push(term);
        }
        // the bitmap and the block buffer in one allocation
        let mut words_and_scratch = vec![0u64; words + bitmaps::scratch_words(words)];
        let (acc, scratch) = words_and_scratch.split_at_mut(words);
        let assign = match allowed {
            Some(a) => {
                acc.copy_from_slice(&a[..words]);
                false
            }
            None => true,
        };
        if !bitmaps::and_terms(&terms, acc, scratch, assign) {
            return Vec::new();
        }
        bitmaps::ids_of(acc)
    }

    /// L(V) as a bitmap over the ids into `out[..n_words]`, the padding
    /// after it zeroed.
    fn admissible_into(&self, set: &CodeSet, out: &mut [u64]) {
        match set {
            CodeSet::Pattern { care, value } => {
                self.columns.pattern_into(self.n_bits, *care, *value, out);
            }
            CodeSet::Set(_) => {
                out.fill(0);
                self.for_each_list(set, |i| {
                    for &id in self.list_at(i) {
                        out[id as usize / 64] |= 1 << (id % 64);
                    }
                });
            }
        }
    }

    /// The fuzzy list sizes |L(Vₙ)| of the positions, and `plan` with
    /// [`Plan::Auto`] resolved by [`Self::plan`].
    fn sizes_and_plan(&self, pos: &[CodeSet], plan: Plan, mode: Mode) -> (Vec<usize>, Plan) {
        let sizes: Vec<usize> = pos.iter().map(|s| self.fuzzy_list_len(s)).collect();
        let plan = match plan {
            Plan::Auto => self.plan(pos, &sizes, mode),
            p => p,
        };
        (sizes, plan)
    }

    /// The plan [`Plan::Auto`] picks, by a cost model in list elements: the
    /// list plans touch the candidates of their pivot list(s) (the k + 1
    /// smallest for k mismatches, the smallest otherwise); the bitmap plans
    /// do one pass over the id space's words per position and pattern bit
    /// (a set given by its codes is scattered from its lists instead).
    /// `sizes` are the fuzzy list lengths |L(Vₙ)|. Exact queries use
    /// [`Plan::Pairs`].
    pub fn plan(&self, pos: &[CodeSet], sizes: &[usize], mode: Mode) -> Plan {
        let words = self.columns.n_words() as f64;
        let full = low_bits(self.n_bits);
        // passes over the words: four pattern bits per pass, plus the AND
        let materialise = |n: usize| match &pos[n] {
            CodeSet::Pattern { care, .. } => {
                words * f64::from((care & full).count_ones().max(1).div_ceil(4) + 1)
            }
            CodeSet::Set(_) => sizes[n] as f64 / word_cost(),
        };
        let mut sorted: Vec<usize> = sizes.to_vec();
        sorted.sort_unstable();
        let (lists, bits) = match mode {
            Mode::Exact => return Plan::Pairs,
            Mode::Fuzzy => {
                // the bitmap plan usually stops after the few most selective positions
                let mut order = order_by(sizes);
                order.truncate(3);
                let b: f64 = order.iter().map(|&n| materialise(n)).sum();
                (sorted[0] as f64, b)
            }
            Mode::Mismatch { k } => {
                let k = k.min(pos.len() - 1);
                let l: usize = sorted[..=k].iter().sum();
                let b: f64 = (0..pos.len())
                    .map(|n| materialise(n) + words * (k as f64 + 2.0))
                    .sum();
                (l as f64 * 1.5, b)
            }
            Mode::Adaptive => {
                let p = order_by(sizes)[0];
                (sorted[0] as f64, materialise(p) + words)
            }
        };
        if bits * word_cost() < lists {
            Plan::Bitmaps
        } else {
            Plan::Lists
        }
    }

    /// k-mismatch fuzzy hits (algorithms.md §6.5): windows of N + 1
    /// consecutive segments of one document where at most `k` positions n
    /// have a code outside Vₙ. (Exact queries are the case of singleton
    /// sets.) Returns nothing when `k ≥ N + 1` (every window would match;
    /// [`super::Query::validate`] rejects that). See [`Self::mismatch_ids`].
    pub fn mismatch(&self, q: &FuzzyQuery, k: usize) -> Vec<SegmentHit> {
        self.mismatch_with(q, k, Plan::Auto)
    }

    /// [`Self::mismatch`] with a given plan.
    pub fn mismatch_with(&self, q: &FuzzyQuery, k: usize, plan: Plan) -> Vec<SegmentHit> {
        self.window_hits(q, &self.mismatch_ids(q.positions(), k, plan, None))
    }

    /// The k-mismatch hit set as ascending ids of first segments.
    /// [`Plan::Lists`] (and `Pairs`): candidates from the k + 1 smallest
    /// fuzzy lists — by the pigeonhole principle every hit matches at least
    /// one of any k + 1 positions — verified by lookup; [`Plan::Bitmaps`]:
    /// per id, the misses over all positions counted in k + 1 bit-sliced
    /// saturating counters, windows touching a gap id excluded.
    /// `allowed` restricts the first segments as in [`Self::exact_ids`].
    pub fn mismatch_ids(
        &self,
        pos: &[CodeSet],
        k: usize,
        plan: Plan,
        allowed: Option<&[u64]>,
    ) -> Vec<u32> {
        let n_pos = pos.len();
        if n_pos == 0 || k >= n_pos {
            return Vec::new();
        }
        let (sizes, plan) = self.sizes_and_plan(pos, plan, Mode::Mismatch { k });
        if plan == Plan::Bitmaps {
            return self.mismatch_ids_bitmaps(pos, k, allowed);
        }
        let order = order_by(&sizes);
        let mut ids: Vec<u32> = Vec::new();
        for &n in &order[..=k] {
            self.for_each_list(&pos[n], |i| {
                'cand: for &x in self.list_at(i) {
                    let Some(start) = x.checked_sub(n as u32) else {
                        continue;
                    };
                    if allowed.is_some_and(|a| !bitmaps::test(a, start)) {
                        continue;
                    }
                    let mut misses = 0;
                    for (m, set) in pos.iter().enumerate() {
                        let c = self.code(start + m as u32);
                        if c == GAP {
                            continue 'cand;
                        }
                        if !set.contains(c) {
                            misses += 1;
                            if misses > k {
                                continue 'cand;
                            }
                        }
                    }
                    ids.push(start);
                }
            });
        }
        // a window matching several of the k + 1 positions is found once per match
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    fn mismatch_ids_bitmaps(&self, pos: &[CodeSet], k: usize, allowed: Option<&[u64]>) -> Vec<u32> {
        let words = self.columns.n_words();
        let mut m = vec![0u64; words + pos.len() / 64 + 2];
        // windows whose N + 1 ids all hold segments (inside one document)
        let mut window = match allowed {
            Some(a) => a[..words].to_vec(),
            None => vec![!0u64; words],
        };
        self.columns.valid_into(&mut m);
        for n in 0..pos.len() {
            if !bitmaps::and_shifted(&mut window, &m, n) {
                return Vec::new();
            }
        }
        // ge[j]: "at least j + 1 misses"
        let mut ge = vec![0u64; (k + 1) * words];
        for (n, set) in pos.iter().enumerate() {
            self.admissible_into(set, &mut m);
            bitmaps::shifted_words(&m, n, words, |w, x| {
                let miss = !x & window[w];
                for j in (1..=k).rev() {
                    ge[j * words + w] |= ge[(j - 1) * words + w] & miss;
                }
                ge[w] |= miss;
            });
        }
        let over = &ge[k * words..];
        for (w, x) in window.iter_mut().enumerate() {
            *x &= !over[w];
        }
        bitmaps::ids_of(&window)
    }

    /// Adaptive fuzzy hits (algorithms.md §6.4, \[25\], \[26\]): segment indices
    /// i_0 < i_1 < … < i_{N+1} of one document such that block n, segments
    /// i_n … i_{n+1} − 1, is a **maximal run** of consecutive segments with
    /// codes in Vₙ. Reported as (first segment i_0, last segment
    /// i_{N+1} − 1) and the merged ("adaptive") frame range.
    ///
    /// With V_n ∩ V_{n+1} = ∅ (every query built from an example) this is
    /// exactly the (mem) definition of §6.4 with each hit reported at the
    /// start of its first run and extended to the end of its last run.
    /// **General case (V_n ∩ V_{n+1} ≠ ∅), our choice:** blocks stay maximal
    /// runs of their own set, so block n + 1 must start where the run of
    /// Vₙ ends (segment i_{n+1} − 1 in Vₙ, segment i_{n+1} not in Vₙ). This
    /// keeps hits disjoint and uniquely determined by any one of their blocks;
    /// splits that cut a run of Vₙ early in favour of V_{n+1} are not
    /// reported.
    ///
    /// Algorithm: take the position p with the smallest fuzzy list; its
    /// maximal intervals of consecutive ids are the candidate blocks
    /// (step 2 of §6.4) — [`Plan::Lists`]: the ids of L(V_p) whose
    /// predecessor is not in V_p, without sorting the union;
    /// [`Plan::Bitmaps`]: the set bits of L(V_p) & ¬(L(V_p) shifted by one),
    /// in order. Each is extended to the left for p − 1 … 0 and to the right
    /// for p + 1 … N, each block a maximal run found by lookup (the linear
    /// merge of step 4, done from the pivot in both directions).
    pub fn adaptive(&self, q: &FuzzyQuery) -> Vec<SegmentHit> {
        self.adaptive_with(q, Plan::Auto)
    }

    /// [`Self::adaptive`] with a given plan.
    pub fn adaptive_with(&self, q: &FuzzyQuery, plan: Plan) -> Vec<SegmentHit> {
        self.adaptive_within(q, plan, None)
    }

    /// [`Self::adaptive_with`] keeping only the hits that hold at least one
    /// segment of `allowed` (a bitmap over the ids, e.g.
    /// [`Self::window_filter`] with windows of one segment).
    pub fn adaptive_within(
        &self,
        q: &FuzzyQuery,
        plan: Plan,
        allowed: Option<&[u64]>,
    ) -> Vec<SegmentHit> {
        let mut out = Vec::new();
        let scorer = LengthScorer::new(q.durations());
        let sorted = self.adaptive_each(q.positions(), plan, allowed, |first, last, bounds| {
            out.push(self.hit(first, last, self.adaptive_score(&scorer, q, bounds)));
        });
        if !sorted {
            out.sort_unstable_by_key(|h| (h.doc, h.first_segment));
        }
        out
    }

    /// The adaptive hit set as ascending (first, last) global segment ids.
    pub fn adaptive_spans(&self, pos: &[CodeSet], plan: Plan) -> Vec<(u32, u32)> {
        if pos.is_empty() {
            return Vec::new();
        }
        let (_, plan) = self.sizes_and_plan(pos, plan, Mode::Adaptive);
        if plan == Plan::Bitmaps {
            return self.adaptive_spans_bitmaps(pos);
        }
        let mut out = Vec::new();
        if !self.adaptive_each(pos, plan, None, |first, last, _| out.push((first, last))) {
            out.sort_unstable();
        }
        out
    }

    /// The adaptive hits, word-parallel: a chain of maximal runs is followed
    /// for every run start of V_0 at once — the runs of L(V_n) holding a
    /// live start end one bit before (L(V_n) + live) & ¬L(V_n)
    /// ([`bitmaps::run_ends`]); the live starts of block n + 1 are those
    /// bits that start a run of V_{n+1}. That gives the ends of all complete
    /// chains; the same on the reversed bitmaps with the positions in
    /// reverse order gives their starts. A chain is determined by its start
    /// and by its end, and a later start has a later end (maximal runs of
    /// one set are ordered), so the i-th start and the i-th end make the
    /// i-th hit.
    fn adaptive_spans_bitmaps(&self, pos: &[CodeSet]) -> Vec<(u32, u32)> {
        self.adaptive_spans_and_sets(pos).0
    }

    /// [`Self::adaptive_spans_bitmaps`] and the bitmaps L(Vₙ) it built
    /// (each with a zero word past the id space).
    fn adaptive_spans_and_sets(&self, pos: &[CodeSet]) -> (Vec<(u32, u32)>, Vec<Vec<u64>>) {
        // one zero word past the id space takes the carry of a run that ends
        // at the last id, and in reverse the start at id 0
        let words = self.columns.n_words() + 1;
        let mut fwd: Vec<Vec<u64>> = Vec::with_capacity(pos.len());
        for set in pos {
            let mut m = vec![0u64; words];
            self.admissible_into(set, &mut m);
            fwd.push(m);
        }
        let Some(ends) = chain_ends(&fwd) else {
            return (Vec::new(), fwd);
        };
        let rev: Vec<Vec<u64>> = fwd
            .iter()
            .rev()
            .map(|m| {
                // and one zero word past the reversed ids for the id "−1"
                let mut r = vec![0u64; words + 1];
                bitmaps::reversed(m, &mut r[..words]);
                r
            })
            .collect();
        let Some(starts) = chain_ends(&rev) else {
            return (Vec::new(), fwd);
        };
        let bits = (words * 64) as u32;
        let mut firsts = Vec::new();
        // reversed bit r is id bits − 1 − r, the id before the chain's
        // start, so the start is bits − r
        bitmaps::for_each_one(&starts, |r| firsts.push(bits - r));
        firsts.reverse();
        let mut lasts = Vec::with_capacity(firsts.len());
        bitmaps::for_each_one(&ends, |e| lasts.push(e - 1));
        debug_assert_eq!(lasts.len(), firsts.len());
        (firsts.into_iter().zip(lasts).collect(), fwd)
    }

    /// Calls `f(first, last, block bounds)` for every adaptive hit; returns
    /// whether the calls came in increasing order of `first`.
    fn adaptive_each(
        &self,
        pos: &[CodeSet],
        plan: Plan,
        allowed: Option<&[u64]>,
        mut f: impl FnMut(u32, u32, &[u32]),
    ) -> bool {
        let keep = |first: u32, last: u32| allowed.is_none_or(|a| bitmaps::any_in(a, first, last));
        if pos.is_empty() {
            return true;
        }
        let (sizes, plan) = self.sizes_and_plan(pos, plan, Mode::Adaptive);
        let mut bounds = vec![0u32; pos.len() + 1]; // block starts, then one past the end
        if plan == Plan::Bitmaps {
            // the hits word-parallel, then each one's blocks by bit scans:
            // block n runs from its start to the next id outside L(Vₙ)
            let (spans, sets) = self.adaptive_spans_and_sets(pos);
            for (first, last) in spans {
                if !keep(first, last) {
                    continue;
                }
                let mut cur = first;
                for (n, m) in sets.iter().enumerate() {
                    bounds[n] = cur;
                    cur = bitmaps::next_zero(m, cur + 1);
                }
                bounds[pos.len()] = cur;
                debug_assert_eq!(cur, last + 1);
                f(first, last, &bounds);
            }
            return true;
        }
        let p = order_by(&sizes)[0];
        let set = &pos[p];
        let mut from_run = |a: u32| {
            let mut b = a;
            while self.member(b + 1, set) {
                b += 1;
            }
            if let Some((first, last)) = self.chain(pos, p, a, b, &mut bounds) {
                if keep(first, last) {
                    f(first, last, &bounds);
                }
            }
        };
        // every maximal run of V_p exactly once: from the ids of L(V_p) that
        // start a run (their predecessor is not in V_p), in any order
        let mut n_lists = 0;
        self.for_each_list(set, |i| {
            n_lists += 1;
            for &a in self.list_at(i) {
                if a > 0 && self.member(a - 1, set) {
                    continue;
                }
                from_run(a);
            }
        });
        n_lists <= 1
    }

    /// Extends the maximal run [a, b] of V_p to a chain of maximal runs for
    /// all positions; fills `bounds` with the block starts (global ids) and
    /// one past the last block.
    fn chain(
        &self,
        pos: &[CodeSet],
        p: usize,
        a: u32,
        b: u32,
        bounds: &mut [u32],
    ) -> Option<(u32, u32)> {
        bounds[p] = a;
        let mut start = a;
        for n in (0..p).rev() {
            let set = &pos[n];
            // block n ends at start − 1 and is maximal there: start ∉ Vₙ
            if start == 0 || !self.member(start - 1, set) || set.contains(self.code(start)) {
                return None;
            }
            let mut s = start - 1;
            while s > 0 && self.member(s - 1, set) {
                s -= 1;
            }
            start = s;
            bounds[n] = s;
        }
        let mut end = b;
        for (n, set) in pos.iter().enumerate().skip(p + 1) {
            // block n starts at end + 1 and is maximal there: end ∉ Vₙ
            if !self.member(end + 1, set) || set.contains(self.code(end)) {
                return None;
            }
            bounds[n] = end + 1;
            let mut e = end + 1;
            while self.member(e + 1, set) {
                e += 1;
            }
            end = e;
        }
        bounds[pos.len()] = end + 1;
        Some((start, end))
    }

    fn adaptive_score(&self, scorer: &LengthScorer, q: &FuzzyQuery, bounds: &[u32]) -> f64 {
        let d = q.durations();
        if d.is_empty() {
            return 1.0;
        }
        let last = bounds[d.len()] - 1;
        let end_frame = self.starts[last as usize] + self.lens[last as usize];
        let frame = |n: usize| {
            if n == d.len() {
                end_frame
            } else {
                self.starts[bounds[n] as usize]
            }
        };
        scorer.score((0..d.len()).map(|n| frame(n + 1) - frame(n)))
    }

    /// The 30 Hz codes of a document's frames `from..=to` (clamped),
    /// expanded from its segments, appended to `out`.
    pub fn frame_codes(&self, doc: DocId, from: u32, to: u32, out: &mut Vec<u32>) {
        let Some(span) = self.span(doc) else { return };
        let (b, n) = (span.base as usize, span.n_segments as usize);
        let starts = &self.starts[b..b + n];
        let mut i = starts.partition_point(|&s| s <= from).saturating_sub(1);
        let mut t = from;
        while i < n && t <= to {
            let end = starts[i] + self.lens[b + i];
            while t < end && t <= to {
                out.push(self.codes[b + i]);
                t += 1;
            }
            i += 1;
        }
    }

    /// The mask of the low f bits.
    pub fn full_care(&self) -> u32 {
        low_bits(self.n_bits)
    }
}

/// The bits just after the last block of every complete chain of maximal
/// runs of `m[0]`, `m[1]`, … (see `adaptive_spans_bitmaps`); `None` when
/// there is none.
fn chain_ends(m: &[Vec<u64>]) -> Option<Vec<u64>> {
    let words = m.first()?.len();
    let mut alive = vec![0u64; words];
    bitmaps::run_starts(&m[0], &mut alive);
    let mut next = vec![0u64; words];
    let mut starts = vec![0u64; words];
    for (n, mn) in m.iter().enumerate() {
        if !bitmaps::run_ends(mn, &alive, &mut next) {
            return None;
        }
        if let Some(following) = m.get(n + 1) {
            bitmaps::run_starts(following, &mut starts);
            for ((a, &x), &r) in alive.iter_mut().zip(&next).zip(&starts) {
                *a = x & r;
            }
        }
    }
    Some(next)
}

/// Positions by increasing size, ties by position.
fn order_by(sizes: &[usize]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by_key(|&n| (sizes[n], n));
    order
}

/// Keeps the h ∈ `h` (sorted) with h + shift ∈ `list` (sorted), by galloping.
fn retain_shifted(h: &mut Vec<u32>, list: &[u32], shift: u32) {
    let mut lo = 0;
    let mut w = 0;
    for r in 0..h.len() {
        let Some(target) = h[r].checked_add(shift) else {
            break;
        };
        lo = gallop(list, lo, target);
        if lo == list.len() {
            break;
        }
        if list[lo] == target {
            h[w] = h[r];
            w += 1;
        }
    }
    h.truncate(w);
}

/// First index ≥ `lo` with list[i] ≥ target (exponential, then binary search).
#[inline]
fn gallop(list: &[u32], lo: usize, target: u32) -> usize {
    if lo >= list.len() || list[lo] >= target {
        return lo;
    }
    // invariant: list[prev] < target; the answer lies in (prev, hi]
    let (mut prev, mut step) = (lo, 1);
    let mut hi = lo + 1;
    while hi < list.len() && list[hi] < target {
        prev = hi;
        step *= 2;
        hi = lo + step;
    }
    let hi = hi.min(list.len());
    prev + 1 + list[prev + 1..hi].partition_point(|&x| x < target)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gallop_finds_lower_bounds() {
        let l = [1, 3, 5, 7, 9, 11, 13, 15, 17];
        for lo in 0..l.len() {
            for t in 0..20 {
                let want = lo + l[lo..].partition_point(|&x| x < t);
                assert_eq!(gallop(&l, lo, t), want, "lo {lo} t {t}");
            }
        }
        assert_eq!(gallop(&[], 0, 5), 0);
    }
}
