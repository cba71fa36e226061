//! Uploads: checked while the request waits (a file that does not parse is
//! answered 400 with its line, and nothing is kept), then made durable, then
//! stored by a task.
//!
//! The order is what makes a 202 mean "kept": the request
//! 1. claims a place in the bounded queue (`ingest.queue_capacity`; full →
//!    503 with Retry-After, nothing written),
//! 2. parses every file (CPU pool) and checks it against the limits,
//! 3. checks the free space, writes every blob (synced, pinned against
//!    concurrent deletes) and the task file with its [`IngestSpec`] (synced),
//! 4. answers 202.
//!
//! Step 2 parses every file anyway, so it also runs kinematics and features
//! and keeps each item's record and feature matrix in memory for its task
//! ([`Computed`], within [`MAX_COMPUTED_FRAMES`]).
//!
//! A fixed number of workers (`ingest.workers`) then run the tasks in order,
//! in batches stored in one group commit each: an item computed at accept
//! is stored as it is; any other (beyond the budget, or a task resumed after
//! a restart) is read back from its blob (checked against its hash), parsed
//! and computed on the CPU pool, which gives the same record and bits.
//! After a crash, tasks still enqueued or processing run again at start-up
//! ([`Engine::resume_tasks`]).

use std::sync::Arc;

use super::error::{FileError, Reason};
use super::tasks::{IngestSpec, ItemSpec};
use super::{Engine, Error, TaskState, TaskView};
use crate::features::FeatureMatrix;
use crate::features::FeatureSet;
use crate::mocap::load::{load_skeleton, C3dOptions, LoadOptions, MocapFormat, Source};
use crate::mocap::{JointMap, Loaded, MarkerMap, Skeleton, SkeletonSource};
use crate::store::{
    now_s, sha256_hex, MotionRecord, NewMotion, Sidecar, SkeletonRecord, StoredFeatures,
};

/// An uploaded file.
#[derive(Debug, Clone)]
pub struct NamedFile {
    /// File name as sent.
    pub name: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// One upload request: motion files and what they need.
#[derive(Debug, Clone, Default)]
pub struct Upload {
    /// Motion files (.amc, .bvh or .c3d).
    pub motions: Vec<NamedFile>,
    /// An ASF for the AMC files.
    pub skeleton: Option<NamedFile>,
    /// Or the id of a stored skeleton.
    pub skeleton_id: Option<String>,
    /// Display name (single-motion uploads only).
    pub name: Option<String>,
    /// Class label for every motion of the upload.
    pub label: Option<String>,
    /// Frame-rate override.
    pub fps: Option<f64>,
    /// A joint map (TOML or JSON) for BVH skeletons.
    pub joint_map: Option<String>,
    /// Metres per file unit: BVH (default: guessed), C3D (default: the
    /// file's POINT:UNITS).
    pub unit: Option<f64>,
    /// C3D: a built-in marker map's name ([`MarkerMap::builtin`]); `None`:
    /// the one that fits the labels ([`MarkerMap::guess`]).
    pub marker_map: Option<String>,
    /// C3D: the longest marker gap (seconds) filled by interpolation
    /// (default [`C3dOptions::default`]'s).
    pub max_gap_s: Option<f64>,
}

/// A motion file parsed and checked, ready to store.
struct Item {
    rec: MotionRecord,
    loaded: Loaded,
    key: String,
}

impl Item {
    /// Kinematics (or the marker map's joints) and the 39 features.
    fn compute(self) -> Computed {
        let features = FeatureSet::standard().compute_loaded(&self.loaded);
        Computed {
            rec: self.rec,
            key: self.key,
            features,
        }
    }
}

/// An item's record and features computed while its upload was checked
/// (the file is parsed there anyway), handed to the task that stores it so
/// that the task need not read the blob back and parse it again. Only the
/// process that accepted the upload has them: a task resumed after a
/// restart computes its items from their blobs, which gives the same
/// record and bits (the same bytes through the same code).
pub(super) struct Computed {
    rec: MotionRecord,
    key: String,
    features: FeatureMatrix,
}

/// The items computed at accept of one task, by item index (`None`: not
/// kept, the task computes it from its blob), and its skeleton's blob.
#[derive(Default)]
pub(super) struct ComputedTask {
    items: Vec<Option<Computed>>,
    skeleton_blob: Option<String>,
}

/// Most frames whose computed features wait in memory for their tasks
/// (8 bytes each: 128 MiB). Our choice: far more than the in-flight body
/// budget's files hold (≈ 800 bytes per frame of AMC text), so during a bulk
/// ingest every queued item's features are kept, while a queue of many
/// large uploads cannot grow the server's memory without bound (items
/// beyond it are computed by their task from their blobs, as after a
/// restart).
const MAX_COMPUTED_FRAMES: usize = 16 << 20;

/// The options every file of an upload shares, parsed once.
struct Shared<'a> {
    skeleton: Option<(Arc<Skeleton>, SkeletonRecord)>,
    joint_map: Option<JointMap>,
    joint_map_text: Option<&'a str>,
    name: Option<&'a str>,
    label: Option<&'a str>,
    fps: Option<f64>,
    unit: Option<f64>,
    marker_map: Option<MarkerMap>,
    max_gap_s: f64,
}

fn content_key(
    motion_hash: &str,
    skeleton_blob: Option<&str>,
    joint_map: Option<&str>,
    fps: Option<f64>,
    unit: Option<f64>,
) -> String {
    format!(
        "motion:{motion_hash}:{}:{}:{}:{}",
        skeleton_blob.unwrap_or("-"),
        joint_map
            .map(|j| sha256_hex(j.as_bytes()))
            .unwrap_or_else(|| "-".into()),
        fps.map(|f| f.to_string()).unwrap_or_else(|| "-".into()),
        unit.map(|f| f.to_string()).unwrap_or_else(|| "-".into()),
    )
}

fn id_of(prefix: char, key: &str) -> String {
    format!("{prefix}{}", &sha256_hex(key.as_bytes())[..16])
}

fn base_name(name: &str) -> String {
    name.rsplit(['/', '\\']).next().unwrap_or(name).to_string()
}

fn bad(reason: Reason, message: String) -> Error {
    Error::BadRequest { reason, message }
}

impl Engine {
    /// Checks the fields every file of an upload shares and parses the
    /// skeleton: uploaded (`skeleton` = its name and bytes) or stored.
    fn shared<'a>(
        &self,
        skeleton: Option<(&str, &[u8])>,
        skeleton_id: Option<&str>,
        spec: SharedFields<'a>,
    ) -> Result<Shared<'a>, Error> {
        let limits = &self.config.limits;
        if let Some(f) = spec.fps {
            if !(f.is_finite() && f >= limits.min_fps && f <= limits.max_fps) {
                return Err(Error::LimitExceeded {
                    limit: if f.is_finite() && f > limits.max_fps {
                        "limits.max_fps"
                    } else {
                        "limits.min_fps"
                    },
                    message: format!(
                        "fps {f} is outside {}..={} Hz",
                        limits.min_fps, limits.max_fps
                    ),
                });
            }
        }
        if let Some(u) = spec.unit {
            if !(u.is_finite() && u > 0.0) {
                return Err(bad(
                    Reason::InvalidField,
                    format!("unit {u} is not a positive number of metres"),
                ));
            }
        }
        let joint_map = match spec.joint_map {
            Some(t) => Some(JointMap::parse(t, "joint_map")?),
            None => None,
        };
        let marker_map = match spec.marker_map {
            Some(n) => Some(MarkerMap::by_name(n).ok_or_else(|| {
                bad(
                    Reason::InvalidField,
                    format!(
                        "marker_map \"{n}\" is not a built-in marker map (one of: {})",
                        MarkerMap::builtin_names().join(", ")
                    ),
                )
            })?),
            None => None,
        };
        let max_gap_s = spec.max_gap_s.unwrap_or(C3dOptions::default().max_gap_s);
        if !(max_gap_s.is_finite() && max_gap_s >= 0.0) {
            return Err(bad(
                Reason::InvalidField,
                format!("max_gap_s {max_gap_s} is not a number of seconds ≥ 0"),
            ));
        }
        let skeleton = match (skeleton, skeleton_id) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    Reason::InvalidField,
                    "give either a `skeleton` file or a `skeleton_id`, not both".into(),
                ))
            }
            (Some((name, bytes)), None) => {
                let parsed = load_skeleton(Source { name, bytes }, &(&self.config.limits).into())
                    .map_err(|e| Error::Uploads(vec![FileError::from_mocap(name, &e)]))?;
                let blob = sha256_hex(bytes);
                let rec = SkeletonRecord {
                    id: id_of('s', &blob),
                    name: parsed.value.name.clone(),
                    file_name: base_name(name),
                    blob,
                    n_joints: parsed.value.n_joints(),
                    created_at: now_s(),
                };
                Some((parsed.value, rec))
            }
            (None, Some(id)) => {
                let (rec, skel) = self.stored_skeleton(id)?;
                Some((skel, rec))
            }
            (None, None) => None,
        };
        Ok(Shared {
            skeleton,
            joint_map,
            joint_map_text: spec.joint_map,
            name: spec.name,
            label: spec.label,
            fps: spec.fps,
            unit: spec.unit,
            marker_map,
            max_gap_s,
        })
    }

    /// Parses one motion file of an upload ([`crate::mocap::load()`], which
    /// also checks that the features can be computed from it: its skeleton
    /// has the standard joints, or a marker map fits its labels).
    fn parse_item(
        &self,
        sh: &Shared<'_>,
        file_name: &str,
        bytes: &[u8],
        blob: &str,
    ) -> Result<Item, FileError> {
        let fname = base_name(file_name);
        let opts = LoadOptions {
            format: None,
            fps: sh.fps,
            metres_per_unit: sh.unit,
            joint_map: sh.joint_map.clone(),
            limits: (&self.config.limits).into(),
            c3d: C3dOptions {
                marker_map: sh.marker_map.clone(),
                max_gap_s: sh.max_gap_s,
            },
        };
        let skeleton = sh
            .skeleton
            .as_ref()
            .map_or(SkeletonSource::None, |(s, _)| SkeletonSource::Parsed(s));
        let loaded = crate::mocap::load(
            Source {
                name: &fname,
                bytes,
            },
            skeleton,
            &opts,
        )
        .map_err(|e| FileError::from_mocap(&fname, &e))?;
        Ok(match loaded.markers() {
            Some(_) => Self::c3d_item(sh, fname, blob, loaded),
            None => Self::skeletal_item(sh, fname, blob, loaded),
        })
    }

    /// [`Engine::parse_item`] of an AMC or BVH file.
    fn skeletal_item(sh: &Shared<'_>, fname: String, blob: &str, loaded: Loaded) -> Item {
        let m = loaded.motion().expect("a skeleton's motion");
        let is_amc = loaded.format == MocapFormat::Amc;
        // A joint map names BVH joints; ASF skeletons use the built-in bone map.
        let skel_rec = if is_amc {
            sh.skeleton.as_ref().map(|s| &s.1)
        } else {
            None
        };
        let jm_text = if is_amc { None } else { sh.joint_map_text };
        let unit = if is_amc { None } else { sh.unit };
        let key = content_key(
            blob,
            skel_rec.map(|s| s.blob.as_str()),
            jm_text,
            sh.fps,
            unit,
        );
        let rec = MotionRecord {
            id: id_of('m', &key),
            name: sh.name.map(str::to_string).unwrap_or(fname),
            label: sh.label.map(str::to_string),
            format: loaded.format.name().into(),
            fps: m.fps(),
            n_frames: m.n_frames(),
            duration_s: m.duration_s(),
            skeleton_id: skel_rec.map(|s| s.id.clone()),
            skeleton_name: m.skeleton().name.clone(),
            motion_blob: blob.to_string(),
            joint_map: jm_text.map(str::to_string),
            unit,
            fps_override: sh.fps,
            marker_map: None,
            max_gap_s: None,
            warnings: loaded.warnings.iter().map(|w| w.to_string()).collect(),
            created_at: now_s(),
        };
        Item { rec, loaded, key }
    }

    /// [`Engine::parse_item`] of a C3D file: read, gaps filled and the
    /// marker map (given, else guessed) applied now, so that a file no map
    /// fits fails the upload. The record keeps the map's name and the gap,
    /// and its content key has them too: the same file read with another
    /// map or gap is another motion.
    fn c3d_item(sh: &Shared<'_>, fname: String, blob: &str, loaded: Loaded) -> Item {
        let j = loaded.markers().expect("C3D markers");
        let key = format!(
            "{}:c3d:{}:{}",
            content_key(blob, None, None, sh.fps, sh.unit),
            j.map,
            sh.max_gap_s
        );
        let st = &j.trajectories;
        let rec = MotionRecord {
            id: id_of('m', &key),
            name: sh.name.map(str::to_string).unwrap_or(fname),
            label: sh.label.map(str::to_string),
            format: loaded.format.name().into(),
            fps: st.fps(),
            n_frames: st.n_frames(),
            duration_s: st.n_frames() as f64 / st.fps(),
            skeleton_id: None,
            skeleton_name: j.map.clone(),
            motion_blob: blob.to_string(),
            joint_map: None,
            unit: sh.unit,
            fps_override: sh.fps,
            marker_map: Some(j.map.clone()),
            max_gap_s: Some(sh.max_gap_s),
            warnings: loaded.warnings.iter().map(|w| w.to_string()).collect(),
            created_at: now_s(),
        };
        Item { rec, loaded, key }
    }

    /// Checks an upload: the request's fields, then every file, parsed
    /// one after the other (a parsed motion is dropped before the next one).
    /// Returns the skeleton record, every file's SHA-256 (its blob name) and,
    /// while [`MAX_COMPUTED_FRAMES`] allows, every file's record and
    /// features ([`Computed`]).
    fn check_upload(
        &self,
        up: &Upload,
    ) -> Result<(Option<SkeletonRecord>, Vec<String>, ComputedTask), Error> {
        if up.motions.is_empty() {
            return Err(bad(
                Reason::InvalidField,
                "the upload has no `motion` file part".into(),
            ));
        }
        let max = self.config.ingest.max_files_per_request;
        if up.motions.len() > max {
            return Err(Error::LimitExceeded {
                limit: "ingest.max_files_per_request",
                message: format!(
                    "{} motion files, at most {max} per request",
                    up.motions.len()
                ),
            });
        }
        if up.name.is_some() && up.motions.len() > 1 {
            return Err(bad(
                Reason::InvalidField,
                "`name` applies to an upload of a single motion".into(),
            ));
        }
        let sh = self.shared(
            up.skeleton
                .as_ref()
                .map(|f| (f.name.as_str(), f.bytes.as_slice())),
            up.skeleton_id.as_deref(),
            SharedFields::of(up),
        )?;
        let mut hashes = Vec::with_capacity(up.motions.len());
        let mut errors: Vec<FileError> = Vec::new();
        let mut computed = ComputedTask {
            skeleton_blob: sh.skeleton.as_ref().map(|s| s.1.blob.clone()),
            ..ComputedTask::default()
        };
        for f in &up.motions {
            let hash = sha256_hex(&f.bytes);
            match self.parse_item(&sh, &f.name, &f.bytes, &hash) {
                Ok(item) if errors.is_empty() => {
                    computed.items.push(self.compute_at_accept(item));
                }
                Ok(_) => {}
                Err(e) => errors.push(e),
            }
            hashes.push(hash);
        }
        if !errors.is_empty() {
            self.release_computed(&computed);
            return Err(Error::Uploads(errors));
        }
        Ok((sh.skeleton.map(|(_, rec)| rec), hashes, computed))
    }

    /// An accepted item's record and features, when the memory budget
    /// ([`MAX_COMPUTED_FRAMES`]) has room for them (taken from it here).
    fn compute_at_accept(&self, item: Item) -> Option<Computed> {
        use std::sync::atomic::Ordering;
        let n = item.rec.n_frames;
        let took = self
            .computed_frames
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |f| {
                (f + n <= MAX_COMPUTED_FRAMES).then_some(f + n)
            })
            .is_ok();
        if !took {
            return None;
        }
        Some(item.compute())
    }

    /// Gives the frames of computed items back to the budget.
    fn release_frames<'a>(&self, items: impl Iterator<Item = &'a Computed>) {
        let n: usize = items.map(|c| c.rec.n_frames).sum();
        self.computed_frames
            .fetch_sub(n, std::sync::atomic::Ordering::SeqCst);
    }

    /// [`Engine::release_frames`] of a task's computed items.
    fn release_computed(&self, c: &ComputedTask) {
        self.release_frames(c.items.iter().flatten());
    }

    /// Drops what was computed at accept for a task (it ended, or failed).
    pub(super) fn forget_computed(&self, task: &str) {
        if let Some(c) = self.computed.lock().remove(task) {
            self.release_computed(&c);
        }
    }

    /// Accepts an upload: checks it, makes its bytes and its task durable,
    /// and queues the task. The answer (202) means nothing of it can be lost.
    pub async fn ingest(self: &Arc<Self>, up: Upload) -> Result<TaskView, Error> {
        if self.is_stopping() {
            return Err(Error::Unavailable {
                message: "the server is shutting down".into(),
                retry_after_s: self.config.ingest.retry_after_s,
            });
        }
        if !self.tasks.try_reserve(self.config.ingest.queue_capacity) {
            self.metrics.rejected();
            return Err(Error::Unavailable {
                message: format!(
                    "the upload queue is full ({} tasks, ingest.queue_capacity); retry later",
                    self.config.ingest.queue_capacity
                ),
                retry_after_s: self.config.ingest.retry_after_s,
            });
        }
        let engine = self.clone();
        let accepted = self.cpu(move || engine.accept(up)).await.and_then(|r| r);
        match accepted {
            Ok(task) => {
                self.spawn_task(task.id.clone());
                Ok(task)
            }
            Err(e) => {
                self.tasks.release();
                Err(e)
            }
        }
    }

    /// Steps 2 and 3 of an upload (module docs), on the CPU pool.
    fn accept(&self, up: Upload) -> Result<TaskView, Error> {
        super::faults::hit("ingest.accept");
        let (skeleton, hashes, computed) = self.check_upload(&up)?;
        let total: u64 = up.motions.iter().map(|f| f.bytes.len() as u64).sum::<u64>()
            + up.skeleton.as_ref().map_or(0, |f| f.bytes.len() as u64);
        // Blob + sidecar + task file + the database's share, roughly.
        if let Err(e) = self.store.ensure_space(total.saturating_mul(2) + (1 << 20)) {
            self.release_computed(&computed);
            return Err(e.into());
        }
        let mut pinned: Vec<String> = Vec::new();
        let stored = (|| -> Result<IngestSpec, Error> {
            let skeleton = match (skeleton, &up.skeleton) {
                (Some(rec), Some(f)) => {
                    self.store.put_blob_hashed(&rec.blob, &f.bytes, |_| {})?;
                    self.store.insert_skeleton(&rec)?;
                    Some((rec.blob, rec.file_name))
                }
                _ => None,
            };
            let mut items = Vec::with_capacity(up.motions.len());
            for (f, blob) in up.motions.iter().zip(hashes) {
                self.store.put_blob_hashed(&blob, &f.bytes, |h| {
                    self.tasks.pin(h);
                    pinned.push(h.to_string());
                })?;
                items.push(ItemSpec {
                    file_name: base_name(&f.name),
                    blob,
                });
            }
            Ok(IngestSpec {
                items,
                skeleton,
                skeleton_id: up.skeleton_id.clone(),
                name: up.name.clone(),
                label: up.label.clone(),
                fps: up.fps,
                joint_map: up.joint_map.clone(),
                unit: up.unit,
                marker_map: up.marker_map.clone(),
                max_gap_s: up.max_gap_s,
            })
        })()
        .and_then(|spec| self.tasks.create("ingest", spec));
        match &stored {
            Ok(task) => {
                self.computed.lock().insert(task.id.clone(), computed);
            }
            Err(_) => self.release_computed(&computed),
        }
        if stored.is_err() {
            // Nothing was acknowledged: the blobs may go again (a concurrent
            // upload of the same bytes holds its own pin).
            for h in &pinned {
                self.tasks.unpin(h);
                let _ = self
                    .store
                    .remove_blob_if_unused(h, |h| self.tasks.is_pinned(h));
            }
        }
        stored
    }

    /// Runs a task on one of the `ingest.workers` workers, in queue order.
    /// A task stopped by a full disk waits and tries again (its bytes are
    /// kept); any other engine failure fails it with the reason.
    pub(super) fn spawn_task(self: &Arc<Self>, id: String) {
        let engine = self.clone();
        tokio::spawn(async move {
            let Ok(_permit) = engine.workers.clone().acquire_owned().await else {
                return;
            };
            let mut wait = std::time::Duration::from_secs(1);
            loop {
                if engine.is_stopping() {
                    // Left enqueued: it runs at the next start.
                    return;
                }
                let running = engine.running.enter();
                let result = engine.run_task(&id).await;
                drop(running);
                match result {
                    Ok(true) => break,
                    Ok(false) => return, // stopped at shutdown: resumes at the next start
                    Err(e) if is_no_space(&e) => {
                        tracing::warn!(task = %id, "disk full: the task waits for space");
                        let _ = engine
                            .tasks
                            .update(&id, false, |t| t.state = TaskState::Enqueued);
                        tokio::time::sleep(wait).await;
                        wait = (wait * 2).min(std::time::Duration::from_secs(30));
                    }
                    Err(e) => {
                        tracing::error!(task = %id, error = %e, "ingest task failed");
                        let _ = engine.tasks.update(&id, true, |t| {
                            t.state = TaskState::Failed;
                            t.finished_at = Some(now_s());
                            t.errors.push(
                                FileError {
                                    file: String::new(),
                                    line: None,
                                    reason: Reason::Internal,
                                    message: public_message(&e),
                                }
                                .into(),
                            );
                        });
                        engine.unpin_rest(&id);
                        engine.forget_computed(&id);
                        break;
                    }
                }
            }
            engine.tasks.release();
            if engine.tasks.active() == 0 {
                // The backlog is gone: give its memory back to the system.
                let _ = engine.blocking(release_free_memory).await;
            }
        });
    }

    fn unpin_rest(&self, id: &str) {
        if let (Ok(spec), Ok(view)) = (self.tasks.spec(id), self.tasks.get(id)) {
            for it in spec.items.iter().skip(view.progress.done) {
                self.tasks.unpin(&it.blob);
            }
        }
    }

    /// Stores the items of a task not stored yet, [`BATCH_ITEMS`] at a
    /// time (one group commit each). Returns false when it stopped early
    /// because the server is shutting down. The task is marked done once a
    /// query snapshot with its motions is published, so that a client that
    /// saw it succeed finds its motions in queries.
    async fn run_task(self: &Arc<Self>, id: &str) -> Result<bool, Error> {
        let spec = Arc::new(self.tasks.spec(id)?);
        let view = self
            .tasks
            .update(id, false, |t| t.state = TaskState::Processing)?;
        let mut first = view.progress.done;
        while first < spec.items.len() {
            if self.is_stopping() {
                return Ok(false);
            }
            let end = (first + BATCH_ITEMS).min(spec.items.len());
            let engine = self.clone();
            let (spec2, id2) = (spec.clone(), id.to_string());
            // An engine error leaves the batch's items pinned: the task runs
            // them again (or fails and unpins the rest, `spawn_task`).
            let prepared = self
                .cpu(move || engine.prepare_items(&id2, &spec2, first..end))
                .await??;
            let (engine, id2) = (self.clone(), id.to_string());
            let outcomes = self
                .blocking(move || engine.commit_items(&id2, prepared))
                .await??;
            for o in &outcomes {
                match o {
                    Ok(stored) if stored.fresh => self.metrics.ingested(stored.frames),
                    Ok(_) => {}
                    Err(_) => self.metrics.ingest_failed(),
                }
            }
            self.tasks.update(id, false, |t| {
                t.progress.done = end;
                for o in outcomes {
                    match o {
                        Ok(stored) => {
                            t.progress.frames += stored.frames;
                            if stored.fresh {
                                t.motion_ids.push(stored.id);
                            } else {
                                t.duplicates.push(stored.id);
                            }
                        }
                        Err(fe) => t.errors.push(fe.into()),
                    }
                }
            })?;
            for it in &spec.items[first..end] {
                self.tasks.unpin(&it.blob);
            }
            first = end;
        }
        self.forget_computed(id);
        let generation = self.index_generation();
        let engine = self.clone();
        let id = id.to_string();
        // The worker goes on with the next task meanwhile.
        tokio::spawn(async move {
            // Bounded: a publisher that keeps failing (logged) delays the
            // end of a task, never hides it.
            let _ = tokio::time::timeout(
                std::time::Duration::from_secs(60),
                engine.wait_published(generation),
            )
            .await;
            let done = engine.tasks.update(&id, true, |t| {
                t.state = if t.errors.is_empty() {
                    TaskState::Succeeded
                } else {
                    TaskState::Failed
                };
                t.finished_at = Some(now_s());
            });
            if let Err(e) = done {
                // Left processing: it ends at the next start.
                tracing::error!(task = %id, error = %e, "could not record the end of a task");
            }
        });
        Ok(true)
    }

    /// Reads items `range` of a task back from their blobs (each checked
    /// against its hash) and computes their features in parallel (CPU
    /// pool), for [`Engine::commit_items`]. An item a crash already stored
    /// for this task is recognised by the task recorded with it. A file's
    /// own fault is its item's error; an engine error fails the batch.
    fn prepare_items(
        &self,
        task: &str,
        spec: &IngestSpec,
        range: std::ops::Range<usize>,
    ) -> Result<Batch, Error> {
        use rayon::prelude::*;
        super::faults::hit("ingest.item");
        // what was computed at accept, taken (its frames go back to the budget)
        let taken: Option<(Vec<Option<Computed>>, Option<String>)> =
            self.computed.lock().get_mut(task).map(|c| {
                let items = c
                    .items
                    .get_mut(range.clone())
                    .map(|r| r.iter_mut().map(Option::take).collect())
                    .unwrap_or_default();
                (items, c.skeleton_blob.clone())
            });
        if let Some((computed, skeleton_blob)) = taken {
            self.release_frames(computed.iter().flatten());
            if computed.len() == range.len() && computed.iter().all(Option::is_some) {
                return Ok(Batch {
                    items: computed
                        .into_par_iter()
                        .flatten()
                        .map(|c| self.prepared_from(task, c))
                        .collect(),
                    skeleton_blob,
                });
            }
            // some were not kept: the whole batch from the blobs
        }
        let skel_bytes = match &spec.skeleton {
            Some((blob, _)) => Some(self.store.get_blob(blob)?),
            None => None,
        };
        let items = &spec.items[range];
        let sh = match self.shared(
            spec.skeleton
                .as_ref()
                .zip(skel_bytes.as_deref())
                .map(|((_, name), b)| (name.as_str(), b)),
            spec.skeleton_id.as_deref(),
            SharedFields::of_spec(spec),
        ) {
            Ok(sh) => sh,
            Err(e) => {
                let msg = public_message(&e);
                return Ok(Batch {
                    items: items
                        .iter()
                        .map(|it| {
                            Err(ItemError::File(item_error(
                                it,
                                Reason::InvalidUpload,
                                msg.clone(),
                            )))
                        })
                        .collect(),
                    skeleton_blob: None,
                });
            }
        };
        Ok(Batch {
            items: items
                .par_iter()
                .map(|it| self.prepare_item(task, &sh, it))
                .collect(),
            skeleton_blob: sh.skeleton.as_ref().map(|s| s.1.blob.clone()),
        })
    }

    /// An item computed at accept, ready for the commit: as
    /// [`Engine::prepare_item`] makes it from the blob.
    fn prepared_from(&self, task: &str, c: Computed) -> Result<Prepared, ItemError> {
        if let Some(p) = self.already_stored(task, &c.key, c.rec.n_frames)? {
            return Ok(p);
        }
        Ok(Prepared::New {
            rec: Box::new(c.rec),
            key: c.key,
            features: c.features,
        })
    }

    /// Parses one item and computes its features, unless it is stored
    /// already.
    fn prepare_item(
        &self,
        task: &str,
        sh: &Shared<'_>,
        it: &ItemSpec,
    ) -> Result<Prepared, ItemError> {
        let bytes = match self.store.get_blob(&it.blob) {
            Ok(b) => b,
            Err(
                e @ (crate::store::StoreError::MissingBlob(_)
                | crate::store::StoreError::DamagedBlob(_)),
            ) => {
                return Err(ItemError::File(item_error(
                    it,
                    Reason::DamagedStore,
                    public_message(&e.into()),
                )))
            }
            Err(e) => return Err(ItemError::Engine(e.into())),
        };
        let item = self
            .parse_item(sh, &it.file_name, &bytes, &it.blob)
            .map_err(ItemError::File)?;
        drop(bytes);
        if let Some(p) = self.already_stored(task, &item.key, item.rec.n_frames)? {
            return Ok(p);
        }
        let c = item.compute();
        Ok(Prepared::New {
            rec: Box::new(c.rec),
            key: c.key,
            features: c.features,
        })
    }

    /// The item of content key `key` when it is stored already (by this
    /// task before a crash, or by another upload).
    fn already_stored(
        &self,
        task: &str,
        key: &str,
        frames: usize,
    ) -> Result<Option<Prepared>, ItemError> {
        Ok(match self.store.lookup_hash(key)? {
            Some(id) => Some(Prepared::Existing {
                ours: self.stored_by(&id, task)?,
                id,
                frames,
            }),
            None => None,
        })
    }

    /// Whether motion `id` was stored by `task` (a task resumed after a
    /// crash between its commit and its progress).
    fn stored_by(&self, id: &str, task: &str) -> Result<bool, Error> {
        if let (_, Some(t)) = self.store.motion_origin(id)? {
            return Ok(t == task);
        }
        // Stored by format 2: the task is in its sidecar.
        Ok(matches!(
            self.store.files().record(id)?,
            Some(Sidecar::Motion { task: Some(t), .. }) if t == task
        ))
    }

    /// The group commit of a batch: every new motion of it is stored and
    /// indexed together, under the catalogue lock.
    fn commit_items(
        &self,
        task: &str,
        batch: Batch,
    ) -> Result<Vec<Result<StoredItem, FileError>>, Error> {
        let Batch {
            items: prepared,
            skeleton_blob,
        } = batch;
        let _g = self.catalog.lock();
        let mut out: Vec<Option<Result<StoredItem, FileError>>> = Vec::new();
        let mut new: Vec<(usize, Box<MotionRecord>, String, FeatureMatrix)> = Vec::new();
        for p in prepared {
            let slot = out.len();
            out.push(None);
            match p {
                Err(ItemError::Engine(e)) => return Err(e),
                Err(ItemError::File(fe)) => out[slot] = Some(Err(fe)),
                Ok(Prepared::Existing { id, ours, frames }) => {
                    if ours && !self.is_indexed(&id) {
                        let rec = self.motion(&id)?;
                        let fm = self.features(&id, None)?;
                        self.index_add(&id, &rec.name, &fm)?;
                    }
                    out[slot] = Some(Ok(StoredItem {
                        id,
                        fresh: ours,
                        frames,
                    }));
                }
                Ok(Prepared::New { rec, key, features }) => {
                    new.push((slot, rec, key, features));
                }
            }
        }
        if !new.is_empty() {
            let motions: Vec<(&str, &str, &FeatureMatrix)> = new
                .iter()
                .map(|(_, rec, _, f)| (rec.id.as_str(), rec.name.as_str(), f))
                .collect();
            let mut st = self.write_index();
            // Documents first: their records go in the motions' transaction.
            let docs = self.index_documents(&mut st, &motions)?;
            let rows: Vec<NewMotion> = new
                .iter()
                .zip(&docs)
                .map(|((_, rec, key, f), (_, doc))| NewMotion {
                    // An AMC motion's skeleton blob (a BVH has none).
                    skeleton_blob: rec.skeleton_id.as_ref().and(skeleton_blob.clone()),
                    record: (**rec).clone(),
                    content_key: key.clone(),
                    task: Some(task.to_string()),
                    features: StoredFeatures::of(f),
                    index_doc: doc.clone(),
                })
                .collect();
            let committed = match self.store.insert_motions(&rows) {
                Ok(c) => c,
                Err(e) => {
                    self.index_commit(&mut st, &motions, &docs, &vec![false; rows.len()]);
                    return Err(e.into());
                }
            };
            self.index_commit(&mut st, &motions, &docs, &committed);
            drop(st);
            self.changed();
            for ((slot, rec, key, f), fresh) in new.into_iter().zip(committed) {
                let id = if fresh {
                    rec.id.clone()
                } else {
                    self.store
                        .lookup_hash(&key)?
                        .unwrap_or_else(|| rec.id.clone())
                };
                out[slot] = Some(Ok(StoredItem {
                    id,
                    fresh,
                    frames: f.n_frames(),
                }));
            }
        }
        Ok(out
            .into_iter()
            .map(|o| o.expect("every slot set"))
            .collect())
    }

    /// Queues the tasks a stop interrupted (called once at start-up).
    pub(super) fn resume_tasks(self: &Arc<Self>, ids: Vec<String>) {
        if !ids.is_empty() {
            tracing::info!(
                tasks = ids.len(),
                "resuming the upload tasks a stop interrupted"
            );
        }
        if tokio::runtime::Handle::try_current().is_err() {
            // Opened outside a runtime (a command line tool): the tasks stay
            // queued in the store for the next server start.
            return;
        }
        for id in ids {
            self.spawn_task(id);
        }
    }
}

/// The fields of an upload every file shares.
struct SharedFields<'a> {
    name: Option<&'a str>,
    label: Option<&'a str>,
    fps: Option<f64>,
    joint_map: Option<&'a str>,
    unit: Option<f64>,
    marker_map: Option<&'a str>,
    max_gap_s: Option<f64>,
}

impl<'a> SharedFields<'a> {
    fn of(up: &'a Upload) -> Self {
        SharedFields {
            name: up.name.as_deref(),
            label: up.label.as_deref(),
            fps: up.fps,
            joint_map: up.joint_map.as_deref(),
            unit: up.unit,
            marker_map: up.marker_map.as_deref(),
            max_gap_s: up.max_gap_s,
        }
    }

    fn of_spec(spec: &'a IngestSpec) -> Self {
        SharedFields {
            name: spec.name.as_deref(),
            label: spec.label.as_deref(),
            fps: spec.fps,
            joint_map: spec.joint_map.as_deref(),
            unit: spec.unit,
            marker_map: spec.marker_map.as_deref(),
            max_gap_s: spec.max_gap_s,
        }
    }
}

struct StoredItem {
    id: String,
    fresh: bool,
    frames: usize,
}

/// Most items of a task prepared (in parallel) and stored in one group
/// commit. A commit costs a few synced writes whatever its size (the group
/// file, its directory, the database flush: a few milliseconds on the
/// virtual disks measured), against about 2 ms of CPU per file of a few
/// hundred frames; 64 files make the commit a small share of the batch
/// while a batch holds at most 64 feature matrices in memory.
pub const BATCH_ITEMS: usize = 64;

/// A batch of items prepared for the group commit (CPU pool) and the blob
/// of their skeleton.
struct Batch {
    items: Vec<Result<Prepared, ItemError>>,
    skeleton_blob: Option<String>,
}

/// An item ready for the group commit.
enum Prepared {
    /// Its content key is stored already (`ours`: by this task, before a
    /// crash).
    Existing {
        id: String,
        ours: bool,
        frames: usize,
    },
    /// To store.
    New {
        rec: Box<MotionRecord>,
        key: String,
        features: FeatureMatrix,
    },
}

fn item_error(it: &ItemSpec, reason: Reason, message: String) -> FileError {
    FileError {
        file: it.file_name.clone(),
        line: None,
        reason,
        message,
    }
}

/// Why an item was not stored: its own fault (the task goes on), or the
/// engine's (the task stops, and runs again at the next start).
enum ItemError {
    File(FileError),
    Engine(Error),
}

impl From<crate::store::StoreError> for ItemError {
    fn from(e: crate::store::StoreError) -> Self {
        ItemError::Engine(e.into())
    }
}

impl From<Error> for ItemError {
    fn from(e: Error) -> Self {
        ItemError::Engine(e)
    }
}

/// Returns the allocator's free pages to the system (glibc keeps the heap
/// of a past backlog otherwise, so the resident size would stay at its
/// peak). Elsewhere a no-op.
fn release_free_memory() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: malloc_trim only walks the allocator's own free lists; it
    // takes the allocator's locks like any malloc call.
    unsafe {
        libc::malloc_trim(0);
    }
}

fn is_no_space(e: &Error) -> bool {
    match e {
        Error::Store(s) => s.is_no_space(),
        Error::InsufficientStorage(_) => true,
        _ => false,
    }
}

/// An error's message as a client may read it: no server paths.
pub(super) fn public_message(e: &Error) -> String {
    use crate::store::StoreError as S;
    match e {
        Error::Store(S::Io { .. } | S::Sled(_)) | Error::Internal(_) => {
            "internal storage error; see the server log".into()
        }
        Error::Store(S::NoSpace(_)) | Error::InsufficientStorage(_) => {
            "the disk is full; nothing more could be stored".into()
        }
        Error::Store(S::MissingBlob(h)) => format!("the stored file {h} is missing"),
        Error::Store(S::DamagedBlob(h)) => {
            format!("the stored file {h} is damaged (its bytes do not match its hash)")
        }
        e => e.to_string(),
    }
}
