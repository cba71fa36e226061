//! The writer side: [`MotionIndex`], the documents and one
//! [`InvertedIndex`] per sub-index (standard layout: upper F1–F14, lower
//! F15–F26, mix F27–F39, §6.1), which adds, removes and compacts documents,
//! builds the query snapshot ([`MotionIndex::searcher`]) and says what
//! changed since one ([`MotionIndex::delta_since`]). The byte format is in
//! `codec.rs`; the query side in `searcher/`.

use std::collections::BTreeMap;

use crate::features::{FeatureMatrix, SubIndex};
use crate::segment::BitProjection;

use super::error::IndexError;
use super::searcher::{Searcher, SubIndexSearcher};
use super::DocId;

pub(super) mod lists;

use lists::{DocSegments, InvertedIndex};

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

/// What changed in a [`MotionIndex`] since a [`Searcher`] was built from
/// it ([`MotionIndex::delta_since`]): the documents taken out, and the
/// documents put in with their segment tables. It owns what it needs, so a
/// writer can take it under its lock and [`Searcher::updated`] can run
/// after the lock is released.
#[derive(Debug, Clone, PartialEq)]
pub struct IndexDelta {
    pub(in crate::index) removed: Vec<DocId>,
    pub(in crate::index) added: Vec<(DocId, DocInfo, Vec<DocSegments>)>,
    pub(in crate::index) id_spaces: Vec<u32>,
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
