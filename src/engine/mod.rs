//! The engine: the store, the CPU pool and the task queue behind the HTTP API.
//!
//! CPU work (parsing, forward kinematics, features) runs on a dedicated rayon
//! pool and is awaited through a oneshot channel ([`Engine::cpu`]), so tokio
//! workers never block on it. Uploads are parsed while the request waits, so
//! a bad file is answered 400 with its line number and nothing is stored;
//! the rest (kinematics, features, storage) runs as a [`tasks`] task, answered
//! 202 with the task's id (meilisearch style).

mod error;
mod ingest;
pub mod metrics;
pub mod query;
pub mod tasks;
pub mod templates;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, RwLock};

pub use error::{Error, FileError};
pub use ingest::{NamedFile, Upload};
pub use tasks::{TaskState, TaskView};

use crate::config::Config;
use crate::features::{FeatureMatrix, FeatureSet};
use crate::mocap::load::{load_amc, load_motion, LoadOptions, Source};
use crate::mocap::{JointMap, Motion};
use crate::store::{MotionRecord, Store, StoredFeatures};

/// Shared state of a running relmo.
pub struct Engine {
    config: Config,
    store: Store,
    pool: rayon::ThreadPool,
    tasks: tasks::Registry,
    metrics: metrics::Metrics,
    ready: AtomicBool,
    index: RwLock<query::IndexState>,
}

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("data_dir", &self.config.store.data_dir)
            .finish()
    }
}

/// A page of motions.
#[derive(Debug, Clone, serde::Serialize, utoipa::ToSchema)]
pub struct MotionPage {
    /// The motions of this page, in id order.
    pub results: Vec<MotionRecord>,
    /// Offset of the first result.
    pub offset: usize,
    /// Page size asked for.
    pub limit: usize,
    /// Matching motions in all.
    pub total: usize,
}

impl Engine {
    /// Opens the store under `config.store.data_dir` and starts the pool.
    pub fn open(config: Config) -> Result<Arc<Engine>, Error> {
        let store = Store::open(&config.store.data_dir)?;
        let threads = if config.ingest.threads == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            config.ingest.threads
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("relmo-cpu-{i}"))
            .build()
            .map_err(|e| Error::Internal(format!("cpu pool: {e}")))?;
        let tasks = tasks::Registry::open(store.trees().tasks.clone())?;
        let index = RwLock::new(query::open_index(&store)?);
        let engine = Arc::new(Engine {
            config,
            store,
            pool,
            tasks,
            metrics: metrics::Metrics::default(),
            ready: AtomicBool::new(false),
            index,
        });
        engine.ready.store(true, Ordering::SeqCst);
        Ok(engine)
    }

    /// The configuration it runs with.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The store.
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// Counters for `/metrics`.
    pub fn metrics(&self) -> &metrics::Metrics {
        &self.metrics
    }

    /// True once the store is open and checked.
    pub fn is_ready(&self) -> bool {
        self.ready.load(Ordering::SeqCst)
    }

    /// Runs `f` on the CPU pool and awaits its result without blocking a tokio worker.
    pub async fn cpu<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, Error> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        self.pool.spawn(move || {
            let _ = tx.send(f());
        });
        rx.await
            .map_err(|_| Error::Internal("a cpu task panicked".into()))
    }

    /// Runs a blocking store operation off the tokio workers.
    pub async fn blocking<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, Error> {
        tokio::task::spawn_blocking(f)
            .await
            .map_err(|_| Error::Internal("a store task panicked".into()))
    }

    /// A page of motions, optionally only those with `label`.
    pub fn list_motions(
        &self,
        offset: usize,
        limit: usize,
        label: Option<&str>,
    ) -> Result<MotionPage, Error> {
        let all: Vec<MotionRecord> = self
            .store
            .motions()?
            .into_iter()
            .filter(|m| label.is_none_or(|l| m.label.as_deref() == Some(l)))
            .collect();
        let total = all.len();
        let results = all.into_iter().skip(offset).take(limit).collect();
        Ok(MotionPage {
            results,
            offset,
            limit,
            total,
        })
    }

    /// One motion.
    pub fn motion(&self, id: &str) -> Result<MotionRecord, Error> {
        self.store.motion(id)?.ok_or_else(|| Error::NotFound {
            what: "motion",
            id: id.to_string(),
        })
    }

    /// A motion's feature matrix at its native rate, or decimated to `fps`.
    pub fn features(&self, id: &str, fps: Option<f64>) -> Result<FeatureMatrix, Error> {
        let f: StoredFeatures = self.store.features(id)?.ok_or_else(|| Error::NotFound {
            what: "motion",
            id: id.to_string(),
        })?;
        let m = FeatureMatrix::from_rows(
            f.fps,
            f.rows,
            f.mask,
            FeatureSet::standard().mirror_permutation(),
        );
        Ok(match fps {
            Some(r) => m.decimate_to(r),
            None => m,
        })
    }

    /// Deletes a motion.
    pub fn delete_motion(&self, id: &str) -> Result<(), Error> {
        let rec = self.motion(id)?;
        let key = ingest::content_key_of(self, &rec)?;
        if !self.store.delete_motion(id, &key)? {
            return Err(Error::NotFound {
                what: "motion",
                id: id.to_string(),
            });
        }
        self.index_remove(id)?;
        self.store.flush()?;
        Ok(())
    }

    /// A stored ASF skeleton: its record and the parsed skeleton.
    pub fn stored_skeleton(
        &self,
        id: &str,
    ) -> Result<(crate::store::SkeletonRecord, Arc<crate::mocap::Skeleton>), Error> {
        let rec = self.store.skeleton(id)?.ok_or_else(|| Error::NotFound {
            what: "skeleton",
            id: id.to_string(),
        })?;
        let bytes = self.store.get_blob(&rec.blob)?;
        let skel = crate::mocap::load::load_skeleton(Source {
            name: &rec.file_name,
            bytes: &bytes,
        })?
        .value;
        Ok((rec, skel))
    }

    /// Re-reads a stored motion from its blobs (for trajectories and reindexing).
    pub fn reload(&self, rec: &MotionRecord) -> Result<Motion, Error> {
        let bytes = self.store.get_blob(&rec.motion_blob)?;
        let joint_map = rec
            .joint_map
            .as_deref()
            .map(|t| JointMap::parse(t, "joint_map"))
            .transpose()?;
        let opts = LoadOptions {
            fps: rec.fps_override,
            metres_per_unit: rec.unit,
            joint_map,
        };
        let src = Source {
            name: &rec.name,
            bytes: &bytes,
        };
        let parsed = match &rec.skeleton_id {
            Some(sid) => {
                let (_, skel) = self.stored_skeleton(sid)?;
                let mut p = load_amc(src, skel, Vec::new())?;
                if let Some(fps) = rec.fps_override {
                    p.value.set_fps(fps);
                }
                p
            }
            None => load_motion(src, None, &opts)?,
        };
        Ok(parsed.value)
    }

    /// The task registry.
    pub fn tasks(&self) -> &tasks::Registry {
        &self.tasks
    }

    /// Flushes the store (graceful shutdown).
    pub fn shutdown(&self) -> Result<(), Error> {
        self.ready.store(false, Ordering::SeqCst);
        self.store.flush()?;
        Ok(())
    }
}

/// What `reindex` did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReindexReport {
    /// Motions whose features were recomputed from their files.
    pub motions: usize,
    /// Frames processed.
    pub frames: usize,
}

impl Engine {
    /// Rebuilds everything derived from the stored files: every motion's
    /// feature matrix (parse → FK → features on the CPU pool) and the index.
    pub fn reindex(&self) -> Result<ReindexReport, Error> {
        use rayon::prelude::*;
        let motions = self.store.motions()?;
        let set = FeatureSet::standard();
        let computed: Vec<Result<(String, StoredFeatures, usize), Error>> =
            self.pool.install(|| {
                motions
                    .par_iter()
                    .map(|rec| {
                        let m = self.reload(rec)?;
                        let jm = rec
                            .joint_map
                            .as_deref()
                            .map(|t| JointMap::parse(t, "joint_map"))
                            .transpose()?;
                        let st = crate::mocap::load::standard_trajectories(&m, jm.as_ref())?;
                        let f = set.compute(&st);
                        Ok((
                            rec.id.clone(),
                            StoredFeatures {
                                fps: f.fps(),
                                mask: f.feature_mask(),
                                rows: f.rows().to_vec(),
                            },
                            m.n_frames(),
                        ))
                    })
                    .collect()
            });
        let mut frames = 0;
        for c in computed {
            let (id, f, n) = c?;
            self.store.put_features(&id, &f)?;
            frames += n;
        }
        self.store
            .trees()
            .meta
            .remove("index")
            .map_err(crate::store::StoreError::from)?;
        *self.index.write().expect("index lock") = query::open_index(&self.store)?;
        self.store.flush()?;
        Ok(ReindexReport {
            motions: motions.len(),
            frames,
        })
    }
}
