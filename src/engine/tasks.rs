//! Tasks: long work answered 202 and followed through `GET /v1/tasks/{id}`.
//!
//! A task is one file in the store (`blobs/tasks/<id>.json`: its view and
//! the [`IngestSpec`] of what to store), written and synced together with
//! the upload's blobs *before* the upload is answered 202. So an accepted
//! upload survives any crash: at the next start, tasks still enqueued or
//! processing run again from their stored bytes ([`Registry::open`] returns
//! them), and items a crash already stored are recognised by their sidecar
//! record's task id, so a task reports exactly what it stored. Task ids
//! come from the highest id on disk and are never reused.
//!
//! The registry also holds the *pins*: blobs of accepted uploads not yet
//! stored as motions. A delete never removes a pinned blob, and pinning
//! happens under the blob's lock ([`crate::store::Files::put_blob_pinned`]).

use std::collections::{BTreeMap, HashMap};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use parking_lot::Mutex;
use serde::{Deserialize, Serialize};

use super::error::{FileError, Reason};
use super::Error;
use crate::store::{now_s, Store, StoreError};

/// Where a task is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskState {
    /// Waiting to run.
    Enqueued,
    /// Running.
    Processing,
    /// Done, every item stored (or already present).
    Succeeded,
    /// Done, some items failed (see `errors`).
    Failed,
}

/// Progress of a task.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Progress {
    /// Items finished.
    pub done: usize,
    /// Items in all.
    pub total: usize,
    /// Frames processed so far.
    pub frames: usize,
}

/// A task as the API shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TaskView {
    /// Task id.
    pub id: String,
    /// What the task does (`ingest`).
    pub kind: String,
    /// Where it is.
    pub state: TaskState,
    /// How far it got.
    pub progress: Progress,
    /// Motions stored by this task.
    pub motion_ids: Vec<String>,
    /// Uploads that were already stored, by their existing id.
    pub duplicates: Vec<String>,
    /// Items that failed.
    pub errors: Vec<FileErrorRecord>,
    /// When it was enqueued (seconds since the Unix epoch).
    pub enqueued_at: u64,
    /// When it finished.
    pub finished_at: Option<u64>,
}

/// A [`FileError`] as stored with a task.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FileErrorRecord {
    /// The file.
    pub file: String,
    /// The line, if any.
    pub line: Option<usize>,
    /// Why (stored by its serde name; a name this build does not know
    /// reads as [`Reason::Internal`]).
    pub code: Reason,
    /// What is wrong.
    pub message: String,
}

impl From<FileError> for FileErrorRecord {
    fn from(e: FileError) -> Self {
        FileErrorRecord {
            file: e.file,
            line: e.line,
            code: e.reason,
            message: e.message,
        }
    }
}

/// What an ingest task stores: everything needed to run it again from
/// the stored bytes alone.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IngestSpec {
    /// The motion files, in upload order.
    pub items: Vec<ItemSpec>,
    /// An uploaded ASF for the AMC files: `(blob, file name)`.
    pub skeleton: Option<(String, String)>,
    /// Or a stored skeleton's id.
    pub skeleton_id: Option<String>,
    /// Display name (single-motion uploads).
    pub name: Option<String>,
    /// Class label.
    pub label: Option<String>,
    /// Frame-rate override.
    pub fps: Option<f64>,
    /// Joint map text (BVH).
    pub joint_map: Option<String>,
    /// Metres per file unit (BVH, C3D).
    pub unit: Option<f64>,
    /// C3D: the marker map's name given at upload.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_map: Option<String>,
    /// C3D: the longest gap filled (seconds) given at upload.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_gap_s: Option<f64>,
}

/// One motion file of an [`IngestSpec`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ItemSpec {
    /// File name as uploaded (base name).
    pub file_name: String,
    /// Its blob.
    pub blob: String,
}

/// A task file: the view the API shows and what to run.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct TaskFile {
    #[serde(flatten)]
    view: TaskView,
    /// What to store (absent in tasks migrated from format 1).
    #[serde(default)]
    spec: Option<IngestSpec>,
}

/// All tasks.
#[derive(Debug)]
pub struct Registry {
    store: Store,
    map: Mutex<BTreeMap<String, TaskFile>>,
    next: AtomicU64,
    /// Blob → accepted items not yet stored that use it.
    pins: Mutex<HashMap<String, usize>>,
    /// Tasks enqueued or processing.
    active: AtomicUsize,
}

fn task_id(n: u64) -> String {
    format!("t{n:010}")
}

fn encode(t: &TaskFile) -> Vec<u8> {
    serde_json::to_vec_pretty(t).expect("tasks serialise")
}

impl Registry {
    /// Loads the task files. Returns the registry and the ids of the tasks
    /// to run again (enqueued or processing when the server stopped), oldest
    /// first. A task without a spec (format 1) that was unfinished is marked
    /// failed ("interrupted").
    pub fn open(store: Store) -> Result<(Registry, Vec<String>), Error> {
        let mut map = BTreeMap::new();
        let mut max = 0u64;
        let mut resume = Vec::new();
        let mut pins: HashMap<String, usize> = HashMap::new();
        for (name, bytes) in store.files().tasks()? {
            let mut t: TaskFile = serde_json::from_slice(&bytes)
                .map_err(|e| StoreError::Corrupt(format!("task file {name}: {e}")))?;
            if let Some(n) = t
                .view
                .id
                .strip_prefix('t')
                .and_then(|n| n.parse::<u64>().ok())
            {
                max = max.max(n);
            }
            if matches!(t.view.state, TaskState::Enqueued | TaskState::Processing) {
                match &t.spec {
                    Some(spec) => {
                        t.view.state = TaskState::Enqueued;
                        for it in &spec.items[t.view.progress.done.min(spec.items.len())..] {
                            *pins.entry(it.blob.clone()).or_default() += 1;
                        }
                        resume.push(t.view.id.clone());
                    }
                    None => {
                        t.view.state = TaskState::Failed;
                        t.view.finished_at = Some(now_s());
                        t.view.errors.push(FileErrorRecord {
                            file: String::new(),
                            line: None,
                            code: Reason::Interrupted,
                            message: "the server stopped before the task finished; items not listed in motion_ids were not stored".into(),
                        });
                        store.files().put_task(&t.view.id, &encode(&t), true)?;
                    }
                }
            }
            map.insert(t.view.id.clone(), t);
        }
        let registry = Registry {
            store,
            map: Mutex::new(map),
            next: AtomicU64::new(max + 1),
            pins: Mutex::new(pins),
            active: AtomicUsize::new(resume.len()),
        };
        Ok((registry, resume))
    }

    /// Claims a place in the queue, or `None` when `capacity` tasks are
    /// already enqueued or processing. Give it back with [`Registry::release`]
    /// if the task is not created.
    pub fn try_reserve(&self, capacity: usize) -> bool {
        self.active
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| {
                (n < capacity).then_some(n + 1)
            })
            .is_ok()
    }

    /// Gives back a place (a task finished, or was never created).
    pub fn release(&self) {
        let _ = self
            .active
            .fetch_update(Ordering::SeqCst, Ordering::SeqCst, |n| n.checked_sub(1));
    }

    /// Tasks enqueued or processing.
    pub fn active(&self) -> usize {
        self.active.load(Ordering::SeqCst)
    }

    /// Pins a blob for an accepted item.
    pub fn pin(&self, blob: &str) {
        *self.pins.lock().entry(blob.to_string()).or_default() += 1;
    }

    /// Drops one pin of a blob.
    pub fn unpin(&self, blob: &str) {
        let mut pins = self.pins.lock();
        if let Some(n) = pins.get_mut(blob) {
            *n -= 1;
            if *n == 0 {
                pins.remove(blob);
            }
        }
    }

    /// Whether an accepted item not yet stored uses the blob.
    pub fn is_pinned(&self, blob: &str) -> bool {
        self.pins.lock().contains_key(blob)
    }

    /// A new enqueued ingest task for `spec`, its file written and synced.
    pub fn create(&self, kind: &str, spec: IngestSpec) -> Result<TaskView, Error> {
        let id = task_id(self.next.fetch_add(1, Ordering::SeqCst));
        let view = TaskView {
            id: id.clone(),
            kind: kind.to_string(),
            state: TaskState::Enqueued,
            progress: Progress {
                done: 0,
                total: spec.items.len(),
                frames: 0,
            },
            motion_ids: Vec::new(),
            duplicates: Vec::new(),
            errors: Vec::new(),
            enqueued_at: now_s(),
            finished_at: None,
        };
        let t = TaskFile {
            view: view.clone(),
            spec: Some(spec),
        };
        self.store.files().put_task(&id, &encode(&t), true)?;
        self.map.lock().insert(id, t);
        Ok(view)
    }

    /// What a task stores.
    pub fn spec(&self, id: &str) -> Result<IngestSpec, Error> {
        self.map
            .lock()
            .get(id)
            .and_then(|t| t.spec.clone())
            .ok_or_else(|| Error::NotFound {
                what: "task",
                id: id.to_string(),
            })
    }

    /// Changes a task and writes its file (synced when `durable`, e.g. when
    /// it finishes; progress in between needs no sync: a crash re-derives it).
    pub fn update(
        &self,
        id: &str,
        durable: bool,
        f: impl FnOnce(&mut TaskView),
    ) -> Result<TaskView, Error> {
        let (view, bytes) = {
            let mut map = self.map.lock();
            let t = map.get_mut(id).ok_or_else(|| Error::NotFound {
                what: "task",
                id: id.to_string(),
            })?;
            f(&mut t.view);
            (t.view.clone(), encode(t))
        };
        self.store.files().put_task(id, &bytes, durable)?;
        Ok(view)
    }

    /// One task.
    pub fn get(&self, id: &str) -> Result<TaskView, Error> {
        self.map
            .lock()
            .get(id)
            .map(|t| t.view.clone())
            .ok_or_else(|| Error::NotFound {
                what: "task",
                id: id.to_string(),
            })
    }

    /// Tasks `offset..offset + limit`, newest first (task ids grow with
    /// every task).
    pub fn list(&self, offset: usize, limit: usize) -> super::Listing<TaskView> {
        let map = self.map.lock();
        super::Listing::of(map.values().rev(), offset, limit).map(|t| t.view.clone())
    }
}
