//! The engine's view of the inverted-list index: kept in memory, persisted
//! in the store one record per document (written in the transaction that
//! stores its motion, so persisting an upload costs the same at any store
//! size), rebuilt from the stored feature matrices when the records are
//! missing or out of step with the catalogue, and queried by example or by
//! an explicit feature progression on published snapshots.
//!
//! Index documents are named by motion id, so the mapping between the two
//! lives in the index itself.
//!
//! Writers (upload, delete) change the index under a mutex that does not
//! poison. After every committed change a snapshot ([`Snapshot`]) is built
//! on the CPU pool and published atomically (`Engine::publish`, an
//! `ArcSwap`): queries load the published one and never build one or wait
//! on a writer.

use std::collections::HashMap;
use std::sync::Arc;

use super::range::FrameRange;
use super::{faults, Engine, Error, Reason};
use crate::cancel::{Cancel, Cancelled};
use crate::features::{decimated_span, FeatureMatrix};
use crate::index::rank::dtw_score_with_cancel;
use crate::index::{
    DocId, DtwRerank, FeatureMask, IndexHit, Mode, MotionIndex, PartialVector, Query, QueryPlan,
    Searcher,
};
use crate::store::StoreError;
use crate::templates::matching::CELLS_PER_CHECK;

impl From<Cancelled> for Error {
    fn from(c: Cancelled) -> Error {
        Error::Cancelled(c.to_string())
    }
}

/// The whole index as one value (format 2; removed once its documents are
/// records of their own).
const INDEX_KEY: &str = "index";

/// The publisher's pause after a snapshot build, in build times: building
/// takes at most 1 / (1 + this) of a core during a bulk ingest.
pub const PUBLISH_PAUSE_FACTOR: u32 = 3;

/// The longest pause of the publisher between two builds.
pub const MAX_PUBLISH_PAUSE: std::time::Duration = std::time::Duration::from_secs(2);

/// The writer side of the index: changed under its mutex by the catalogue
/// writers (upload, delete), never read by queries.
pub(super) struct IndexState {
    index: MotionIndex,
    /// Motion id → index document.
    doc_of: HashMap<String, DocId>,
    /// Motion id → display name, so hits need no store look-up.
    names: HashMap<String, String>,
    /// Changes so far; a snapshot is up to date when it has this number.
    generation: u64,
    /// Which index this is: a new one (opened, rebuilt) gets a new epoch,
    /// and a snapshot of another epoch is built anew rather than updated.
    pub(super) epoch: u64,
}

/// The epochs handed out ([`IndexState::epoch`]).
static EPOCHS: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);

impl IndexState {
    fn from_index(index: MotionIndex, names: HashMap<String, String>) -> IndexState {
        let doc_of = index
            .documents()
            .iter()
            .map(|(d, info)| (info.name.clone(), *d))
            .collect();
        IndexState {
            index,
            doc_of,
            names,
            generation: 1,
            epoch: EPOCHS.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// Continues the generations of `before` (an index state this one
    /// replaces), so that those waiting for a snapshot wait for this one.
    pub(super) fn succeeding(mut self, before: &IndexState) -> IndexState {
        self.generation = before.generation + 1;
        self
    }

    /// The query snapshot of this state, built anew.
    pub(super) fn snapshot(&self) -> Snapshot {
        Snapshot {
            searcher: Arc::new(self.index.searcher()),
            names: Arc::new(self.names.clone()),
            doc_of: Arc::new(self.doc_of.clone()),
            generation: self.generation,
            epoch: self.epoch,
        }
    }
}

/// What queries read: an immutable snapshot of the index, published
/// atomically after every committed change (`Engine::publish`); a query
/// sees one snapshot from start to end, never a mix of two.
#[derive(Clone)]
pub struct Snapshot {
    /// The query structures.
    pub searcher: Arc<Searcher>,
    /// Motion id → display name.
    pub names: Arc<HashMap<String, String>>,
    /// Motion id → index document.
    pub doc_of: Arc<HashMap<String, DocId>>,
    /// The generation of the writer's index state it shows (it counts
    /// committed changes).
    pub generation: u64,
    /// The epoch of that index state (a new index, opened or rebuilt, has a
    /// new one): snapshots of one epoch give a document id to one document
    /// only.
    pub epoch: u64,
}

/// The index of a store: from its document records when they agree with
/// the catalogue, else rebuilt from the stored feature matrices (format 2
/// stores, a crash between the two, damaged records), and the records
/// rewritten. `rebuild` forces the second path (after `reindex`).
pub(super) fn open_index(store: &crate::store::Store, rebuild: bool) -> Result<IndexState, Error> {
    let t0 = std::time::Instant::now();
    let motions = store.motions()?;
    let names: HashMap<String, String> = motions
        .iter()
        .map(|m| (m.id.clone(), m.name.clone()))
        .collect();
    if !rebuild {
        match index_from_docs(store, &names) {
            Ok(index) => {
                let state = IndexState::from_index(index, names);
                tracing::info!(
                    motions = state.doc_of.len(),
                    ms = t0.elapsed().as_millis() as u64,
                    "index opened from its document records"
                );
                return Ok(state);
            }
            Err(why) => tracing::warn!(%why, "rebuilding the index from the feature matrices"),
        }
    }
    let mut index = MotionIndex::standard();
    let mut docs = Vec::with_capacity(motions.len());
    for m in &motions {
        let f = store
            .features(&m.id)?
            .ok_or_else(|| StoreError::Corrupt(format!("motion {} has no features", m.id)))?;
        let doc = index
            .add_motion(&m.id, &f.into_matrix())
            .map_err(|e| Error::Internal(e.to_string()))?;
        docs.push((m.id.clone(), index.document_bytes(doc).expect("just added")));
    }
    store.replace_index_docs(&docs)?;
    if store.meta(INDEX_KEY)?.is_some() {
        store.remove_meta(INDEX_KEY)?;
    }
    tracing::info!(
        motions = docs.len(),
        ms = t0.elapsed().as_millis() as u64,
        "index rebuilt from the feature matrices"
    );
    Ok(IndexState::from_index(index, names))
}

/// The index from the store's document records, in document order; an
/// error when they do not match the catalogue one to one.
fn index_from_docs(
    store: &crate::store::Store,
    names: &HashMap<String, String>,
) -> Result<MotionIndex, String> {
    let mut docs: Vec<(DocId, String, Vec<u8>)> = Vec::new();
    for (id, bytes) in store.index_docs().map_err(|e| e.to_string())? {
        let doc = MotionIndex::document_id(&bytes).map_err(|e| format!("motion {id}: {e}"))?;
        docs.push((doc, id, bytes));
    }
    if docs.len() != names.len() || docs.iter().any(|(_, id, _)| !names.contains_key(id)) {
        return Err(format!(
            "{} index documents for {} motions",
            docs.len(),
            names.len()
        ));
    }
    docs.sort_unstable_by_key(|d| d.0);
    let mut index = MotionIndex::standard();
    for (_, id, bytes) in &docs {
        index
            .insert_document(id, bytes)
            .map_err(|e| format!("motion {id}: {e}"))?;
    }
    Ok(index)
}

/// What the example of a query is.
#[derive(Debug, Clone)]
pub enum Example {
    /// A stored motion, native frames `from..=to` (whole motion when `None`).
    Stored {
        /// The motion.
        motion_id: String,
        /// First native frame.
        from: Option<usize>,
        /// Last native frame (inclusive).
        to: Option<usize>,
    },
    /// An uploaded clip's native-rate features, frames `from..=to`.
    Clip {
        /// Its feature matrix.
        features: FeatureMatrix,
        /// First native frame.
        from: Option<usize>,
        /// Last native frame (inclusive).
        to: Option<usize>,
    },
}

/// A query as the engine takes it.
#[derive(Debug, Clone)]
pub struct QueryRequest {
    /// By example, or `None` for an explicit progression.
    pub example: Option<Example>,
    /// The explicit progression (partial feature vectors), when no example.
    pub progression: Vec<PartialVector>,
    /// The features compared.
    pub mask: FeatureMask,
    /// Exact, fuzzy, adaptive or k-mismatch.
    pub mode: Mode,
    /// Re-rank by frame-level DTW on the selected features.
    pub dtw_rerank: bool,
    /// Most hits returned (best first).
    pub limit: usize,
}

/// One hit of a query.
#[derive(Debug, Clone, serde::Serialize)]
pub struct QueryHit {
    /// The motion.
    pub motion_id: String,
    /// Its name.
    pub name: String,
    /// First frame at the motion's native rate.
    pub start_frame: u32,
    /// Last frame (inclusive) at the native rate.
    pub end_frame: u32,
    /// Start time in seconds.
    pub start_s: f64,
    /// End time in seconds (end of the last frame).
    pub end_s: f64,
    /// Score: higher is better (segment-length agreement, or 1 − DTW cost).
    pub score: f64,
}

/// The answer to a query.
#[derive(Debug, Clone, serde::Serialize)]
pub struct QueryResult {
    /// Hits, best first, at most `limit`.
    pub hits: Vec<QueryHit>,
    /// Hits before the limit.
    pub n_hits: usize,
    /// Server-side time in microseconds.
    pub took_us: u64,
}

/// Candidate segment ids up to which a query counts as small: its search
/// then takes well under 0.1 ms (each candidate is verified by a few O(1)
/// look-ups), so the server runs it on the async worker that received it
/// instead of paying two thread hand-offs to the CPU pool.
pub const SMALL_QUERY_CANDIDATES: usize = 8192;

/// A query ready to run on a snapshot of the index ([`Engine::prepare_query`]).
pub struct PreparedQuery {
    searcher: Arc<Searcher>,
    names: Arc<HashMap<String, String>>,
    query: Query,
    limit: usize,
    t0: std::time::Instant,
}

impl PreparedQuery {
    /// The segment ids the search starts from: per sub-index part, the
    /// smallest fuzzy list (k + 1 smallest for k mismatches), summed. The
    /// work of every hit algorithm is proportional to it (§6.3–6.5).
    pub fn candidates(&self) -> usize {
        let k = match self.query.mode {
            Mode::Mismatch { k } => k,
            _ => 0,
        };
        self.query
            .parts
            .iter()
            .map(|part| {
                let Some(s) = self.searcher.part(part.sub_index) else {
                    return 0;
                };
                let mut sizes: Vec<usize> = part
                    .query
                    .positions()
                    .iter()
                    .map(|set| s.fuzzy_list_len(set))
                    .collect();
                sizes.sort_unstable();
                sizes.iter().take(k + 1).sum::<usize>()
            })
            .sum()
    }

    /// Small enough to run on an async worker: at most
    /// [`SMALL_QUERY_CANDIDATES`] candidates and no DTW re-ranking.
    pub fn is_small(&self) -> bool {
        self.query.rerank.is_none() && self.candidates() <= SMALL_QUERY_CANDIDATES
    }
}

impl Engine {
    /// The writer side of the index; a panic while it was held leaves it
    /// as it was (parking_lot locks do not poison).
    pub(super) fn write_index(&self) -> parking_lot::MutexGuard<'_, IndexState> {
        self.index.lock()
    }

    /// Adds motions just committed to the index, under the ids their
    /// records were written with (see [`Engine::index_documents`]).
    pub(super) fn index_documents(
        &self,
        st: &mut IndexState,
        motions: &[(&str, &str, &FeatureMatrix)],
    ) -> Result<Vec<(DocId, Vec<u8>)>, Error> {
        let mut out = Vec::with_capacity(motions.len());
        for (id, _, f) in motions {
            let doc = st.index.add_motion(id, f).map_err(|e| {
                for (d, _) in &out {
                    st.index.remove(*d);
                }
                Error::Internal(e.to_string())
            })?;
            out.push((doc, st.index.document_bytes(doc).expect("just added")));
        }
        Ok(out)
    }

    /// Ends [`Engine::index_documents`]: `committed` tells per motion
    /// whether its store commit happened. The others' documents are taken
    /// out again; the index is marked changed.
    pub(super) fn index_commit(
        &self,
        st: &mut IndexState,
        motions: &[(&str, &str, &FeatureMatrix)],
        docs: &[(DocId, Vec<u8>)],
        committed: &[bool],
    ) {
        for (((id, name, _), (doc, _)), &ok) in motions.iter().zip(docs).zip(committed) {
            if ok {
                st.doc_of.insert(id.to_string(), *doc);
                st.names.insert(id.to_string(), name.to_string());
            } else {
                st.index.remove(*doc);
            }
        }
        st.generation += 1;
    }

    /// Whether a motion is in the index.
    pub(super) fn is_indexed(&self, motion_id: &str) -> bool {
        self.write_index().doc_of.contains_key(motion_id)
    }

    /// Adds a stored motion to the index, with its document record (a task
    /// resumed after a crash, the rebuild path).
    pub(super) fn index_add(
        &self,
        motion_id: &str,
        name: &str,
        features: &FeatureMatrix,
    ) -> Result<(), Error> {
        {
            let mut st = self.write_index();
            if st.doc_of.contains_key(motion_id) {
                return Ok(());
            }
            let m = [(motion_id, name, features)];
            let docs = self.index_documents(&mut st, &m)?;
            let ok = self
                .store
                .put_index_doc(motion_id, &docs[0].1)
                .map_err(Error::from);
            self.index_commit(&mut st, &m, &docs, &[ok.is_ok()]);
            ok?;
        }
        self.changed();
        Ok(())
    }

    /// Drops a motion from the index (its record went with the motion's
    /// transaction).
    pub(super) fn index_remove(&self, motion_id: &str) {
        {
            let mut st = self.write_index();
            let Some(doc) = st.doc_of.remove(motion_id) else {
                return;
            };
            st.index.remove(doc);
            st.names.remove(motion_id);
            st.generation += 1;
        }
        self.changed();
    }

    /// Gives an indexed motion a new display name (hits carry it).
    pub(super) fn index_rename(&self, motion_id: &str, name: &str) {
        {
            let mut st = self.write_index();
            if !st.doc_of.contains_key(motion_id) {
                return;
            }
            st.names.insert(motion_id.to_string(), name.to_string());
            st.generation += 1;
        }
        self.changed();
    }

    /// Builds and publishes the snapshot of the current index state unless
    /// the published one is up to date (CPU work). Under the writer lock it
    /// only takes what changed since the published snapshot
    /// ([`MotionIndex::delta_since`]: the documents removed, the documents
    /// added with their segments) and the name tables; the new snapshot is
    /// then built from the published one outside the lock
    /// ([`Searcher::updated`]), so writers wait for neither. A new index
    /// (opened, rebuilt: another epoch), or a change the update cannot
    /// apply, is built anew from a copy of the index taken under the lock.
    /// Queries never wait: they go on with the snapshot published before.
    pub(super) fn publish(&self) {
        let t0 = std::time::Instant::now();
        // one publisher at a time, so that snapshots are published in
        // generation order
        let _publishing = self.publishing.lock();
        let old = self.published.load_full();
        enum Work {
            Update(crate::index::IndexDelta),
            Build(Box<MotionIndex>),
        }
        let take = |update: bool| {
            let st = self.write_index();
            if old.generation == st.generation {
                return None;
            }
            faults::hit("index.write_locked");
            let delta = (update && old.epoch == st.epoch)
                .then(|| st.index.delta_since(&old.searcher))
                .flatten();
            let work = match delta {
                Some(d) => Work::Update(d),
                None => Work::Build(Box::new(st.index.clone())),
            };
            let names = Arc::new(st.names.clone());
            let doc_of = Arc::new(st.doc_of.clone());
            Some((work, names, doc_of, st.generation, st.epoch))
        };
        let Some((mut work, mut names, mut doc_of, mut generation, mut epoch)) = take(true) else {
            return;
        };
        let locked_ms = t0.elapsed().as_secs_f64() * 1e3;
        let (searcher, how) = loop {
            match work {
                Work::Update(delta) => match old.searcher.updated(&delta) {
                    Some(s) => {
                        let how = format!("+{} -{}", delta.n_added(), delta.n_removed());
                        break (s, how);
                    }
                    None => match take(false) {
                        Some(t) => (work, names, doc_of, generation, epoch) = t,
                        None => return,
                    },
                },
                Work::Build(index) => break (index.searcher(), "built anew".to_string()),
            }
        };
        let docs = searcher.documents().len();
        self.published.store(Arc::new(Snapshot {
            searcher: Arc::new(searcher),
            names,
            doc_of,
            generation,
            epoch,
        }));
        self.published_gen.send_replace(generation);
        tracing::debug!(
            generation,
            motions = docs,
            change = %how,
            locked_ms,
            ms = t0.elapsed().as_secs_f64() * 1e3,
            "snapshot published"
        );
    }

    /// Says the index changed: the publisher builds a new snapshot soon
    /// (at once when there is no publisher, outside a runtime).
    pub(super) fn changed(&self) {
        if self
            .publisher_running
            .load(std::sync::atomic::Ordering::SeqCst)
        {
            self.publisher.notify_one();
        } else {
            self.publish();
        }
    }

    /// Starts the publisher: after each change it builds the snapshot on
    /// the CPU pool, then pauses [`PUBLISH_PAUSE_FACTOR`] times the build's
    /// time (at most [`MAX_PUBLISH_PAUSE`]) so that during a bulk ingest
    /// building snapshots takes a bounded share of the CPU while changes
    /// coalesce. Needs a tokio runtime; without one, [`Engine::changed`]
    /// publishes at once.
    pub(super) fn start_publisher(self: &Arc<Self>) {
        if tokio::runtime::Handle::try_current().is_err() {
            return;
        }
        self.publisher_running
            .store(true, std::sync::atomic::Ordering::SeqCst);
        let notify = self.publisher.clone();
        let weak = Arc::downgrade(self);
        tokio::spawn(async move {
            loop {
                notify.notified().await;
                let Some(engine) = weak.upgrade() else {
                    return;
                };
                let t0 = std::time::Instant::now();
                let e = engine.clone();
                if let Err(err) = engine.cpu(move || e.publish()).await {
                    // Tried again after the pause: tasks wait for it.
                    tracing::error!(error = %err, "building a snapshot failed; trying again");
                    notify.notify_one();
                }
                drop(engine);
                let pause = (t0.elapsed() * PUBLISH_PAUSE_FACTOR).min(MAX_PUBLISH_PAUSE);
                tokio::time::sleep(pause).await;
            }
        });
    }

    /// The current query snapshot.
    pub fn snapshot(&self) -> Arc<Snapshot> {
        self.published.load_full()
    }

    /// The current query snapshot's searcher.
    pub fn searcher(&self) -> Arc<Searcher> {
        self.snapshot().searcher.clone()
    }

    /// The index generation now (a snapshot of it is published soon).
    pub(super) fn index_generation(&self) -> u64 {
        self.write_index().generation
    }

    /// Waits until a snapshot of at least `generation` is published.
    pub(super) async fn wait_published(&self, generation: u64) {
        let mut rx = self.published_gen.subscribe();
        let _ = rx.wait_for(|&g| g >= generation).await;
    }

    /// Answers a query (CPU work: call from the pool, or see
    /// [`Engine::prepare_query`]).
    pub fn query(&self, q: &QueryRequest) -> Result<QueryResult, Error> {
        let p = self.prepare_query(q)?;
        self.run_query(p, &Cancel::never())
    }

    /// The first, cheap half of [`Engine::query`]: the example's 30 Hz rows
    /// (from the index for a stored motion) and the query on the current
    /// snapshot. [`PreparedQuery::is_small`] then tells whether running it
    /// is short enough for an async worker.
    pub fn prepare_query(&self, q: &QueryRequest) -> Result<PreparedQuery, Error> {
        let t0 = std::time::Instant::now();
        let snap = self.snapshot();
        let (searcher, names, doc_of) = (
            snap.searcher.clone(),
            snap.names.clone(),
            snap.doc_of.clone(),
        );
        let bad = |e: crate::index::QueryError| Error::BadRequest {
            reason: Reason::InvalidQuery,
            message: e.to_string(),
        };
        let layout = searcher.layout().to_vec();
        let (query, example_rows) = match &q.example {
            Some(ex) => {
                let rows = match ex {
                    Example::Stored {
                        motion_id,
                        from,
                        to,
                    } => match doc_of.get(motion_id) {
                        Some(&doc) => indexed_example(&searcher, doc, *from, *to)?,
                        // not in the snapshot (yet): from the store
                        None => example_rows_30hz(&self.features(motion_id, None)?, *from, *to)?,
                    },
                    Example::Clip { features, from, to } => {
                        example_rows_30hz(features, *from, *to)?
                    }
                };
                (
                    Query::from_example(&layout, &rows, q.mask, q.mode).map_err(bad)?,
                    Some(rows),
                )
            }
            None => (
                Query::explicit(&layout, &q.progression, q.mode).map_err(bad)?,
                None,
            ),
        };
        let query = match (q.dtw_rerank, example_rows) {
            (true, Some(rows)) => query.with_dtw_rerank(rows, q.mask),
            (true, None) => {
                return Err(Error::BadRequest {
                    reason: Reason::InvalidField,
                    message: "DTW re-ranking needs an example".into(),
                })
            }
            (false, _) => query,
        };
        Ok(PreparedQuery {
            searcher,
            names,
            query,
            limit: q.limit,
            t0,
        })
    }

    /// The second half of [`Engine::query`]: the search and the hits. DTW
    /// re-ranking checks `cancel` between hits and blocks of cells, and is
    /// refused beyond `limits.max_dp_cells` before it starts.
    pub fn run_query(&self, p: PreparedQuery, cancel: &Cancel) -> Result<QueryResult, Error> {
        let PreparedQuery {
            searcher,
            names,
            query,
            limit,
            t0,
        } = p;
        let bad = |e: crate::index::QueryError| Error::BadRequest {
            reason: Reason::InvalidQuery,
            message: e.to_string(),
        };
        cancel.check()?;
        let (hits, n_hits) = match &query.rerank {
            None => searcher.search_top(&query, limit).map_err(bad)?,
            Some(r) => {
                let hits = searcher.matches(&query, QueryPlan::Auto).map_err(bad)?;
                self.rerank_top(&searcher, hits, r, limit, cancel)?
            }
        };
        let docs = searcher.documents();
        let hits = hits
            .iter()
            .filter_map(|h| {
                let d = docs.get(&h.doc)?;
                let name = names.get(&d.name).cloned().unwrap_or_default();
                Some(QueryHit {
                    motion_id: d.name.clone(),
                    name,
                    start_frame: h.native_start_frame,
                    end_frame: h.native_end_frame,
                    start_s: h.native_start_frame as f64 / d.fps,
                    end_s: (h.native_end_frame as f64 + 1.0) / d.fps,
                    score: h.score,
                })
            })
            .collect();
        let took_us = t0.elapsed().as_micros() as u64;
        self.metrics.query(took_us);
        Ok(QueryResult {
            hits,
            n_hits,
            took_us,
        })
    }
}

impl Engine {
    /// DTW re-ranking of `hits` ([`rerank`]), refused beyond
    /// `limits.max_dp_cells` (example frames × hit frames, summed) before
    /// any DTW runs.
    fn rerank_top(
        &self,
        searcher: &Searcher,
        hits: Vec<IndexHit>,
        r: &DtwRerank,
        limit: usize,
        cancel: &Cancel,
    ) -> Result<(Vec<IndexHit>, usize), Error> {
        let frames: u64 = hits
            .iter()
            .map(|h| u64::from(h.end_frame.saturating_sub(h.start_frame)) + 1)
            .sum();
        let cells = frames.saturating_mul(r.rows.len() as u64);
        self.check_dp_cells(
            cells,
            &format!(
                "DTW re-ranking of {} hits ({frames} frames) against a {}-frame example",
                hits.len(),
                r.rows.len()
            ),
        )?;
        Ok(rerank(searcher, hits, r, limit, cancel)?)
    }

    /// `Err(LimitExceeded)` naming `limits.max_dp_cells` when `cells` DP
    /// cells are more than one request may compute.
    pub(super) fn check_dp_cells(&self, cells: u64, what: &str) -> Result<(), Error> {
        let max = self.config.limits.max_dp_cells;
        if cells > max {
            return Err(Error::LimitExceeded {
                limit: "limits.max_dp_cells",
                message: format!(
                    "{what} needs {cells} DTW cells, more than the {max} one request may compute"
                ),
            });
        }
        Ok(())
    }
}

/// DTW re-ranking of `hits` (the unranked [`Searcher::matches`] of a query
/// with `r`) and the `limit` best, with native frame ranges: the same hits
/// in the same order as [`Searcher::search_top`], checking `cancel` between
/// blocks of cells. Also returns the number of hits before the limit.
fn rerank(
    searcher: &Searcher,
    mut hits: Vec<IndexHit>,
    r: &DtwRerank,
    limit: usize,
    cancel: &Cancel,
) -> Result<(Vec<IndexHit>, usize), Cancelled> {
    use rayon::prelude::*;
    let score = |h: &mut IndexHit, every: &mut crate::cancel::Every<'_>| {
        let rows = searcher.frame_rows(h.doc, h.start_frame, h.end_frame);
        h.score = dtw_score_with_cancel(&r.rows, &rows, r.mask, every)?;
        Ok::<(), Cancelled>(())
    };
    let budget = CELLS_PER_CHECK as u64;
    cancel.check()?;
    if hits.len() > 32 {
        hits.par_iter_mut()
            .try_for_each_init(|| cancel.every(budget), |e, h| score(h, e))?;
    } else {
        let mut e = cancel.every(budget);
        for h in &mut hits {
            score(h, &mut e)?;
        }
    }
    let total = hits.len();
    keep_best(&mut hits, limit, |h| {
        rank_key(h.score, h.doc, h.start_frame, h.end_frame)
    });
    let docs = searcher.documents();
    for h in &mut hits {
        if let Some(d) = docs.get(&h.doc) {
            (h.native_start_frame, h.native_end_frame) = d.native_range(h.start_frame, h.end_frame);
        }
    }
    Ok((hits, total))
}

/// The rank order of hits (as the index's `search_top`): score descending,
/// then document, start and end frame.
fn rank_key(score: f64, doc: DocId, start: u32, end: u32) -> (u64, DocId, u32, u32) {
    (u64::MAX - score.max(0.0).to_bits(), doc, start, end)
}

/// Keeps the `limit` smallest of `v` by `key`, sorted.
fn keep_best<T, K: Ord>(v: &mut Vec<T>, limit: usize, key: impl Fn(&T) -> K + Copy) {
    if limit < v.len() {
        v.select_nth_unstable_by_key(limit, key);
        v.truncate(limit);
    }
    v.sort_unstable_by_key(key);
}

/// The native frame range `from..=to` (defaults: the whole example) of an
/// example of `n` frames at `fps`, checked ([`FrameRange::resolve`]).
fn native_range(
    from: Option<usize>,
    to: Option<usize>,
    n: usize,
    fps: f64,
) -> Result<(usize, usize), Error> {
    FrameRange::frames(from, to).resolve("the example", n, fps)
}

/// The 30 Hz rows of an example's native frames `from..=to`, decimated in
/// the phase the index uses for documents (§5.2): 30 Hz frame t is native
/// frame t · step, and the example is the 30 Hz frames whose native frame
/// lies in the range (at least one). A stored motion used as its own
/// example therefore matches its own index segments exactly.
fn example_rows_30hz(
    fm: &FeatureMatrix,
    from: Option<usize>,
    to: Option<usize>,
) -> Result<Vec<u64>, Error> {
    let (from, to) = native_range(from, to, fm.n_frames(), fm.fps())?;
    Ok(fm.decimated_rows(from, to, 30.0))
}

/// [`example_rows_30hz`] for an indexed motion, read from the index's own
/// segments (no store read, no decoding).
fn indexed_example(
    searcher: &Searcher,
    doc: DocId,
    from: Option<usize>,
    to: Option<usize>,
) -> Result<Vec<u64>, Error> {
    let info = searcher
        .documents()
        .get(&doc)
        .ok_or_else(|| Error::Internal(format!("index document {doc} is missing")))?;
    let (from, to) = native_range(from, to, info.n_frames as usize, info.fps)?;
    let (first, last) = decimated_span(from, to, info.step as usize);
    Ok(searcher.frame_rows(doc, first as u32, last as u32))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::FeatureSet;

    /// `n` rows of `mask` bits, a new xorshift value every `run` frames (so
    /// segments are longer than one frame).
    fn runs_of_random_rows(n: usize, run: usize, seed: u64, mask: u64) -> Vec<u64> {
        let mut x = seed;
        (0..n)
            .map(|t| {
                if t % run == 0 {
                    x ^= x << 13;
                    x ^= x >> 7;
                    x ^= x << 17;
                }
                x & mask
            })
            .collect()
    }

    #[test]
    fn candidates_are_the_smallest_fuzzy_list_counted_by_a_scan() {
        let set = FeatureSet::standard();
        // few distinct lower-body codes, so lists are long
        let rows = runs_of_random_rows(
            3000,
            5,
            0x2545_f491_4f6c_dd1d,
            set.mask() & !(0xff0u64 << 14),
        );
        let fm = FeatureMatrix::from_rows(30.0, rows.clone(), set.mask(), set.mirror_permutation());
        let mut index = MotionIndex::standard();
        index.add_motion("m", &fm).unwrap();
        let searcher = Arc::new(index.searcher());
        let legs = FeatureMask::parse("lower").unwrap();
        for (mode, k) in [
            (Mode::Exact, 0),
            (Mode::Fuzzy, 0),
            (Mode::Mismatch { k: 1 }, 1),
        ] {
            let query =
                Query::from_example(searcher.layout(), &rows[100..160], legs, mode).unwrap();
            let p = PreparedQuery {
                searcher: searcher.clone(),
                names: Arc::new(HashMap::new()),
                query,
                limit: 10,
                t0: std::time::Instant::now(),
            };
            // brute force: per position, the segments whose code is in its set
            let mut want = 0;
            for part in &p.query.parts {
                let seqs: Vec<(u32, Vec<u32>)> = index.parts()[part.sub_index]
                    .documents()
                    .map(|(d, e)| (d, crate::segment::feature_sequence(&e.segments)))
                    .collect();
                let mut sizes: Vec<usize> = part
                    .query
                    .positions()
                    .iter()
                    .map(|set| {
                        seqs.iter()
                            .flat_map(|(_, w)| w)
                            .filter(|&&c| set.contains(c))
                            .count()
                    })
                    .collect();
                sizes.sort_unstable();
                want += sizes.iter().take(k + 1).sum::<usize>();
            }
            assert_eq!(p.candidates(), want, "{mode:?}");
            assert_eq!(p.is_small(), want <= SMALL_QUERY_CANDIDATES);
        }
    }

    #[test]
    fn cancellable_reranking_equals_the_index_reranking() {
        let set = FeatureSet::standard();
        let rows = runs_of_random_rows(2000, 4, 0x1234_5678_9abc_def1, set.mask() & 0xff_c000);
        let fm = FeatureMatrix::from_rows(30.0, rows.clone(), set.mask(), set.mirror_permutation());
        let mut index = MotionIndex::standard();
        index.add_motion("a", &fm).unwrap();
        index.add_motion("b", &fm.frames(500, 1999)).unwrap();
        let searcher = index.searcher();
        let legs = FeatureMask::parse("lower").unwrap();
        for (from, len) in [(100, 12), (640, 30), (1500, 5)] {
            let q = Query::from_example(
                searcher.layout(),
                &rows[from..from + len],
                legs,
                Mode::Fuzzy,
            )
            .unwrap()
            .with_dtw_rerank(rows[from..from + len].to_vec(), legs);
            let r = q.rerank.clone().unwrap();
            let live = Cancel::new();
            for limit in [1, 5, 1000] {
                let want = searcher.search_top(&q, limit).unwrap();
                let hits = searcher.matches(&q, QueryPlan::Auto).unwrap();
                assert!(want.1 > 0);
                let got = rerank(&searcher, hits, &r, limit, &live).unwrap();
                assert_eq!(got, want, "example {from}+{len}, limit {limit}");
            }
            live.cancel();
            let hits = searcher.matches(&q, QueryPlan::Auto).unwrap();
            assert!(rerank(&searcher, hits, &r, 5, &live).is_err());
        }
    }

    #[test]
    fn indexed_examples_equal_the_decimated_feature_rows() {
        let set = FeatureSet::standard();
        let rows = runs_of_random_rows(997, 7, 0x9e37_79b9_7f4a_7c15, set.mask());
        for fps in [120.0, 100.0, 30.0, 25.0] {
            let fm =
                FeatureMatrix::from_rows(fps, rows.clone(), set.mask(), set.mirror_permutation());
            let mut index = MotionIndex::standard();
            let doc = index.add_motion("m", &fm).unwrap();
            let s = index.searcher();
            for (from, to) in [
                (None, None),
                (Some(0), Some(0)),
                (Some(5), Some(6)),
                (Some(13), Some(400)),
                (Some(996), None),
            ] {
                let a = indexed_example(&s, doc, from, to).unwrap();
                let b = example_rows_30hz(&fm, from, to).unwrap();
                assert_eq!(a, b, "fps {fps}, {from:?}..={to:?}");
                assert!(!a.is_empty());
            }
            for (from, to) in [(Some(10), Some(9)), (Some(0), Some(997))] {
                assert!(indexed_example(&s, doc, from, to).is_err());
                assert!(example_rows_30hz(&fm, from, to).is_err());
            }
        }
    }
}
