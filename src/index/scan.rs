//! Linear scans of feature sequences: the definitions of the hit sets
//! written as plain loops, Eq. (1.5)–(1.6) and algorithms.md §6.3–6.5. They
//! are the reference the index is tested against (identical hit sets) and
//! the baseline of `relmo-bench index`.
//!
//! Every function takes the documents' feature sequences w (one code per
//! segment, [`crate::segment::feature_sequence`]) and returns hits as
//! `(document, first segment, last segment)`, sorted.

use super::query::CodeSet;
use super::DocId;

/// A scan hit: (document, first segment, last segment inclusive).
pub type ScanHit = (DocId, u32, u32);

/// Exact hits, Eq. (1.6): every k with v_n = w_{k+n} for all n (Eq. (1.5)).
pub fn exact(docs: &[(DocId, &[u32])], v: &[u32]) -> Vec<ScanHit> {
    let sets: Vec<CodeSet> = v.iter().map(|&c| CodeSet::single(c)).collect();
    mismatch(docs, &sets, 0)
}

/// Fuzzy hits: every k with w_{k+n} ∈ V_n for all n.
pub fn fuzzy(docs: &[(DocId, &[u32])], q: &[CodeSet]) -> Vec<ScanHit> {
    mismatch(docs, q, 0)
}

/// k-mismatch hits: windows k … k + N inside one document with at most `k`
/// positions where w_{k+n} ∉ V_n.
pub fn mismatch(docs: &[(DocId, &[u32])], q: &[CodeSet], k: usize) -> Vec<ScanHit> {
    let mut out = Vec::new();
    if q.is_empty() {
        return out;
    }
    for &(doc, w) in docs {
        if w.len() < q.len() {
            continue;
        }
        for start in 0..=w.len() - q.len() {
            let mut misses = 0;
            for (set, &c) in q.iter().zip(&w[start..]) {
                if !set.contains(c) {
                    misses += 1;
                    if misses > k {
                        break;
                    }
                }
            }
            if misses <= k {
                out.push((doc, start as u32, (start + q.len() - 1) as u32));
            }
        }
    }
    out.sort_unstable();
    out
}

/// Adaptive fuzzy hits with maximal blocks (see
/// [`SubIndexSearcher::adaptive`](super::SubIndexSearcher::adaptive)):
/// walk forward from every start of a maximal run of V_0; block n must start
/// right after block n − 1 with a segment in V_n whose predecessor is not in
/// V_n, and runs as far as the codes stay in V_n.
pub fn adaptive(docs: &[(DocId, &[u32])], q: &[CodeSet]) -> Vec<ScanHit> {
    let mut out = Vec::new();
    if q.is_empty() {
        return out;
    }
    for &(doc, w) in docs {
        'start: for k in 0..w.len() {
            if !q[0].contains(w[k]) || (k > 0 && q[0].contains(w[k - 1])) {
                continue;
            }
            let mut pos = k;
            let mut last = k;
            for (n, set) in q.iter().enumerate() {
                if pos >= w.len() || !set.contains(w[pos]) {
                    continue 'start;
                }
                if n > 0 && set.contains(w[pos - 1]) {
                    continue 'start;
                }
                let mut end = pos;
                while end + 1 < w.len() && set.contains(w[end + 1]) {
                    end += 1;
                }
                last = end;
                pos = end + 1;
            }
            out.push((doc, k as u32, last as u32));
        }
    }
    out.sort_unstable();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eq_1_8_walk_example_has_hits_3_and_7() {
        // w = F²[D_walk] of Eq. (1.4) with (F^r, F^l) → F^r + 2 F^l
        let w = [3, 2, 3, 1, 3, 2, 3, 1, 3, 2];
        assert_eq!(exact(&[(0, &w)], &[1, 3, 2]), vec![(0, 3, 5), (0, 7, 9)]);
        // F^r only (Fig. 16 (a)): fuzzy on bit 0
        let r = |b| CodeSet::pattern(1, b);
        assert_eq!(fuzzy(&[(0, &w)], &[r(0), r(1)]), vec![(0, 1, 2), (0, 5, 6)]);
        // adaptive on F^r = 1,0,1,1,1,0,1,1,1,0: the runs 1 | 0 | 1 1 1 merge
        let hits = adaptive(&[(0, &w)], &[r(1), r(0), r(1)]);
        assert_eq!(hits, vec![(0, 0, 4), (0, 2, 8)]);
    }

    #[test]
    fn mismatch_allows_k_failures_inside_documents() {
        let w = [0u32, 1, 2, 3];
        let q: Vec<CodeSet> = [0, 9, 2].map(CodeSet::single).to_vec();
        assert_eq!(mismatch(&[(5, &w)], &q, 0), vec![]);
        assert_eq!(mismatch(&[(5, &w)], &q, 1), vec![(5, 0, 2)]);
        // window 1..=3 = (1, 2, 3) fails at all three positions
        assert_eq!(mismatch(&[(5, &w)], &q, 2), vec![(5, 0, 2)]);
        assert_eq!(mismatch(&[(5, &w[..2])], &q, 2), vec![]);
    }
}
