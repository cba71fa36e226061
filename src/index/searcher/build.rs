//! Building a [`SubIndexSearcher`] from an [`InvertedIndex`], and updating
//! one by a change of documents.

use super::{DocSpan, SubIndexSearcher, GAP};
use crate::index::bitmaps::BitColumns;
use crate::index::{DocId, DocSegments, InvertedIndex};

/// The key of a code pair (a, b) in the pair lists.
#[inline]
pub(super) fn pair_key(a: u32, b: u32) -> u64 {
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

impl SubIndexSearcher {
    /// Builds the snapshot (linear in the id space and the number of segments).
    pub fn new(index: &InvertedIndex) -> SubIndexSearcher {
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
        added: &[(DocId, &DocSegments)],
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
        let mut added: Vec<&(DocId, &DocSegments)> = added.iter().collect();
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
}
