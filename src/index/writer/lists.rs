//! [`InvertedIndex`]: the writer side of one sub-index (algorithms.md §6.2,
//! seed chapter §5.2): per-document segment tables and one roaring bitmap
//! L(v) per feature vector v that occurs.
//!
//! **Segment ids.** Every document gets a contiguous range of global segment
//! ids `base .. base + n_segments`, followed by one unused *gap* id. The
//! shifted intersections of Eq. (1.7) add small offsets to ids; the gap
//! guarantees that a chain of consecutive ids never runs from one document
//! into the next (the gap id is in no list). Ids grow monotonically, so
//! adding a document appends to the end of every list it touches (linear
//! build). Removing a document clears its id range from exactly the lists of
//! the codes it uses (no tombstones); its ids are not reused until
//! [`InvertedIndex::compact`] renumbers all documents.

use std::collections::BTreeMap;

use roaring::RoaringBitmap;

use crate::index::error::IndexError;
use crate::index::DocId;
use crate::segment::{segment_rows, BitProjection, Segment};

/// One document's entry in a sub-index: its first global segment id and its
/// segment table (code, start frame, length at 30 Hz).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DocSegments {
    /// Global id of segment 0.
    pub base: u32,
    /// The F-segments, tiling frames `0..n_frames`.
    pub segments: Vec<Segment>,
}

impl DocSegments {
    /// Number of 30 Hz frames covered.
    pub fn n_frames(&self) -> u32 {
        self.segments.last().map_or(0, |s| s.start + s.len)
    }
}

/// The inverted lists of one sub-index, documents added incrementally and
/// removable. Only vectors that occur have a list (a `BTreeMap`, never 2^f
/// allocated lists); each list is a [`RoaringBitmap`] of global segment ids.
/// Queries run on an immutable [`SubIndexSearcher`](crate::index::SubIndexSearcher)
/// built by [`InvertedIndex::searcher`].
#[derive(Debug, Clone, PartialEq)]
pub struct InvertedIndex {
    projection: BitProjection,
    docs: BTreeMap<DocId, DocSegments>,
    lists: BTreeMap<u32, RoaringBitmap>,
    next_base: u32,
    n_segments: u64,
}

impl InvertedIndex {
    /// An empty index over the bits of `projection`.
    pub fn new(projection: BitProjection) -> InvertedIndex {
        InvertedIndex {
            projection,
            docs: BTreeMap::new(),
            lists: BTreeMap::new(),
            next_base: 0,
            n_segments: 0,
        }
    }

    /// The feature bits this sub-index segments on.
    pub(crate) fn projection(&self) -> &BitProjection {
        &self.projection
    }

    /// Segments one document's 30 Hz feature rows and adds it
    /// ([`InvertedIndex::add_segments`]).
    pub(crate) fn add_rows(&mut self, doc: DocId, rows_30hz: &[u64]) -> Result<(), IndexError> {
        self.add_segments(doc, segment_rows(rows_30hz, &self.projection))
    }

    /// Adds a document given its F-segments. They must tile frames
    /// `0..n` in order, have length ≥ 1, codes below 2^f, and adjacent codes
    /// must differ (maximal runs). Time linear in the number of segments.
    pub fn add_segments(&mut self, doc: DocId, segments: Vec<Segment>) -> Result<(), IndexError> {
        if self.docs.contains_key(&doc) {
            return Err(IndexError::DuplicateDocument { doc });
        }
        validate_segments(doc, &segments, self.projection.n_bits())?;
        let n = u32::try_from(segments.len())
            .ok()
            .filter(|&n| {
                self.next_base
                    .checked_add(n)
                    .and_then(|e| e.checked_add(1))
                    .is_some()
            })
            .ok_or(IndexError::IdSpaceExhausted {
                doc,
                n_segments: segments.len() as u64,
            })?;
        let base = self.next_base;
        for (i, s) in segments.iter().enumerate() {
            let id = base + i as u32;
            let list = self.lists.entry(s.code).or_default();
            // ids are larger than every id already stored, so this appends
            let pushed = list.try_push(id).is_ok();
            debug_assert!(pushed, "global segment ids grow monotonically");
        }
        self.next_base = base + n + 1;
        self.n_segments += n as u64;
        self.docs.insert(doc, DocSegments { base, segments });
        Ok(())
    }

    /// Removes a document: its id range is cleared from the lists of the
    /// codes it uses; emptied lists are dropped. Returns whether it was there.
    pub fn remove_document(&mut self, doc: DocId) -> bool {
        let Some(entry) = self.docs.remove(&doc) else {
            return false;
        };
        let range = entry.base..entry.base + entry.segments.len() as u32;
        let mut codes: Vec<u32> = entry.segments.iter().map(|s| s.code).collect();
        codes.sort_unstable();
        codes.dedup();
        for c in codes {
            if let Some(list) = self.lists.get_mut(&c) {
                list.remove_range(range.clone());
                if list.is_empty() {
                    self.lists.remove(&c);
                }
            }
        }
        self.n_segments -= entry.segments.len() as u64;
        true
    }

    /// Renumbers the documents densely (in document order) and rebuilds every
    /// list, reclaiming the ids of removed documents.
    pub fn compact(&mut self) {
        let docs = std::mem::take(&mut self.docs);
        self.lists.clear();
        self.next_base = 0;
        self.n_segments = 0;
        for (doc, entry) in docs {
            self.add_segments(doc, entry.segments)
                .expect("re-adding valid documents into a smaller id space");
        }
    }

    /// Number of documents.
    pub(crate) fn n_documents(&self) -> usize {
        self.docs.len()
    }

    /// Number of segments over all documents (the M of §5.2).
    pub fn n_segments(&self) -> u64 {
        self.n_segments
    }

    /// Number of non-empty inverted lists (distinct codes that occur).
    pub fn n_lists(&self) -> usize {
        self.lists.len()
    }

    /// One past the largest global segment id handed out (including gaps).
    pub(crate) fn id_space(&self) -> u32 {
        self.next_base
    }

    /// The inverted list L(v) of a code, or `None` when v does not occur.
    pub fn list(&self, code: u32) -> Option<&RoaringBitmap> {
        self.lists.get(&code)
    }

    /// All lists, by increasing code.
    pub(crate) fn lists(&self) -> impl Iterator<Item = (u32, &RoaringBitmap)> + '_ {
        self.lists.iter().map(|(&c, l)| (c, l))
    }

    /// A document's entry.
    pub(crate) fn document(&self, doc: DocId) -> Option<&DocSegments> {
        self.docs.get(&doc)
    }

    /// All documents, by increasing id.
    pub fn documents(&self) -> impl Iterator<Item = (DocId, &DocSegments)> + '_ {
        self.docs.iter().map(|(&d, e)| (d, e))
    }

    /// An immutable query snapshot of the current state.
    pub fn searcher(&self) -> crate::index::SubIndexSearcher {
        crate::index::SubIndexSearcher::new(self)
    }

    /// The document and segment index of a global segment id.
    pub fn locate(&self, id: u32) -> Option<(DocId, u32)> {
        self.docs
            .iter()
            .find(|(_, e)| (e.base..e.base + e.segments.len() as u32).contains(&id))
            .map(|(&d, e)| (d, id - e.base))
    }

    /// Rebuilds an index from decoded parts (the codec), checking that the
    /// lists are exactly the ones the segment tables imply.
    pub(crate) fn from_parts(
        projection: BitProjection,
        docs: BTreeMap<DocId, DocSegments>,
        lists: BTreeMap<u32, RoaringBitmap>,
        next_base: u32,
    ) -> Result<InvertedIndex, String> {
        let mut expect = InvertedIndex::new(projection);
        let mut spans: Vec<(u32, u32, DocId)> = Vec::with_capacity(docs.len());
        for (&doc, e) in &docs {
            validate_segments(doc, &e.segments, projection.n_bits()).map_err(|e| e.to_string())?;
            let end = (e.base as u64) + e.segments.len() as u64;
            if end >= next_base as u64 {
                return Err(format!(
                    "document {doc}: segment ids {}..{end} reach past the id space {next_base}",
                    e.base
                ));
            }
            spans.push((e.base, end as u32, doc));
        }
        spans.sort_unstable();
        for w in spans.windows(2) {
            // one gap id between documents
            if w[0].1 >= w[1].0 {
                return Err(format!(
                    "documents {} and {} have overlapping segment ids",
                    w[0].2, w[1].2
                ));
            }
        }
        let mut n_segments = 0u64;
        let mut want: BTreeMap<u32, RoaringBitmap> = BTreeMap::new();
        for e in docs.values() {
            for (i, s) in e.segments.iter().enumerate() {
                want.entry(s.code).or_default().insert(e.base + i as u32);
            }
            n_segments += e.segments.len() as u64;
        }
        if want != lists {
            return Err("the inverted lists disagree with the segment tables".into());
        }
        expect.docs = docs;
        expect.lists = lists;
        expect.next_base = next_base;
        expect.n_segments = n_segments;
        Ok(expect)
    }
}

fn validate_segments(doc: DocId, segments: &[Segment], n_bits: u32) -> Result<(), IndexError> {
    let bad = |reason: String| Err(IndexError::InvalidSegments { doc, reason });
    let mut next_start = 0u32;
    let limit = if n_bits >= 32 {
        u64::MAX
    } else {
        1u64 << n_bits
    };
    for (i, s) in segments.iter().enumerate() {
        if s.len == 0 {
            return bad(format!("segment {i} has length 0"));
        }
        if s.start != next_start {
            return bad(format!(
                "segment {i} starts at frame {}, expected {next_start}",
                s.start
            ));
        }
        if s.code as u64 >= limit {
            return bad(format!(
                "segment {i} has code {} with more than {n_bits} bits",
                s.code
            ));
        }
        if i > 0 && segments[i - 1].code == s.code {
            return bad(format!(
                "segments {} and {i} have the same code {} (not maximal runs)",
                i - 1,
                s.code
            ));
        }
        next_start = match s.start.checked_add(s.len) {
            Some(n) => n,
            None => return bad(format!("segment {i} ends past frame {}", u32::MAX)),
        };
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::segment::segment_codes;

    fn proj(bits: u32) -> BitProjection {
        BitProjection::new((1u64 << bits) - 1).unwrap()
    }

    #[test]
    fn walk_example_lists_match_section_5_2() {
        // L((1,1)) = {0,2,4,6,8}, L((0,1)) = {1,5,9}, L((1,0)) = {3,7}, L((0,0)) = ∅
        let mut ix = InvertedIndex::new(proj(2));
        let frames = [3, 2, 3, 1, 3, 2, 3, 1, 3, 2];
        ix.add_segments(0, segment_codes(&frames)).unwrap();
        let l = |c| ix.list(c).map(|l| l.iter().collect::<Vec<_>>());
        assert_eq!(l(3), Some(vec![0, 2, 4, 6, 8]));
        assert_eq!(l(2), Some(vec![1, 5, 9]));
        assert_eq!(l(1), Some(vec![3, 7]));
        assert_eq!(l(0), None);
        assert_eq!(ix.n_lists(), 3);
        assert_eq!(ix.n_segments(), 10);
    }

    #[test]
    fn documents_get_gapped_id_ranges_and_removal_clears_lists() {
        let mut ix = InvertedIndex::new(proj(2));
        ix.add_segments(7, segment_codes(&[1, 1, 2])).unwrap();
        ix.add_segments(3, segment_codes(&[2, 3])).unwrap();
        assert_eq!(ix.document(7).unwrap().base, 0);
        assert_eq!(ix.document(3).unwrap().base, 3);
        assert_eq!(ix.locate(4), Some((3, 1)));
        assert_eq!(ix.locate(2), None); // the gap
        assert!(matches!(
            ix.add_segments(3, vec![]),
            Err(IndexError::DuplicateDocument { doc: 3 })
        ));
        assert!(ix.remove_document(7));
        assert!(!ix.remove_document(7));
        assert_eq!(ix.list(1), None);
        assert_eq!(ix.list(2).unwrap().iter().collect::<Vec<_>>(), vec![3]);
        ix.compact();
        assert_eq!(ix.document(3).unwrap().base, 0);
        assert_eq!(ix.list(3).unwrap().iter().collect::<Vec<_>>(), vec![1]);
        assert_eq!(ix.id_space(), 3);
    }

    #[test]
    fn invalid_segment_tables_are_errors() {
        let mut ix = InvertedIndex::new(proj(2));
        let s = |code, start, len| Segment { code, start, len };
        for bad in [
            vec![s(1, 0, 0)],
            vec![s(1, 1, 2)],
            vec![s(1, 0, 2), s(1, 2, 1)],
            vec![s(4, 0, 1)],
            vec![s(1, 0, 2), s(2, 3, 1)],
        ] {
            assert!(matches!(
                ix.add_segments(0, bad),
                Err(IndexError::InvalidSegments { doc: 0, .. })
            ));
        }
        assert_eq!(ix.n_documents(), 0);
    }
}
