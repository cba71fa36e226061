//! [`SubIndexSearcher`]: the snapshot of one sub-index, its segment table,
//! lists and bit columns, and the lookups every query type shares.

use crate::index::bitmaps::{self, BitColumns};
use crate::index::query::CodeSet;
use crate::index::DocId;

/// The code stored at ids that belong to no segment (the gaps between
/// documents, removed documents). Never a valid code: codes have ≤ 31 bits.
pub const GAP: u32 = u32::MAX;

/// A hit on one sub-index: a document, the range of its segments that the
/// query positions matched, their frames at 30 Hz, and the score.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubIndexHit {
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
    /// ([`crate::index::rank::length_score`]).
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

/// An immutable, query-ready snapshot of one [`InvertedIndex`](crate::index::InvertedIndex).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct SubIndexSearcher {
    pub(super) n_bits: u32,
    pub(super) codes: Vec<u32>,
    pub(super) starts: Vec<u32>,
    pub(super) lens: Vec<u32>,
    pub(super) list_codes: Vec<u32>,
    pub(super) list_offsets: Vec<u32>,
    pub(super) list_lens: Vec<u32>,
    pub(super) postings: Vec<u32>,
    pub(super) pair_keys: Vec<u64>,
    pub(super) pair_offsets: Vec<u32>,
    pub(super) pair_postings: Vec<u32>,
    pub(super) columns: BitColumns,
    pub(super) spans: Vec<DocSpan>,
    /// Indices into `spans`, by document id.
    pub(super) by_doc: Vec<u32>,
    /// Whether `by_doc` is the identity ([`Self::docs_in_id_order`]).
    pub(super) docs_in_id_order: bool,
}

impl SubIndexSearcher {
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

    /// The sorted list L(v) (empty when v does not occur).
    pub fn list(&self, code: u32) -> &[u32] {
        match self.list_codes.binary_search(&code) {
            Ok(i) => self.list_at(i),
            Err(_) => &[],
        }
    }

    pub(super) fn list_at(&self, i: usize) -> &[u32] {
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
    pub(super) fn member(&self, id: u32, set: &CodeSet) -> bool {
        let c = self.code(id);
        c != GAP && set.contains(c)
    }

    /// Calls `f` with the index of every occurring code in `set`.
    pub(super) fn for_each_list(&self, set: &CodeSet, mut f: impl FnMut(usize)) {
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

    pub(super) fn doc_of(&self, id: u32) -> &DocSpan {
        let i = self.spans.partition_point(|s| s.base <= id) - 1;
        &self.spans[i]
    }

    /// Whether the documents' segment ids ascend with their document ids
    /// (true of every index built by adding documents, whose ids and bases
    /// both grow, and of a compacted one).
    pub(crate) fn docs_in_id_order(&self) -> bool {
        self.docs_in_id_order
    }

    /// The 30 Hz codes of a document's frames `from..=to` (clamped),
    /// expanded from its segments, appended to `out`.
    pub(crate) fn frame_codes(&self, doc: DocId, from: u32, to: u32, out: &mut Vec<u32>) {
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
}
