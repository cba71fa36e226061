//! Tasks: long work answered 202 and followed through `GET /v1/tasks/{id}`.
//!
//! Task records live in memory and in the store's `tasks` tree, so they
//! survive restarts. A task still enqueued or processing when the server
//! stopped is marked failed at the next start ("interrupted"): its motions
//! were either stored whole or not at all.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use super::error::FileError;
use super::Error;
use crate::store::{now_s, StoreError};

/// Where a task is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct Progress {
    /// Items finished.
    pub done: usize,
    /// Items in all.
    pub total: usize,
    /// Frames processed so far.
    pub frames: usize,
}

/// A task as the API shows it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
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
    #[schema(value_type = Vec<FileError>)]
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
    /// Stable code.
    pub code: String,
    /// What is wrong.
    pub message: String,
}

impl From<FileError> for FileErrorRecord {
    fn from(e: FileError) -> Self {
        FileErrorRecord {
            file: e.file,
            line: e.line,
            code: e.code,
            message: e.message,
        }
    }
}

/// All tasks.
#[derive(Debug)]
pub struct Registry {
    tree: sled::Tree,
    map: Mutex<BTreeMap<String, TaskView>>,
    next: AtomicU64,
}

fn task_id(n: u64) -> String {
    format!("t{n:010}")
}

impl Registry {
    /// Loads the stored tasks; unfinished ones are marked failed (interrupted).
    pub fn open(tree: sled::Tree) -> Result<Registry, Error> {
        let mut map = BTreeMap::new();
        let mut max = 0u64;
        for kv in tree.iter() {
            let (k, v) = kv.map_err(StoreError::from)?;
            let mut t: TaskView = serde_json::from_slice(&v).map_err(|e| {
                StoreError::Corrupt(format!("task {}: {e}", String::from_utf8_lossy(&k)))
            })?;
            if let Some(n) = t.id.strip_prefix('t').and_then(|n| n.parse::<u64>().ok()) {
                max = max.max(n);
            }
            if matches!(t.state, TaskState::Enqueued | TaskState::Processing) {
                t.state = TaskState::Failed;
                t.finished_at = Some(now_s());
                t.errors.push(FileErrorRecord {
                    file: String::new(),
                    line: None,
                    code: "interrupted".into(),
                    message: "the server stopped before the task finished; items not listed in motion_ids were not stored".into(),
                });
                tree.insert(
                    t.id.as_bytes(),
                    serde_json::to_vec(&t).expect("tasks serialise"),
                )
                .map_err(StoreError::from)?;
            }
            map.insert(t.id.clone(), t);
        }
        Ok(Registry {
            tree,
            map: Mutex::new(map),
            next: AtomicU64::new(max + 1),
        })
    }

    fn persist(&self, t: &TaskView) -> Result<(), Error> {
        self.tree
            .insert(
                t.id.as_bytes(),
                serde_json::to_vec(t).expect("tasks serialise"),
            )
            .map_err(StoreError::from)?;
        Ok(())
    }

    /// A new enqueued task of `total` items.
    pub fn create(&self, kind: &str, total: usize) -> Result<TaskView, Error> {
        let id = task_id(self.next.fetch_add(1, Ordering::SeqCst));
        let t = TaskView {
            id: id.clone(),
            kind: kind.to_string(),
            state: TaskState::Enqueued,
            progress: Progress {
                done: 0,
                total,
                frames: 0,
            },
            motion_ids: Vec::new(),
            duplicates: Vec::new(),
            errors: Vec::new(),
            enqueued_at: now_s(),
            finished_at: None,
        };
        self.persist(&t)?;
        self.map.lock().expect("task lock").insert(id, t.clone());
        Ok(t)
    }

    /// Changes a task and stores the change.
    pub fn update(&self, id: &str, f: impl FnOnce(&mut TaskView)) -> Result<TaskView, Error> {
        let t = {
            let mut map = self.map.lock().expect("task lock");
            let t = map.get_mut(id).ok_or_else(|| Error::NotFound {
                what: "task",
                id: id.to_string(),
            })?;
            f(t);
            t.clone()
        };
        self.persist(&t)?;
        Ok(t)
    }

    /// One task.
    pub fn get(&self, id: &str) -> Result<TaskView, Error> {
        self.map
            .lock()
            .expect("task lock")
            .get(id)
            .cloned()
            .ok_or_else(|| Error::NotFound {
                what: "task",
                id: id.to_string(),
            })
    }

    /// The newest `limit` tasks, newest first.
    pub fn list(&self, limit: usize) -> Vec<TaskView> {
        self.map
            .lock()
            .expect("task lock")
            .values()
            .rev()
            .take(limit)
            .cloned()
            .collect()
    }
}
