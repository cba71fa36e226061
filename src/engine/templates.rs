//! Class motion templates in the store: learning from stored motion ranges,
//! editing, and matching (annotation, classification, retrieval) against
//! stored motions (paper §5.3–5.4, algorithms.md §7).
//!
//! Sizes are checked before anything is allocated or computed (`[limits]`,
//! answered 422 `limit_exceeded` naming the key): the length of each
//! example (`limits.max_example_s`) and their number
//! (`limits.max_examples_per_template`), the columns of a template given as
//! JSON ([`Engine::max_template_columns`]), and the DTW cells of a request
//! (`limits.max_dp_cells`: template columns × frames, summed over templates
//! and motions; for learning, every pairwise alignment of every iteration).
//! The matching and learning loops check a [`Cancel`] token.
//!
//! Templates are served from memory (`TemplateCache`): every stored
//! template is decoded once (at open, or by the first request after a failed
//! write) into its record, its [`MotionTemplate`] and its [`Matcher`], and
//! published as an immutable snapshot. Requests take the current snapshot
//! (an `Arc` clone under a read lock held for that clone only) and never
//! decode JSON. Learning, editing and deleting write the store first and
//! publish the new snapshot before they return, under one writer lock that
//! also covers a (re)load, so a change is seen by every request that starts
//! after it returned; a request that took its snapshot before keeps it to
//! its end.
//!
//! Retrieval over the whole store reads the 30 Hz rows of indexed motions
//! from the index snapshot ([`Engine::searcher`]), which holds them segment
//! by segment: rebuilt from it and kept per motion (up to
//! `MAX_CACHED_ROWS`; after a change only the added motions' rows are
//! built, the others are taken from the rows kept before), they are the
//! rows the store's feature matrices decimate to, bit for bit. Only motions
//! the snapshot does not have yet (just stored) are read from the store.

use std::borrow::Cow;
use std::collections::{BTreeMap, HashMap};
use std::sync::Arc;

use serde::{Deserialize, Serialize};

use super::range::FrameRange;
use super::{Engine, Error, Reason};
use crate::cancel::Cancel;
use crate::features::FeatureMatrix;
use crate::index::{DocId, DocInfo, Searcher};
use crate::store::{now_s, sha256_hex, MotionRecord, StoreError};
use crate::templates::annotate::{
    annotate_classes, classify_with_cancel, open_set_label, Competition, NativeFrames,
};
use crate::templates::calibrate::{self, calibrate};
use crate::templates::matching::{extract_hits, DistanceCurve, MatchScratch};
use crate::templates::{
    learn_template_with_cancel, HitParams, LearnOptions, Matcher, MotionTemplate, TemplateError,
    TemplateJson, DEFAULT_DELTA, TEMPLATE_FPS,
};

/// A stored template.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TemplateRecord {
    /// Template id.
    pub id: String,
    /// Class name (the label hits carry).
    pub name: String,
    /// Quantisation threshold δ used for matching (default 0.1).
    pub delta: f64,
    /// The real-valued MT: `{"name", "features", "fps": 30, "matrix": [[f values] per column], "weights"}`.
    pub template: TemplateJson,
    /// The examples it was learnt from.
    pub examples: Vec<ExampleRef>,
    /// Seconds since the Unix epoch.
    pub created_at: u64,
    /// Why `template.calibration` is null (no negatives, one performer, an
    /// edit of the cells or δ), or null when the template is calibrated.
    /// Without a calibration the fixed τ = 0.1 applies.
    #[serde(default)]
    pub calibration_reason: Option<String>,
}

/// A range of a stored motion: native frames or seconds (not both for one
/// bound), the whole motion by default ([`FrameRange`] resolves it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExampleRef {
    /// The motion.
    pub motion_id: String,
    /// First native frame (default 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_frame: Option<usize>,
    /// Last native frame, inclusive (default: the last).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to_frame: Option<usize>,
    /// Or the start in seconds (≥ 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_s: Option<f64>,
    /// Or the end in seconds (≥ 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub to_s: Option<f64>,
}

impl ExampleRef {
    /// The whole of a motion.
    pub fn whole(motion_id: impl Into<String>) -> ExampleRef {
        ExampleRef::frames(motion_id, None, None)
    }

    /// Native frames `from..=to` of a motion.
    pub fn frames(
        motion_id: impl Into<String>,
        from_frame: Option<usize>,
        to_frame: Option<usize>,
    ) -> ExampleRef {
        ExampleRef {
            motion_id: motion_id.into(),
            from_frame,
            to_frame,
            from_s: None,
            to_s: None,
        }
    }

    /// Its range.
    pub fn range(&self) -> FrameRange {
        FrameRange {
            from_frame: self.from_frame,
            to_frame: self.to_frame,
            from_s: self.from_s,
            to_s: self.to_s,
        }
    }
}

/// One hit of a template in a motion.
#[derive(Debug, Clone, Serialize)]
pub struct TemplateHit {
    /// The class (template name).
    pub label: String,
    /// The template.
    pub template_id: String,
    /// The motion.
    pub motion_id: String,
    /// First frame at the motion's native rate.
    pub start_frame: usize,
    /// Last frame (inclusive) at the motion's native rate.
    pub end_frame: usize,
    /// Start in seconds (`start_frame` / fps).
    pub start_s: f64,
    /// End in seconds (the end of `end_frame`).
    pub end_s: f64,
    /// First frame at 30 Hz (an index into the Δ curves).
    pub start_frame_30: usize,
    /// Last frame (inclusive) at 30 Hz.
    pub end_frame_30: usize,
    /// Δ_C at the end frame (lower is better).
    pub cost: f64,
}

/// One class of a classification.
#[derive(Debug, Clone, Serialize)]
pub struct ClassRank {
    /// The class (template name).
    pub label: String,
    /// The template.
    pub template_id: String,
    /// min over the clip of Δ_C (null when the clip is shorter than any path).
    pub cost: Option<f64>,
    /// The threshold the class had to reach: the request's `tau`, else the
    /// template's τ_c (0.1 when uncalibrated).
    pub tau: f64,
}

/// A classification: the open-set label and the ranking of every class.
#[derive(Debug, Clone, Serialize)]
pub struct Classification {
    /// The lowest-cost class that reaches its own threshold, or null (none
    /// of these): no class reaches it, or (competitive) another class has
    /// a clearly lower cost.
    pub label: Option<String>,
    /// Its template, or null.
    pub template_id: Option<String>,
    /// Whether competition between classes decided (default true).
    pub competitive: bool,
    /// Every class, best (lowest cost) first.
    pub ranking: Vec<ClassRank>,
}

/// Δ curves and hits of one motion against several templates.
#[derive(Debug, Clone, Serialize)]
pub struct AnnotationResult {
    /// Frame rate of the curves (30 / step).
    pub fps: f64,
    /// Per class: Δ_C per (kept) frame; null where no path ends.
    pub curves: std::collections::BTreeMap<String, Vec<Option<f64>>>,
    /// The threshold of each class (the request's `tau`, else the
    /// template's τ_c, 0.1 when uncalibrated).
    pub taus: std::collections::BTreeMap<String, f64>,
    /// Whether hits were kept only where no other class has a clearly
    /// lower cost on an overlapping interval (default true).
    pub competitive: bool,
    /// Hits below their class's τ, by start frame.
    pub hits: Vec<TemplateHit>,
    /// A non-overlapping labelling (lowest cost first).
    pub segments: Vec<TemplateHit>,
}

fn invalid(message: impl Into<String>) -> Error {
    Error::BadRequest {
        reason: Reason::InvalidField,
        message: message.into(),
    }
}

fn template_err(e: TemplateError) -> Error {
    match e {
        TemplateError::Cancelled(c) => c.into(),
        e => invalid(e.to_string()),
    }
}

/// Frames of an `n`-frame range at `fps` after decimation to the template
/// rate ([`FeatureMatrix::decimate_to`]: every k-th frame, k = round(fps / 30) ≥ 1).
fn frames_30(n: usize, fps: f64) -> u64 {
    (n as u64).div_ceil(step_30(fps))
}

/// The decimation step k of [`frames_30`].
fn step_30(fps: f64) -> u64 {
    let k = (fps / TEMPLATE_FPS).round();
    if k.is_finite() && k >= 1.0 {
        k as u64
    } else {
        1
    }
}

/// Decimation to 30 Hz keeps up to 1.5 frames per 1/30 s (rates just
/// below 45 Hz keep every frame).
const MAX_FRAMES_PER_TEMPLATE_FRAME: f64 = 1.5;

/// [`Engine::max_template_columns`] for `limits.max_example_s` = `max_example_s`.
fn max_template_columns(max_example_s: f64) -> u64 {
    let c = max_example_s * TEMPLATE_FPS * MAX_FRAMES_PER_TEMPLATE_FRAME;
    // `as` saturates
    c.ceil() as u64
}

/// `Err(LimitExceeded)` when `t` is larger than [`max_template_columns`]
/// allows (checked before expanding).
fn check_template_size(t: &MotionTemplate, what: &str, max_example_s: f64) -> Result<(), Error> {
    let max = max_template_columns(max_example_s);
    let s = max_example_s;
    let too_big = |message: String| Error::LimitExceeded {
        limit: "limits.max_example_s",
        message,
    };
    if t.len() as u64 > max {
        return Err(too_big(format!(
            "{what} has {} columns, more than the {max} an example of {s} s can give",
            t.len()
        )));
    }
    let e = t.expanded_len();
    if e > 2 * max {
        return Err(too_big(format!(
            "{what} expands by its weights to {e} columns, more than the {} an example of {s} s can give",
            2 * max
        )));
    }
    Ok(())
}

/// A stored template decoded once and prepared for matching (what every
/// request decoded and built again before templates were kept in memory):
/// its record, its real-valued MT (checked against
/// [`Engine::max_template_columns`]) and the matcher of its quantisation.
#[derive(Debug)]
struct Prepared {
    rec: TemplateRecord,
    template: MotionTemplate,
    matcher: Matcher,
    /// Its own hit threshold (τ_c, or 0.1 without a calibration).
    tau: f64,
}

/// Why a stored record cannot be matched: the error a request that uses it
/// answers (kept as its parts, since [`Error`] is not `Clone`).
#[derive(Debug, Clone)]
enum Failure {
    /// Refused for this reason (`InvalidField`: the matrix is not a valid MT).
    BadRequest { reason: Reason, message: String },
    /// 422 `limit_exceeded` (larger than `limits.max_example_s` allows).
    LimitExceeded {
        limit: &'static str,
        message: String,
    },
}

impl Failure {
    fn of(e: Error) -> Failure {
        match e {
            Error::BadRequest { reason, message } => Failure::BadRequest { reason, message },
            Error::LimitExceeded { limit, message } => Failure::LimitExceeded { limit, message },
            other => Failure::BadRequest {
                reason: Reason::InvalidField,
                message: other.to_string(),
            },
        }
    }

    fn error(&self) -> Error {
        match self.clone() {
            Failure::BadRequest { reason, message } => Error::BadRequest { reason, message },
            Failure::LimitExceeded { limit, message } => Error::LimitExceeded { limit, message },
        }
    }
}

/// One stored template in a snapshot.
#[derive(Debug, Clone)]
enum Entry {
    Ready(Arc<Prepared>),
    /// The record decodes (and is listed) but cannot be matched.
    Unusable(Arc<(TemplateRecord, Failure)>),
}

impl Entry {
    /// Decodes and prepares a record as the store holds it (its JSON).
    /// `Err`: the serde message of JSON that does not decode.
    fn decode(bytes: &[u8], max_example_s: f64) -> Result<Entry, String> {
        let rec: TemplateRecord = serde_json::from_slice(bytes).map_err(|e| e.to_string())?;
        Ok(Entry::prepare(rec, max_example_s))
    }

    fn prepare(rec: TemplateRecord, max_example_s: f64) -> Entry {
        let t = match MotionTemplate::try_from(rec.template.clone())
            .map_err(template_err)
            .and_then(|t| {
                check_template_size(&t, &format!("template {}", rec.id), max_example_s)?;
                Ok(t)
            }) {
            Ok(t) => t,
            Err(e) => return Entry::Unusable(Arc::new((rec, Failure::of(e)))),
        };
        let matcher = Matcher::new(&t.quantize(rec.delta));
        Entry::Ready(Arc::new(Prepared {
            tau: rec.template.tau(rec.delta),
            rec,
            template: t,
            matcher,
        }))
    }

    fn record(&self) -> &TemplateRecord {
        match self {
            Entry::Ready(p) => &p.rec,
            Entry::Unusable(u) => &u.0,
        }
    }
}

/// Every stored template, decoded: an immutable snapshot (module docs).
#[derive(Debug)]
struct TemplateSnapshot {
    /// By id (the store's order).
    entries: BTreeMap<String, Entry>,
    /// The serde messages of stored records that do not decode, in store
    /// order (their ids are unknown: listing answers the first as the store
    /// path did; a look-up by id that misses asks the store).
    corrupt: Vec<String>,
    /// When every entry is ready: all of them in id order, with their
    /// matchers (what a request without `template_ids` matches).
    all: Option<(Vec<Arc<Prepared>>, Vec<Matcher>)>,
}

impl TemplateSnapshot {
    fn new(entries: BTreeMap<String, Entry>, corrupt: Vec<String>) -> TemplateSnapshot {
        let all = entries
            .values()
            .map(|e| match e {
                Entry::Ready(p) => Some(p.clone()),
                Entry::Unusable(_) => None,
            })
            .collect::<Option<Vec<_>>>()
            .filter(|_| corrupt.is_empty())
            .map(|ps| {
                let ms = ps.iter().map(|p| p.matcher.clone()).collect();
                (ps, ms)
            });
        TemplateSnapshot {
            entries,
            corrupt,
            all,
        }
    }

    /// Reads and decodes every stored template.
    fn load(store: &crate::store::Store, max_example_s: f64) -> Result<TemplateSnapshot, Error> {
        let mut entries = BTreeMap::new();
        let mut corrupt = Vec::new();
        for bytes in store.templates()? {
            match Entry::decode(&bytes, max_example_s) {
                Ok(e) => {
                    entries.insert(e.record().id.clone(), e);
                }
                Err(m) => corrupt.push(m),
            }
        }
        Ok(TemplateSnapshot::new(entries, corrupt))
    }
}

/// Most 30 Hz feature rows [`IndexedRows`] keeps (8 bytes each: 64 MiB,
/// about 78 hours of motion); the rows of further motions are rebuilt from
/// the index by each retrieval.
const MAX_CACHED_ROWS: usize = 8 << 20;

/// The 30 Hz feature rows of the motions of one index snapshot, by motion
/// id, built from its segments at the first whole-store retrieval after
/// the snapshot changed (the added motions only) rather than by every
/// retrieval.
#[derive(Debug)]
struct IndexedRows {
    /// The snapshot they come from (weak: an old snapshot is not kept
    /// alive, while its address cannot be reused).
    searcher: std::sync::Weak<Searcher>,
    /// Its index epoch: rows are taken over only within one epoch, where a
    /// document id names one document.
    epoch: u64,
    by_motion: HashMap<String, IndexedMotion>,
}

#[derive(Debug)]
struct IndexedMotion {
    doc: DocId,
    info: DocInfo,
    /// `None` beyond [`MAX_CACHED_ROWS`].
    rows: Option<Arc<Vec<u64>>>,
}

impl IndexedRows {
    /// The rows of `searcher`'s motions, of the first ones (by document)
    /// while they add up to at most `budget` rows. The rows of a document
    /// that `before` (the rows of an earlier snapshot) holds with the same
    /// information are taken from it, so after a change only the added
    /// documents' rows are built.
    fn of(
        searcher: &Arc<Searcher>,
        epoch: u64,
        mut budget: usize,
        before: Option<&IndexedRows>,
    ) -> IndexedRows {
        let before = before.filter(|b| b.epoch == epoch);
        use rayon::prelude::*;
        let docs: Vec<(DocId, &DocInfo, bool)> = searcher
            .documents()
            .iter()
            .map(|(&d, info)| {
                let n = info.n_frames_30 as usize;
                let keep = n <= budget;
                if keep {
                    budget -= n;
                }
                (d, info, keep)
            })
            .collect();
        let by_motion = docs
            .into_par_iter()
            .map(|(doc, info, keep)| {
                let kept = before
                    .and_then(|b| b.by_motion.get(&info.name))
                    .filter(|m| m.doc == doc && m.info == *info)
                    .and_then(|m| m.rows.clone());
                let rows = (keep && info.n_frames_30 > 0).then(|| {
                    kept.unwrap_or_else(|| {
                        Arc::new(searcher.frame_rows(doc, 0, info.n_frames_30 - 1))
                    })
                });
                let m = IndexedMotion {
                    doc,
                    info: info.clone(),
                    rows,
                };
                (info.name.clone(), m)
            })
            .collect();
        IndexedRows {
            searcher: Arc::downgrade(searcher),
            epoch,
            by_motion,
        }
    }

    fn is_of(&self, searcher: &Arc<Searcher>) -> bool {
        std::ptr::eq(self.searcher.as_ptr(), Arc::as_ptr(searcher))
    }
}

/// The templates in memory: the published snapshot and the lock of those
/// who change the stored templates or (re)load them (module docs); and the
/// rows of the indexed motions for whole-store retrieval.
#[derive(Debug)]
pub(super) struct TemplateCache {
    /// `None` before the first load and after a write whose effect on the
    /// store is unknown (the next request loads it again).
    current: parking_lot::RwLock<Option<Arc<TemplateSnapshot>>>,
    writer: parking_lot::Mutex<()>,
    /// Held only to take or replace the `Arc` (never while rows are built:
    /// building runs on the rayon pool, whose threads may pick up another
    /// retrieval meanwhile).
    rows: parking_lot::Mutex<Option<Arc<IndexedRows>>>,
}

/// Proof that [`TemplateCache::writer`] is held.
type Writing<'a> = parking_lot::MutexGuard<'a, ()>;

impl TemplateCache {
    /// The stored templates, decoded now (at open); on a store error the
    /// first request that needs them loads them.
    pub(super) fn open(store: &crate::store::Store, max_example_s: f64) -> TemplateCache {
        let current = match TemplateSnapshot::load(store, max_example_s) {
            Ok(s) => Some(Arc::new(s)),
            Err(e) => {
                tracing::warn!(error = %e, "templates not loaded at open; the first request that needs them loads them");
                None
            }
        };
        TemplateCache {
            current: parking_lot::RwLock::new(current),
            writer: parking_lot::Mutex::new(()),
            rows: parking_lot::Mutex::new(None),
        }
    }

    /// The rows of `searcher`'s motions, built now when those kept are of
    /// another snapshot (two retrievals racing after a change may both
    /// build them; the last one is kept).
    fn rows_of(&self, searcher: &Arc<Searcher>, epoch: u64) -> Arc<IndexedRows> {
        let before = self.rows.lock().clone();
        if let Some(r) = before.as_ref().filter(|r| r.is_of(searcher)) {
            return r.clone();
        }
        let r = Arc::new(IndexedRows::of(
            searcher,
            epoch,
            MAX_CACHED_ROWS,
            before.as_deref(),
        ));
        *self.rows.lock() = Some(r.clone());
        r
    }

    fn published(&self) -> Option<Arc<TemplateSnapshot>> {
        self.current.read().clone()
    }

    fn publish(&self, _w: &Writing<'_>, s: Option<TemplateSnapshot>) {
        *self.current.write() = s.map(Arc::new);
    }
}

/// The templates a request matches, borrowed from a snapshot: their records
/// and templates, and their matchers in the same order.
struct Chosen<'a> {
    preps: Vec<&'a Prepared>,
    matchers: Cow<'a, [Matcher]>,
}

impl Chosen<'_> {
    /// Σ over the templates of expanded columns × `frames`: the DP cells of
    /// matching them all against `frames` frames.
    fn cells(&self, frames: u64) -> u64 {
        self.preps
            .iter()
            .map(|p| p.template.expanded_len())
            .fold(0u64, u64::saturating_add)
            .saturating_mul(frames)
    }

    /// The first template of class `label` (a matcher's label).
    fn by_name(&self, label: &str) -> &TemplateRecord {
        self.preps
            .iter()
            .find(|p| p.rec.name == label)
            .map(|p| &p.rec)
            .expect("a matcher's label")
    }

    /// Each template's threshold: `tau` when given, else its own.
    fn taus(&self, tau: Option<f64>) -> Vec<f64> {
        self.preps.iter().map(|p| tau.unwrap_or(p.tau)).collect()
    }
}

impl Engine {
    /// Most columns of a template, and half the most columns of its
    /// weight-expanded form that matching runs on: what an example of
    /// `limits.max_example_s` seconds can give at the template rate
    /// (30 Hz, up to 1.5 × for rates just below 45 Hz that decimation keeps
    /// whole). Learnt templates stay within it; a template given as JSON
    /// beyond it is refused (422, `limits.max_example_s`).
    pub fn max_template_columns(&self) -> u64 {
        max_template_columns(self.config.limits.max_example_s)
    }

    /// `Err(LimitExceeded)` when `t` is larger than
    /// [`Engine::max_template_columns`] allows (checked before expanding).
    fn check_template_size(&self, t: &MotionTemplate, what: &str) -> Result<(), Error> {
        check_template_size(t, what, self.config.limits.max_example_s)
    }

    /// The current template snapshot; loaded here (under the writer lock)
    /// only when none is published.
    fn template_snapshot(&self) -> Result<Arc<TemplateSnapshot>, Error> {
        if let Some(s) = self.template_cache.published() {
            return Ok(s);
        }
        let w = self.template_cache.writer.lock();
        self.template_snapshot_writing(&w)
    }

    /// [`Engine::template_snapshot`] for a holder of the writer lock.
    fn template_snapshot_writing(&self, w: &Writing<'_>) -> Result<Arc<TemplateSnapshot>, Error> {
        if let Some(s) = self.template_cache.published() {
            return Ok(s);
        }
        let s = TemplateSnapshot::load(&self.store, self.config.limits.max_example_s)?;
        self.template_cache.publish(w, Some(s));
        Ok(self.template_cache.published().expect("just published"))
    }

    /// Publishes the store's change of template `id` (now `entry`, or
    /// deleted when `None`). When the snapshot cannot simply be edited (none
    /// is published, or it holds records whose ids are unknown) the
    /// templates are read again; if that fails none is published, so the
    /// next request reads them.
    fn publish_template(&self, w: &Writing<'_>, id: &str, entry: Option<Entry>) {
        let next = match self.template_cache.published() {
            Some(s) if s.corrupt.is_empty() => {
                let mut entries = s.entries.clone();
                match entry {
                    Some(e) => entries.insert(id.to_string(), e),
                    None => entries.remove(id),
                };
                Some(TemplateSnapshot::new(entries, Vec::new()))
            }
            _ => TemplateSnapshot::load(&self.store, self.config.limits.max_example_s)
                .map_err(|e| tracing::warn!(error = %e, "templates not reloaded after a change; the next request reads them"))
                .ok(),
        };
        self.template_cache.publish(w, next);
    }

    /// The error of a template `id` the snapshot does not have: not found,
    /// or (when the store holds records that do not decode) the store path's
    /// error for it.
    fn missing_template(&self, snap: &TemplateSnapshot, id: &str) -> Error {
        if !snap.corrupt.is_empty() {
            if let Ok(Some(b)) = self.store.template(id) {
                if let Err(e) = serde_json::from_slice::<TemplateRecord>(&b) {
                    return Error::Store(StoreError::Corrupt(format!("template {id}: {e}")));
                }
            }
        }
        Error::NotFound {
            what: "template",
            id: id.to_string(),
        }
    }

    /// Template `id`'s record in `snap`.
    fn template_in(&self, snap: &TemplateSnapshot, id: &str) -> Result<TemplateRecord, Error> {
        match snap.entries.get(id) {
            Some(e) => Ok(e.record().clone()),
            None => Err(self.missing_template(snap, id)),
        }
    }

    /// Checks an example range against the catalogue (no feature read):
    /// inside the motion and at most `limits.max_example_s` long. Returns
    /// its frames at 30 Hz.
    fn check_example(&self, i: usize, r: &ExampleRef) -> Result<u64, Error> {
        self.check_range(i, r, "example")
    }

    /// [`Engine::check_example`] for a range called `what` in messages.
    fn check_range(&self, i: usize, r: &ExampleRef, what: &str) -> Result<u64, Error> {
        let rec = self.motion(&r.motion_id)?;
        let (from, to) =
            r.range()
                .resolve(&format!("motion {}", r.motion_id), rec.n_frames, rec.fps)?;
        let len = to - from + 1;
        let secs = len as f64 / rec.fps;
        let max = self.config.limits.max_example_s;
        if secs.is_nan() || secs > max {
            return Err(Error::LimitExceeded {
                limit: "limits.max_example_s",
                message: format!(
                    "{what} {i} (motion {}, frames {from}..={to}) is {secs:.1} s long, more than the {max} s an example may be",
                    r.motion_id
                ),
            });
        }
        Ok(frames_30(len, rec.fps))
    }

    /// A stored motion's 30 Hz rows, native frames `from..=to`.
    fn rows_30(&self, r: &ExampleRef) -> Result<(FeatureMatrix, f64), Error> {
        let fm = self.features(&r.motion_id, None)?;
        let (from, to) =
            r.range()
                .resolve(&format!("motion {}", r.motion_id), fm.n_frames(), fm.fps())?;
        let clip = fm.frames(from, to);
        Ok((clip.decimate_to(30.0), fm.fps()))
    }

    /// Stores a template and publishes it before returning.
    fn put_template(&self, rec: &TemplateRecord) -> Result<(), Error> {
        let w = self.template_cache.writer.lock();
        self.put_template_writing(&w, rec)
    }

    /// [`Engine::put_template`] for a holder of the writer lock. The
    /// published entry is decoded from the record as the store now holds it
    /// (read back), so it is what a fresh start would read.
    fn put_template_writing(&self, w: &Writing<'_>, rec: &TemplateRecord) -> Result<(), Error> {
        let json = serde_json::to_value(rec).expect("templates serialise");
        if let Err(e) = self.store.put_template(&rec.id, &json) {
            // the store may hold either version: read it again
            self.template_cache.publish(w, None);
            return Err(e.into());
        }
        match self.store.template(&rec.id) {
            Ok(Some(b)) => match Entry::decode(&b, self.config.limits.max_example_s) {
                Ok(e) => self.publish_template(w, &rec.id, Some(e)),
                Err(_) => self.template_cache.publish(w, None),
            },
            _ => self.template_cache.publish(w, None),
        }
        Ok(())
    }

    /// Learns and stores a class MT from stored motion ranges (CPU work,
    /// checking `cancel`). The examples' number and lengths and the DTW
    /// cells of learning are checked against `[limits]` first.
    ///
    /// With `negatives` (ranges of motions of other classes), the
    /// template's own threshold τ_c is calibrated
    /// ([`mod@crate::templates::calibrate`]): leave one performer out, where the
    /// performer of an example is its motion's skeleton (an ASF is one
    /// actor's; a BVH file is its own). Its cells are the same with or
    /// without. The DTW cells of calibration (learning per fold, matching
    /// every negative per fold) count against `limits.max_dp_cells` too.
    pub fn learn_template(
        &self,
        name: &str,
        examples: Vec<ExampleRef>,
        delta: Option<f64>,
        mirrored: bool,
        negatives: Vec<ExampleRef>,
        cancel: &Cancel,
    ) -> Result<TemplateRecord, Error> {
        if name.trim().is_empty() {
            return Err(invalid("a template needs a class `name`"));
        }
        if examples.is_empty() {
            return Err(invalid("a template needs at least one example"));
        }
        let max = self.config.limits.max_examples_per_template;
        if examples.len() > max {
            return Err(Error::LimitExceeded {
                limit: "limits.max_examples_per_template",
                message: format!(
                    "{} examples, more than the {max} a template may be learnt from",
                    examples.len()
                ),
            });
        }
        let delta = delta.unwrap_or(DEFAULT_DELTA);
        if !(0.0..0.5).contains(&delta) {
            return Err(invalid(format!("delta {delta} must be in [0, 0.5)")));
        }
        let lens: Vec<u64> = examples
            .iter()
            .enumerate()
            .map(|(i, e)| self.check_example(i, e))
            .collect::<Result<_, _>>()?;
        let opts = LearnOptions {
            add_mirrored: mirrored,
            ..LearnOptions::default()
        };
        let groups: Vec<String> = examples
            .iter()
            .map(|e| {
                let m = self.motion(&e.motion_id)?;
                Ok(m.skeleton_id.unwrap_or(m.skeleton_name))
            })
            .collect::<Result<_, Error>>()?;
        let neg_frames = negatives
            .iter()
            .enumerate()
            .map(|(i, e)| self.check_range(i, e, "negative"))
            .collect::<Result<Vec<u64>, _>>()?
            .into_iter()
            .fold(0u64, u64::saturating_add);
        let learning = learning_cells(&lens, mirrored, opts.max_iterations);
        let calibration = if negatives.is_empty() {
            0
        } else {
            // per fold at most the whole learning again, and every negative
            // against a template of at most twice the longest example's
            // columns (its weight-expanded length)
            let n_folds = groups.len() as u64;
            let longest = lens.iter().copied().max().unwrap_or(0);
            n_folds.saturating_mul(
                learning.saturating_add(neg_frames.saturating_mul(longest.saturating_mul(2))),
            )
        };
        self.check_dp_cells(
            learning.saturating_add(calibration),
            &format!(
                "learning from {} examples, calibrating against {} negatives",
                examples.len(),
                negatives.len()
            ),
        )?;
        let mut clips = Vec::with_capacity(examples.len());
        for e in &examples {
            cancel.check()?;
            clips.push(self.rows_30(e)?.0);
        }
        let mut negs = Vec::with_capacity(negatives.len());
        for e in &negatives {
            cancel.check()?;
            negs.push(self.rows_30(e)?.0);
        }
        let (t, _) =
            learn_template_with_cancel(name, &clips, &opts, cancel).map_err(template_err)?;
        cancel.check()?;
        let (calibration, calibration_reason) = match calibrate(
            &calibrate::ClassExamples {
                name,
                clips: &clips,
                groups: &groups,
            },
            &negs,
            &opts,
            delta,
        )
        .map_err(template_err)?
        {
            Ok(c) => (Some(c), None),
            Err(why) => (None, Some(why.to_string())),
        };
        let mut json = t.to_json();
        json.calibration = calibration;
        // The id derives from the class, the examples and the time: learning
        // the same thing twice in one second gives the same template.
        let created_at = now_s();
        let key = format!(
            "{name}:{created_at}:{}",
            serde_json::to_string(&examples).expect("examples serialise")
        );
        let id = format!("c{}", &sha256_hex(key.as_bytes())[..16]);
        let rec = TemplateRecord {
            id,
            name: name.to_string(),
            delta,
            template: json,
            examples,
            created_at,
            calibration_reason,
        };
        self.put_template(&rec)?;
        Ok(rec)
    }

    /// Every stored labelled motion whose label is not `name` (whole), as
    /// the negatives of [`Engine::learn_template`].
    pub fn labelled_negatives(&self, name: &str) -> Result<Vec<ExampleRef>, Error> {
        Ok(self
            .store
            .motions()?
            .into_iter()
            .filter(|m| m.label.as_deref().is_some_and(|l| l != name))
            .map(|m| ExampleRef::whole(m.id))
            .collect())
    }

    /// One template (from memory).
    pub fn template(&self, id: &str) -> Result<TemplateRecord, Error> {
        let snap = self.template_snapshot()?;
        self.template_in(&snap, id)
    }

    /// Every template, by id (from memory).
    pub fn templates(&self) -> Result<Vec<TemplateRecord>, Error> {
        let snap = self.template_snapshot()?;
        if let Some(e) = snap.corrupt.first() {
            return Err(Error::Store(StoreError::Corrupt(format!("template: {e}"))));
        }
        Ok(snap.entries.values().map(|e| e.record().clone()).collect())
    }

    /// Templates `offset..offset + limit` by name, then id (from memory;
    /// only the page's records are copied).
    pub fn list_templates(
        &self,
        offset: usize,
        limit: usize,
    ) -> Result<super::Listing<TemplateRecord>, Error> {
        let snap = self.template_snapshot()?;
        if let Some(e) = snap.corrupt.first() {
            return Err(Error::Store(StoreError::Corrupt(format!("template: {e}"))));
        }
        let mut all: Vec<&TemplateRecord> = snap.entries.values().map(|e| e.record()).collect();
        all.sort_by(|a, b| (&a.name, &a.id).cmp(&(&b.name, &b.id)));
        Ok(super::Listing::of(all, offset, limit).map(TemplateRecord::clone))
    }

    /// Replaces a template's name, δ or matrix (validated).
    pub fn update_template(
        &self,
        id: &str,
        name: Option<String>,
        delta: Option<f64>,
        template: Option<TemplateJson>,
    ) -> Result<TemplateRecord, Error> {
        // read, edit and write under the writer lock: concurrent edits of
        // one template do not lose each other's changes
        let w = self.template_cache.writer.lock();
        let snap = self.template_snapshot_writing(&w)?;
        let mut rec = self.template_in(&snap, id)?;
        if let Some(t) = template {
            // The body limit bounds the JSON; the columns (and what they
            // expand to) are bounded here, before anything is matched.
            let t = MotionTemplate::try_from(t).map_err(template_err)?;
            self.check_template_size(&t, "the template")?;
            let mut json = t.to_json();
            let stored = TemplateJson {
                calibration: None,
                name: json.name.clone(),
                ..rec.template.clone()
            };
            // a calibration belongs to the cells it was computed on: an edit
            // of them clears it (a client's own `calibration` is not taken)
            if json == stored {
                json.calibration = rec.template.calibration.take();
            } else if rec.template.calibration.is_some() {
                rec.calibration_reason = Some(
                    "not calibrated: the template's cells were edited; the fixed τ = 0.1 applies"
                        .into(),
                );
            }
            rec.template = json;
        }
        if let Some(d) = delta {
            if !(0.0..0.5).contains(&d) {
                return Err(invalid(format!("delta {d} must be in [0, 0.5)")));
            }
            if d != rec.delta && rec.template.calibration.take().is_some() {
                rec.calibration_reason = Some(
                    "not calibrated: δ was changed after calibration; the fixed τ = 0.1 applies"
                        .into(),
                );
            }
            rec.delta = d;
        }
        if let Some(n) = name {
            if n.trim().is_empty() {
                return Err(invalid("a template needs a class `name`"));
            }
            rec.name = n;
        }
        rec.template.name = rec.name.clone();
        self.put_template_writing(&w, &rec)?;
        Ok(rec)
    }

    /// Deletes a template; no request that starts after this returned
    /// matches it.
    pub fn delete_template(&self, id: &str) -> Result<(), Error> {
        let w = self.template_cache.writer.lock();
        match self.store.delete_template(id) {
            Ok(true) => {
                self.publish_template(&w, id, None);
                Ok(())
            }
            Ok(false) => {
                if self
                    .template_cache
                    .published()
                    .is_some_and(|s| s.entries.contains_key(id))
                {
                    self.publish_template(&w, id, None);
                }
                Err(Error::NotFound {
                    what: "template",
                    id: id.to_string(),
                })
            }
            Err(e) => {
                self.template_cache.publish(&w, None);
                Err(e.into())
            }
        }
    }

    /// The chosen (or all) templates of `snap`, with the errors (and their
    /// order) of reading, parsing and checking them against
    /// [`Engine::max_template_columns`] from the store: a missing or
    /// undecodable template first, then an empty list of ids, then one that
    /// cannot be matched. All of none (an empty store) is no error: the
    /// answer is that no class matches, whatever the store holds.
    fn choose<'a>(
        &self,
        snap: &'a TemplateSnapshot,
        ids: Option<&[String]>,
    ) -> Result<Chosen<'a>, Error> {
        let Some(ids) = ids else {
            if let Some((ps, ms)) = &snap.all {
                return Ok(Chosen {
                    preps: ps.iter().map(|p| &**p).collect(),
                    matchers: Cow::Borrowed(ms),
                });
            }
            if let Some(e) = snap.corrupt.first() {
                return Err(Error::Store(StoreError::Corrupt(format!("template: {e}"))));
            }
            let bad = snap.entries.values().find_map(|e| match e {
                Entry::Unusable(u) => Some(u.1.error()),
                Entry::Ready(_) => None,
            });
            return Err(bad.expect("an unusable template when not all are ready"));
        };
        let entries = ids
            .iter()
            .map(|i| {
                snap.entries
                    .get(i)
                    .ok_or_else(|| self.missing_template(snap, i))
            })
            .collect::<Result<Vec<&Entry>, Error>>()?;
        if entries.is_empty() {
            return Err(invalid(
                "template_ids is empty: name at least one template, or leave it out for all",
            ));
        }
        let preps = entries
            .into_iter()
            .map(|e| match e {
                Entry::Ready(p) => Ok(&**p),
                Entry::Unusable(u) => Err(u.1.error()),
            })
            .collect::<Result<Vec<&Prepared>, Error>>()?;
        let matchers = Cow::Owned(preps.iter().map(|p| p.matcher.clone()).collect());
        Ok(Chosen { preps, matchers })
    }

    /// A hit at 30 Hz frames `start..=end` of a motion with `clock`.
    fn hit(
        rec: &TemplateRecord,
        motion_id: &str,
        clock: &NativeFrames,
        start: usize,
        end: usize,
        cost: f64,
    ) -> TemplateHit {
        let (start_frame, end_frame, start_s, end_s) = clock.range(start, end);
        TemplateHit {
            label: rec.name.clone(),
            template_id: rec.id.clone(),
            motion_id: motion_id.to_string(),
            start_frame,
            end_frame,
            start_s,
            end_s,
            start_frame_30: start,
            end_frame_30: end,
            cost,
        }
    }

    /// Δ curves and hits of a stored motion against chosen (or all) templates;
    /// curves keep every `curve_step`-th frame. Refused beyond
    /// `limits.max_dp_cells` before any DP; checks `cancel`.
    ///
    /// Each class's threshold is `tau` when given, else its template's own
    /// τ_c; with `competitive`, a hit is kept only where no other class has
    /// a clearly lower cost on an overlapping interval ([`Competition`]).
    pub fn annotate(
        &self,
        motion_id: &str,
        ids: Option<&[String]>,
        tau: Option<f64>,
        competitive: bool,
        curve_step: usize,
        cancel: &Cancel,
    ) -> Result<AnnotationResult, Error> {
        let snap = self.template_snapshot()?;
        let ts = self.choose(&snap, ids)?;
        let motion = self.motion(motion_id)?;
        let clock = NativeFrames::new(motion.fps, motion.n_frames);
        let (rows, _) = self.rows_30(&ExampleRef::whole(motion_id.to_string()))?;
        self.check_dp_cells(
            ts.cells(rows.n_frames() as u64),
            &format!(
                "annotating {} frames with {} templates",
                rows.n_frames(),
                ts.preps.len()
            ),
        )?;
        cancel.check()?;
        let taus = ts.taus(tau);
        let comp = Competition::default();
        let a = annotate_classes(
            &ts.matchers,
            &taus,
            rows.rows(),
            30.0,
            &HitParams::default(),
            competitive.then_some(&comp),
            cancel,
        )?;
        let step = curve_step.max(1);
        let curves = a
            .curves
            .iter()
            .map(|(name, c)| {
                (
                    name.clone(),
                    c.values
                        .iter()
                        .step_by(step)
                        .map(|v| v.is_finite().then_some(*v))
                        .collect(),
                )
            })
            .collect();
        let conv = |hs: &[crate::templates::annotate::AnnotationHit]| {
            hs.iter()
                .map(|h| {
                    Engine::hit(
                        ts.by_name(&h.label),
                        motion_id,
                        &clock,
                        h.start_frame,
                        h.end_frame,
                        h.cost,
                    )
                })
                .collect()
        };
        Ok(AnnotationResult {
            fps: 30.0 / step as f64,
            curves,
            taus: ts
                .preps
                .iter()
                .zip(&taus)
                .map(|(p, &t)| (p.rec.name.clone(), t))
                .collect(),
            competitive,
            hits: conv(&a.hits),
            segments: conv(&a.segments),
        })
    }

    /// Ranks the templates for a stored motion range (lowest min Δ first).
    /// Refused beyond `limits.max_dp_cells` before any DP; checks `cancel`.
    ///
    /// The label is open-set ([`open_set_label`]): the lowest-cost class
    /// reaching its threshold (`tau` when given, else its template's τ_c),
    /// none when no class does or (with `competitive`) another class has a
    /// clearly lower cost.
    pub fn classify(
        &self,
        example: &ExampleRef,
        ids: Option<&[String]>,
        tau: Option<f64>,
        competitive: bool,
        cancel: &Cancel,
    ) -> Result<Classification, Error> {
        let snap = self.template_snapshot()?;
        let ts = self.choose(&snap, ids)?;
        let (rows, _) = self.rows_30(example)?;
        self.check_dp_cells(
            ts.cells(rows.n_frames() as u64),
            &format!(
                "classifying {} frames with {} templates",
                rows.n_frames(),
                ts.preps.len()
            ),
        )?;
        cancel.check()?;
        let ranking = classify_with_cancel(&ts.matchers, rows.rows(), cancel)?;
        let taus = ts.taus(tau);
        let tau_of = |label: &str| {
            let i = ts
                .preps
                .iter()
                .position(|p| p.rec.name == label)
                .expect("a matcher's label");
            taus[i]
        };
        let comp = Competition::default();
        let label =
            open_set_label(&ranking, tau_of, competitive.then_some(&comp)).map(|s| s.label.clone());
        Ok(Classification {
            template_id: label.as_deref().map(|l| ts.by_name(l).id.clone()),
            label,
            competitive,
            ranking: ranking
                .into_iter()
                .map(|c| {
                    let rec = ts.by_name(&c.label);
                    ClassRank {
                        tau: tau_of(&c.label),
                        label: c.label,
                        template_id: rec.id.clone(),
                        cost: c.cost.is_finite().then_some(c.cost),
                    }
                })
                .collect(),
        })
    }

    /// Every hit of template `id` in every stored motion (the full
    /// subsequence DTW), lowest cost first, at most `limit`; also the DP
    /// cells computed (twice: computed = total here, as in
    /// [`Engine::retrieve_keyframes`]). Refused beyond `limits.max_dp_cells`
    /// (counted from the catalogue) before any DP; checks `cancel` before
    /// each motion and between blocks of cells.
    ///
    /// The threshold is `tau` when given, else the template's own τ_c
    /// (returned first).
    pub fn retrieve(
        &self,
        id: &str,
        tau: Option<f64>,
        limit: usize,
        cancel: &Cancel,
    ) -> Result<(f64, Vec<TemplateHit>, u64, u64), Error> {
        let snap = self.template_snapshot()?;
        let ts = self.choose(&snap, Some(&[id.to_string()]))?;
        let tau = ts.taus(tau)[0];
        let motions = self.store.motions()?;
        let frames = motions
            .iter()
            .map(|m| frames_30(m.n_frames, m.fps))
            .fold(0u64, u64::saturating_add);
        self.check_dp_cells(
            ts.cells(frames),
            &format!(
                "retrieval over {} motions ({frames} frames at 30 Hz)",
                motions.len()
            ),
        )?;
        cancel.check()?;
        let (rec, matcher) = (&ts.preps[0].rec, &ts.preps[0].matcher);
        let snapshot = self.snapshot();
        let searcher = snapshot.searcher.clone();
        let indexed = self.template_cache.rows_of(&searcher, snapshot.epoch);
        let mut hits: Vec<TemplateHit> = Vec::new();
        let params = HitParams::with_tau(tau);
        use rayon::prelude::*;
        let per: Vec<(Vec<TemplateHit>, u64)> = motions
            .par_iter()
            .map_init(
                || (MatchScratch::default(), DistanceCurve::default()),
                |(scratch, curve), m| {
                    cancel.check()?;
                    let rows: Cow<[u64]> = match indexed.by_motion.get(&m.id) {
                        Some(im) if indexed_as(&im.info, m) => match &im.rows {
                            Some(r) => Cow::Borrowed(r.as_slice()),
                            None => {
                                Cow::Owned(searcher.frame_rows(im.doc, 0, im.info.n_frames_30 - 1))
                            }
                        },
                        // not in the snapshot yet (just stored): from the store
                        _ => Cow::Owned(
                            self.rows_30(&ExampleRef::whole(m.id.clone()))?
                                .0
                                .rows()
                                .to_vec(),
                        ),
                    };
                    let cells = (rows.len() * matcher.len()) as u64;
                    matcher.curve_with_cancel(&rows, scratch, curve, cancel)?;
                    let clock = NativeFrames::new(m.fps, m.n_frames);
                    let found: Vec<TemplateHit> = extract_hits(curve, &params)
                        .into_iter()
                        .map(|h| {
                            Engine::hit(rec, &m.id, &clock, h.start_frame, h.end_frame, h.cost)
                        })
                        .collect();
                    Ok((found, cells))
                },
            )
            .collect::<Result<_, Error>>()?;
        let mut cells = 0u64;
        for (h, c) in per {
            hits.extend(h);
            cells += c;
        }
        hits.sort_by(|a, b| {
            a.cost
                .total_cmp(&b.cost)
                .then_with(|| a.motion_id.cmp(&b.motion_id))
                .then(a.start_frame.cmp(&b.start_frame))
        });
        hits.truncate(limit);
        Ok((tau, hits, cells, cells))
    }

    /// [`Engine::retrieve`] with keyframe pre-selection through the index
    /// (algorithms.md §7.6, [`crate::templates::keyframes`]): the DP runs
    /// only around ordered chains of keyframe matches, on rows rebuilt from
    /// the index (no store reads). Faster on large stores; may miss
    /// performances that lack a keyframe. Also returns the DP cells computed
    /// and those of the full retrieval.
    ///
    /// The DP cells of the candidate windows are known once the index has
    /// given them: beyond `limits.max_dp_cells` the request is refused
    /// before any DP. Checks `cancel`.
    pub fn retrieve_keyframes(
        &self,
        id: &str,
        tau: Option<f64>,
        limit: usize,
        cancel: &Cancel,
    ) -> Result<(f64, Vec<TemplateHit>, u64, u64), Error> {
        use crate::templates::keyframes::{
            keyframe_windows, retrieve_in_windows, window_cells, KeyframeParams,
        };
        let snap = self.template_snapshot()?;
        let ts = self.choose(&snap, Some(&[id.to_string()]))?;
        let (rec, t, matcher) = (
            &ts.preps[0].rec,
            &ts.preps[0].template,
            &ts.preps[0].matcher,
        );
        let searcher = self.searcher();
        let tau = ts.taus(tau)[0];
        let params = HitParams {
            max_hits: limit,
            ..HitParams::with_tau(tau)
        };
        let kp = KeyframeParams {
            delta: rec.delta,
            ..KeyframeParams::default()
        };
        cancel.check()?;
        let windows = keyframe_windows(t, &searcher, &kp);
        self.check_dp_cells(
            window_cells(&windows, t.expanded_len() as usize),
            &format!("keyframe retrieval in {} candidate windows", windows.len()),
        )?;
        let (found, stats) = retrieve_in_windows(matcher, &searcher, &windows, &params, cancel)?;
        let docs = searcher.documents();
        let hits = found
            .iter()
            .filter_map(|h| {
                let d = docs.get(&h.doc)?;
                // the catalogue's rate, as the full retrieval's (the
                // index keeps it to f64 too, but rounded through its codec)
                let clock = self
                    .motion(&d.name)
                    .map_or(NativeFrames::new(d.fps, d.n_frames as usize), |m| {
                        NativeFrames::new(m.fps, m.n_frames)
                    });
                Some(Engine::hit(
                    rec,
                    &d.name,
                    &clock,
                    h.hit.start_frame,
                    h.hit.end_frame,
                    h.hit.cost,
                ))
            })
            .collect();
        Ok((tau, hits, stats.cells_computed, stats.cells_total))
    }
}

/// Whether index document `info` holds the 30 Hz rows of catalogued motion
/// `m` (the same frames, decimated alike): then its rows are those of
/// [`Engine::rows_30`] for the whole motion, bit for bit (the index keeps
/// every feature bit: its sub-indices partition the standard set).
fn indexed_as(info: &DocInfo, m: &MotionRecord) -> bool {
    info.n_frames_30 > 0
        && info.n_frames as usize == m.n_frames
        && u64::from(info.step) == step_30(m.fps)
        && u64::from(info.n_frames_30) == frames_30(m.n_frames, m.fps)
}

/// The DP cells of learning from examples of `lens` frames (30 Hz), with
/// their mirrored copies when `mirrored`: every ordered pair of different
/// inputs is aligned once per iteration, for at most `iterations`. Each
/// input keeps about its length through the iterations (they are warped
/// onto one another's time axes), so this is the estimate checked against
/// `limits.max_dp_cells`.
fn learning_cells(lens: &[u64], mirrored: bool, iterations: usize) -> u64 {
    let copies: u128 = if mirrored { 2 } else { 1 };
    let (mut sum, mut squares) = (0u128, 0u128);
    for &l in lens {
        let l = u128::from(l);
        sum = sum.saturating_add(l.saturating_mul(copies));
        squares = squares.saturating_add(l.saturating_mul(l).saturating_mul(copies));
    }
    // Σᵢ lᵢ² ≤ (Σᵢ lᵢ)²: when the square saturates, so does the count
    let per_iteration = sum
        .checked_mul(sum)
        .map_or(u128::MAX, |s2| s2.saturating_sub(squares));
    u64::try_from(per_iteration.saturating_mul(iterations as u128)).unwrap_or(u64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_30_counts_the_decimated_frames() {
        let set = crate::features::FeatureSet::standard();
        for (fps, n) in [
            (120.0, 12),
            (120.0, 13),
            (100.0, 1000),
            (44.0, 7),
            (25.0, 9),
            (30.0, 1),
        ] {
            let fm =
                FeatureMatrix::from_rows(fps, vec![0; n], set.mask(), set.mirror_permutation());
            assert_eq!(
                frames_30(n, fps),
                fm.decimate_to(30.0).n_frames() as u64,
                "{fps} Hz × {n}"
            );
        }
    }

    /// Kept rows are those of the snapshot asked for: a new snapshot (even
    /// with the same documents, or allocated where a dropped one was) gets
    /// its own; beyond the budget a motion has no kept rows.
    #[test]
    fn indexed_rows_follow_the_snapshot() {
        let set = crate::features::FeatureSet::standard();
        let index = |seed: u64| {
            let mut ix = crate::index::MotionIndex::standard();
            for (name, n) in [("a", 40), ("b", 25), ("c", 7)] {
                let rows = (0..n)
                    .map(|t| (t as u64 / 3).wrapping_mul(seed) & set.mask())
                    .collect();
                let fm =
                    FeatureMatrix::from_rows(120.0, rows, set.mask(), set.mirror_permutation());
                ix.add_motion(name, &fm).unwrap();
            }
            Arc::new(ix.searcher())
        };
        let cache = TemplateCache {
            current: parking_lot::RwLock::new(None),
            writer: parking_lot::Mutex::new(()),
            rows: parking_lot::Mutex::new(None),
        };
        let rows = |r: &IndexedRows, s: &Searcher, name: &str| {
            let m = &r.by_motion[name];
            let want = s.frame_rows(m.doc, 0, m.info.n_frames_30 - 1);
            assert_eq!(m.rows.as_deref(), Some(&want));
            want
        };
        let s1 = index(0x9e37_79b9_7f4a_7c15);
        let r1 = cache.rows_of(&s1, 1);
        assert!(
            Arc::ptr_eq(&r1, &cache.rows_of(&s1, 1)),
            "kept for its snapshot"
        );
        let a1 = rows(&r1, &s1, "a");
        assert_eq!(a1.len(), 10);
        let s2 = index(0x2545_f491_4f6c_dd1d);
        // another epoch: the same documents' rows are not taken over
        let r2 = cache.rows_of(&s2, 2);
        assert!(!Arc::ptr_eq(&r1, &r2));
        assert_ne!(rows(&r2, &s2, "a"), a1);
        drop((r1, r2, s1));
        for _ in 0..20 {
            let s = index(0x9e37_79b9_7f4a_7c15);
            let r = cache.rows_of(&s, 3);
            assert!(r.is_of(&s) && !r.is_of(&s2));
            assert_eq!(rows(&r, &s, "a"), a1);
        }
        let s = index(3);
        // a: 10 rows at 30 Hz, b: 7, c: 2
        let r = IndexedRows::of(&s, 4, 10 + 2, None);
        rows(&r, &s, "a");
        assert!(r.by_motion["b"].rows.is_none(), "beyond the budget");
        rows(&r, &s, "c");

        // Within an epoch, a later snapshot takes over the rows of the
        // documents it shares with an earlier one and builds the added ones.
        let mut ix = crate::index::MotionIndex::standard();
        let fm = |n: u64, seed: u64| {
            let rows = (0..n)
                .map(|t| (t / 3).wrapping_mul(seed) & set.mask())
                .collect();
            FeatureMatrix::from_rows(120.0, rows, set.mask(), set.mirror_permutation())
        };
        ix.add_motion("a", &fm(40, 7)).unwrap();
        let before = Arc::new(ix.searcher());
        ix.add_motion("d", &fm(16, 11)).unwrap();
        let after = Arc::new(ix.searcher());
        let (ra, rb) = (cache.rows_of(&before, 9), cache.rows_of(&after, 9));
        let shared = |r: &IndexedRows| r.by_motion["a"].rows.clone().unwrap();
        assert!(Arc::ptr_eq(&shared(&ra), &shared(&rb)), "taken over");
        rows(&rb, &after, "a");
        rows(&rb, &after, "d");
    }

    #[test]
    fn learning_cells_count_every_ordered_pair_per_iteration() {
        assert_eq!(learning_cells(&[10], false, 10), 0);
        assert_eq!(learning_cells(&[10, 20], false, 1), 2 * 10 * 20);
        assert_eq!(
            learning_cells(&[10, 20], true, 10),
            10 * ((60 * 60) - 2 * (100 + 400))
        );
        // two 20-minute examples at 30 Hz: far beyond the default limit
        assert!(learning_cells(&[36_000, 36_000], false, 10) > 20_000_000_000);
        assert_eq!(learning_cells(&[u64::MAX, u64::MAX], true, 10), u64::MAX);
    }
}
