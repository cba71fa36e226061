//! The engine: the store, the CPU pool and the task queue behind the HTTP API.
//!
//! CPU work (parsing, forward kinematics, features) runs on a dedicated rayon
//! pool and is awaited through a oneshot channel ([`Engine::cpu`]), so tokio
//! workers never block on it. Uploads are parsed while the request waits, so
//! a bad file is answered 400 with its line number and nothing is stored;
//! the rest (kinematics, features, storage) runs as a [`tasks`] task, answered
//! 202 with the task's id (meilisearch style).

mod error;
pub mod faults;
mod ingest;
pub mod metrics;
pub mod query;
pub mod range;
mod rebuild;
pub mod tasks;
pub mod templates;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

pub use error::{Error, FileError, Reason};
pub use ingest::{NamedFile, Upload};
pub use rebuild::rebuild;
pub use tasks::{TaskState, TaskView};

use crate::config::Config;
use crate::features::FeatureMatrix;
use crate::mocap::load::Source;
use crate::mocap::{JointMap, Motion};
use crate::store::{MotionRecord, OpenOptions, Store, StoreError, StoredFeatures};

/// Shared state of a running relmo.
pub struct Engine {
    config: Config,
    store: Store,
    pool: rayon::ThreadPool,
    tasks: tasks::Registry,
    metrics: metrics::Metrics,
    ready: AtomicBool,
    /// The writer side of the index.
    index: parking_lot::Mutex<query::IndexState>,
    /// The query snapshot queries read ([`Engine::publish`]).
    published: arc_swap::ArcSwap<query::Snapshot>,
    /// The generation of the published snapshot, for those who wait for it.
    published_gen: tokio::sync::watch::Sender<u64>,
    /// Wakes the publisher after a change.
    publisher: Arc<tokio::sync::Notify>,
    /// Whether the publisher runs (else changes publish at once).
    publisher_running: AtomicBool,
    /// Held by [`Engine::publish`]: one snapshot is built at a time.
    publishing: parking_lot::Mutex<()>,
    /// Permits of the `ingest.workers` task workers.
    workers: Arc<tokio::sync::Semaphore>,
    /// MiB of request bodies being read and parsed (`ingest.max_inflight_mb`).
    inflight: Arc<tokio::sync::Semaphore>,
    /// Tasks running now (SIGTERM waits for them).
    running: Running,
    /// Set by [`Engine::drain`]: no new uploads, no new task items.
    stopping: AtomicBool,
    /// Serialises catalogue + index changes (a delete racing a re-upload of
    /// the same motion must leave both agreeing).
    catalog: parking_lot::Mutex<()>,
    /// The stored templates, decoded ([`templates`] module docs).
    template_cache: templates::TemplateCache,
    /// Items computed while their uploads were checked, by task
    /// ([`ingest::ComputedTask`]), and the frames they hold.
    computed: parking_lot::Mutex<std::collections::HashMap<String, ingest::ComputedTask>>,
    computed_frames: std::sync::atomic::AtomicUsize,
}

/// A count of running tasks with a guard that decrements it.
#[derive(Debug, Default)]
struct Running(std::sync::atomic::AtomicUsize);

struct RunningGuard<'a>(&'a Running);

impl Running {
    fn enter(&self) -> RunningGuard<'_> {
        self.0.fetch_add(1, Ordering::SeqCst);
        RunningGuard(self)
    }

    fn get(&self) -> usize {
        self.0.load(Ordering::SeqCst)
    }
}

impl Drop for RunningGuard<'_> {
    fn drop(&mut self) {
        self.0 .0.fetch_sub(1, Ordering::SeqCst);
    }
}

/// A claim on the in-flight body budget (`ingest.max_inflight_mb`),
/// released when dropped.
#[derive(Debug)]
pub struct Admission(#[allow(dead_code)] tokio::sync::OwnedSemaphorePermit);

impl std::fmt::Debug for Engine {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Engine")
            .field("data_dir", &self.config.store.data_dir)
            .finish()
    }
}

/// One page of a list: the items from an offset on, and how many the
/// whole list has.
#[derive(Debug, Clone, PartialEq)]
pub struct Listing<T> {
    /// The items of the page, in the list's order.
    pub items: Vec<T>,
    /// Items of the whole list.
    pub total: usize,
}

impl<T> Listing<T> {
    /// Items `offset..offset + limit` of `all` (the whole list, in order).
    pub fn of<I: ExactSizeIterator<Item = T>>(
        all: impl IntoIterator<IntoIter = I>,
        offset: usize,
        limit: usize,
    ) -> Listing<T> {
        let all = all.into_iter();
        let total = all.len();
        Listing {
            items: all.skip(offset).take(limit).collect(),
            total,
        }
    }

    /// The same page with every item changed by `f`.
    pub fn map<U>(self, f: impl FnMut(T) -> U) -> Listing<U> {
        Listing {
            items: self.items.into_iter().map(f).collect(),
            total: self.total,
        }
    }
}

/// Which motions [`Engine::list_motions`] lists, and in which order.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MotionFilter {
    /// Only motions with exactly this label.
    pub label: Option<String>,
    /// Only motions whose name or label contains this text, ignoring case.
    pub q: Option<String>,
    /// The order.
    pub sort: MotionSort,
    /// Largest first (ties stay in id order).
    pub descending: bool,
}

/// The order of a motion list.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum MotionSort {
    /// By id (the store's order).
    #[default]
    Id,
    /// By name, ignoring case.
    Name,
    /// By label, ignoring case; unlabelled motions last either way.
    Label,
    /// By duration.
    Duration,
    /// By the time they were stored.
    Created,
}

impl MotionFilter {
    /// Sorts `motions` (given in id order) by [`MotionFilter::sort`]; the
    /// sorts are stable, so equal keys keep their id order, also when
    /// descending.
    pub fn sort_motions(&self, motions: &mut [MotionRecord]) {
        let desc = self.descending;
        let rev = |o: std::cmp::Ordering| if desc { o.reverse() } else { o };
        match self.sort {
            MotionSort::Id if desc => motions.reverse(),
            MotionSort::Id => {}
            MotionSort::Name => motions.sort_by_cached_key(|m| Keyed(m.name.to_lowercase(), desc)),
            MotionSort::Label => motions.sort_by_cached_key(|m| {
                let k = m.label.as_deref().map(str::to_lowercase);
                (k.is_none(), Keyed(k, desc))
            }),
            MotionSort::Duration => {
                motions.sort_by(|a, b| rev(a.duration_s.total_cmp(&b.duration_s)))
            }
            MotionSort::Created => motions.sort_by(|a, b| rev(a.created_at.cmp(&b.created_at))),
        }
    }
}

/// A sort key compared in reverse when its flag is set.
#[derive(PartialEq, Eq)]
struct Keyed<K>(K, bool);

impl<K: Ord> PartialOrd for Keyed<K> {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl<K: Ord> Ord for Keyed<K> {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        let o = self.0.cmp(&other.0);
        if self.1 {
            o.reverse()
        } else {
            o
        }
    }
}

/// A page of motions ([`Engine::list_motions`]).
#[derive(Debug, Clone, PartialEq)]
pub struct MotionListing {
    /// The page, and how many motions the filter keeps.
    pub page: Listing<MotionRecord>,
    /// The summed duration (s) of every motion the filter keeps.
    pub total_duration_s: f64,
    /// Every label of the catalogue (whatever the filter), with its number
    /// of motions, by label.
    pub labels: Vec<(String, usize)>,
}

/// A stored skeleton as the engine lists it.
#[derive(Debug, Clone, PartialEq)]
pub struct SkeletonInfo {
    /// Its record.
    pub record: crate::store::SkeletonRecord,
    /// Catalogued motions that use it.
    pub n_motions: usize,
    /// The standard joints its bones do not give (empty: every one), or
    /// `None` when its file does not read.
    pub missing_standard_joints: Option<Vec<String>>,
}

impl Engine {
    /// Opens the store under `config.store.data_dir` and starts the pool.
    /// Tasks that a stop interrupted are queued again; a database that does
    /// not open is moved aside (`db.damaged-<time>/`, never deleted) and
    /// rebuilt from the stored files. Must be called inside a tokio runtime.
    pub fn open(config: Config) -> Result<Arc<Engine>, Error> {
        let opts = OpenOptions {
            min_free_mb: config.store.min_free_mb,
        };
        let dir = config.store.data_dir.clone();
        let store = match Store::open_with(&dir, opts) {
            Err(StoreError::DamagedDb(why)) => {
                let aside = dir.join(format!("db.damaged-{}", crate::store::now_s()));
                tracing::error!(error = %why, moved_to = %aside.display(),
                    "the database does not open; it is kept aside and rebuilt from the stored files");
                std::fs::rename(dir.join("db"), &aside)
                    .map_err(|e| StoreError::from_io(&aside, e))?;
                let report = rebuild::rebuild(&config)?;
                tracing::warn!(
                    motions = report.motions,
                    skipped = report.skipped.len(),
                    "store rebuilt from its files"
                );
                Store::open_with(&dir, opts)?
            }
            other => other?,
        };
        let threads = if config.ingest.threads == 0 {
            std::thread::available_parallelism()
                .map(|n| n.get())
                .unwrap_or(1)
        } else {
            config.ingest.threads
        };
        faults::arm_from_env();
        // Closures run through `cpu` catch their own panics; this handler
        // sees those of any other job spawned on the pool (without it rayon
        // aborts the process).
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .thread_name(|i| format!("relmo-cpu-{i}"))
            .panic_handler(|p| {
                tracing::error!(panic = %faults::panic_message(p.as_ref()), "a job on the cpu pool panicked");
            })
            .build()
            .map_err(|e| Error::Internal(format!("cpu pool: {e}")))?;
        let (tasks, resume) = tasks::Registry::open(store.clone())?;
        let state = query::open_index(&store, false)?;
        let t0 = std::time::Instant::now();
        let snap = pool.install(|| state.snapshot());
        tracing::info!(
            motions = snap.doc_of.len(),
            ms = t0.elapsed().as_millis() as u64,
            "snapshot built"
        );
        let (published_gen, _) = tokio::sync::watch::channel(snap.generation);
        let index = parking_lot::Mutex::new(state);
        let workers = Arc::new(tokio::sync::Semaphore::new(config.ingest.workers.max(1)));
        let inflight = Arc::new(tokio::sync::Semaphore::new(
            usize::try_from(config.ingest.max_inflight_mb)
                .unwrap_or(usize::MAX)
                .min(tokio::sync::Semaphore::MAX_PERMITS),
        ));
        let template_cache = templates::TemplateCache::open(&store, config.limits.max_example_s);
        let engine = Arc::new(Engine {
            config,
            store,
            pool,
            tasks,
            metrics: metrics::Metrics::default(),
            ready: AtomicBool::new(false),
            index,
            published: arc_swap::ArcSwap::from_pointee(snap),
            published_gen,
            publisher: Arc::new(tokio::sync::Notify::new()),
            publisher_running: AtomicBool::new(false),
            publishing: parking_lot::Mutex::new(()),
            workers,
            inflight,
            running: Running::default(),
            stopping: AtomicBool::new(false),
            catalog: parking_lot::Mutex::new(()),
            template_cache,
            computed: parking_lot::Mutex::new(std::collections::HashMap::new()),
            computed_frames: std::sync::atomic::AtomicUsize::new(0),
        });
        engine.start_publisher();
        engine.resume_tasks(resume);
        engine.ready.store(true, Ordering::SeqCst);
        Ok(engine)
    }

    /// Claims `bytes` of the in-flight body budget before a body is read,
    /// or answers 503 (with Retry-After) when it is spent.
    pub fn admit(&self, bytes: u64) -> Result<Admission, Error> {
        let mib = u32::try_from(bytes.div_ceil(1 << 20).max(1)).unwrap_or(u32::MAX);
        let full = || Error::Unavailable {
            message: format!(
                "too many request bodies are being read (ingest.max_inflight_mb = {}); retry later",
                self.config.ingest.max_inflight_mb
            ),
            retry_after_s: self.config.ingest.retry_after_s,
        };
        if u64::from(mib) > self.config.ingest.max_inflight_mb {
            // It could never be admitted: not a matter of waiting.
            return Err(Error::LimitExceeded {
                limit: "ingest.max_inflight_mb",
                message: format!(
                    "a body of {mib} MiB is larger than the whole in-flight budget of {} MiB",
                    self.config.ingest.max_inflight_mb
                ),
            });
        }
        self.inflight
            .clone()
            .try_acquire_many_owned(mib)
            .map(Admission)
            .map_err(|_| {
                self.metrics.rejected();
                full()
            })
    }

    /// True once a stop began.
    pub fn is_stopping(&self) -> bool {
        self.stopping.load(Ordering::SeqCst)
    }

    /// Upload tasks enqueued or processing.
    pub fn active_tasks(&self) -> usize {
        self.tasks.active()
    }

    /// Begins a stop: no new uploads, running tasks finish their current
    /// item; waits up to `ingest.shutdown_grace_s` for them. Unfinished tasks
    /// stay queued in the store and resume at the next start.
    pub async fn drain(&self) {
        self.stopping.store(true, Ordering::SeqCst);
        self.ready.store(false, Ordering::SeqCst);
        let deadline = std::time::Instant::now()
            + std::time::Duration::from_secs(self.config.ingest.shutdown_grace_s);
        while self.running.get() > 0 && std::time::Instant::now() < deadline {
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        if self.running.get() > 0 {
            tracing::warn!(
                running = self.running.get(),
                "grace period over: unfinished upload tasks resume at the next start"
            );
        }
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

    /// Runs `f` on the CPU pool and awaits its result without blocking a
    /// tokio worker. A panic in `f` is caught and answered as
    /// [`Error::Internal`] (logged; the pool and the server go on). `f`
    /// runs to its end even when the awaiting future is dropped: work that
    /// should stop then uses [`Engine::cpu_cancellable`].
    pub async fn cpu<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, Error> {
        let (tx, rx) = tokio::sync::oneshot::channel();
        let counters = self.metrics.cpu().clone();
        self.pool.spawn(move || {
            let running = counters.enter();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                faults::hit("cpu.panic");
                f()
            }));
            let r = r.map_err(|p| faults::contained("cpu", &counters, p));
            drop(running);
            let _ = tx.send(r);
        });
        rx.await
            .map_err(|_| Error::Internal("a cpu task ended without an answer".into()))?
    }

    /// [`Engine::cpu`] for work that checks a [`Cancel`](crate::cancel::Cancel)
    /// token: the token is cancelled when the returned future is dropped
    /// (the client went away, or the request timed out and its handler was
    /// dropped) and when `deadline` (from now) passes. `f` gets the token
    /// and should return [`Error::Cancelled`] once a check fails (`From`
    /// converts [`Cancelled`](crate::cancel::Cancelled)). Work still queued
    /// when its token is cancelled does not start. Panics are caught as in
    /// [`Engine::cpu`].
    pub async fn cpu_cancellable<T: Send + 'static>(
        &self,
        deadline: Option<std::time::Duration>,
        f: impl FnOnce(&crate::cancel::Cancel) -> T + Send + 'static,
    ) -> Result<T, Error> {
        let cancel = crate::cancel::Cancel::with_timeout(deadline);
        let guard = cancel.on_drop();
        let (tx, rx) = tokio::sync::oneshot::channel();
        let counters = self.metrics.cpu().clone();
        let token = cancel.clone();
        self.pool.spawn(move || {
            if let Err(c) = token.check() {
                counters.cancelled();
                let _ = tx.send(Err(Error::from(c)));
                return;
            }
            let running = counters.enter();
            let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                faults::hit("cpu.panic");
                f(&token)
            }));
            let r = r.map_err(|p| faults::contained("cpu", &counters, p));
            if token.is_cancelled() {
                counters.cancelled();
            }
            // counted as done before anyone hears of the result
            drop(running);
            let _ = tx.send(r);
        });
        let r = rx.await;
        guard.disarm();
        r.map_err(|_| Error::Internal("a cpu task ended without an answer".into()))?
    }

    /// Runs a blocking store operation off the tokio workers.
    pub async fn blocking<T: Send + 'static>(
        &self,
        f: impl FnOnce() -> T + Send + 'static,
    ) -> Result<T, Error> {
        // A panic is caught by tokio (JoinError) and answered 500 like one
        // on the CPU pool; the locks it may hold are poison-free.
        let counters = self.metrics.cpu().clone();
        tokio::task::spawn_blocking(move || {
            faults::hit("blocking.panic");
            f()
        })
        .await
        .map_err(|e| match e.try_into_panic() {
            Ok(p) => faults::contained("store", &counters, p),
            Err(e) => Error::Internal(format!("a store task was cancelled: {e}")),
        })
    }

    /// A page of the motions that `filter` keeps, in its order, with the
    /// total duration of all of them and every label of the catalogue.
    pub fn list_motions(
        &self,
        offset: usize,
        limit: usize,
        filter: &MotionFilter,
    ) -> Result<MotionListing, Error> {
        let all = self.store.motions()?;
        let mut labels = std::collections::BTreeMap::<&str, usize>::new();
        for l in all.iter().filter_map(|m| m.label.as_deref()) {
            *labels.entry(l).or_default() += 1;
        }
        let labels = labels
            .into_iter()
            .map(|(l, n)| (l.to_string(), n))
            .collect();
        let needle = filter.q.as_deref().map(str::to_lowercase);
        let contains = |s: &str, n: &str| s.to_lowercase().contains(n);
        let mut kept: Vec<MotionRecord> = all
            .into_iter()
            .filter(|m| {
                filter
                    .label
                    .as_deref()
                    .is_none_or(|l| m.label.as_deref() == Some(l))
            })
            .filter(|m| {
                needle.as_deref().is_none_or(|n| {
                    contains(&m.name, n) || m.label.as_deref().is_some_and(|l| contains(l, n))
                })
            })
            .collect();
        // summed in id order (the store's), whatever the sort: one result
        let total_duration_s = kept.iter().map(|m| m.duration_s).sum();
        filter.sort_motions(&mut kept);
        Ok(MotionListing {
            page: Listing::of(kept, offset, limit),
            total_duration_s,
            labels,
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
        let m = f.into_matrix();
        Ok(match fps {
            Some(r) => m.decimate_to(r),
            None => m,
        })
    }

    /// Deletes a motion: catalogue, index, sidecar, then its blob unless
    /// another motion or an accepted upload uses it.
    pub fn delete_motion(&self, id: &str) -> Result<(), Error> {
        let _g = self.catalog.lock();
        if !self.store.delete_motion(id, |h| self.tasks.is_pinned(h))? {
            return Err(Error::NotFound {
                what: "motion",
                id: id.to_string(),
            });
        }
        self.index_remove(id);
        Ok(())
    }

    /// [`Engine::delete_motion`] off the async workers, answered once the
    /// query snapshot without the motion is published: a query sent after
    /// the answer never finds it.
    pub async fn delete(self: &Arc<Self>, id: &str) -> Result<(), Error> {
        let (e, id) = (self.clone(), id.to_string());
        self.blocking(move || e.delete_motion(&id)).await??;
        self.wait_published(self.index_generation()).await;
        Ok(())
    }

    /// Changes a motion's display name and label (`Some(None)` removes the
    /// label): the store first ([`Store::update_motion`]), then the index's
    /// name table, under the catalogue lock. Everything else reads labels
    /// from the catalogue. `name` and `label` are checked by the caller.
    pub fn update_motion(
        &self,
        id: &str,
        name: Option<String>,
        label: Option<Option<String>>,
    ) -> Result<MotionRecord, Error> {
        let _g = self.catalog.lock();
        let before = self.motion(id)?;
        let rec = self
            .store
            .update_motion(id, |r| {
                if let Some(n) = name {
                    r.name = n;
                }
                if let Some(l) = label {
                    r.label = l;
                }
            })?
            .ok_or_else(|| Error::NotFound {
                what: "motion",
                id: id.to_string(),
            })?;
        if rec.name != before.name {
            self.index_rename(id, &rec.name);
        }
        Ok(rec)
    }

    /// [`Engine::update_motion`] off the async workers, answered once a
    /// query snapshot with the new name is published.
    pub async fn patch_motion(
        self: &Arc<Self>,
        id: &str,
        name: Option<String>,
        label: Option<Option<String>>,
    ) -> Result<MotionRecord, Error> {
        let (e, id) = (self.clone(), id.to_string());
        let rec = self
            .blocking(move || e.update_motion(&id, name, label))
            .await??;
        self.wait_published(self.index_generation()).await;
        Ok(rec)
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
        let skel = crate::mocap::load::load_skeleton(
            Source {
                name: &rec.file_name,
                bytes: &bytes,
            },
            &(&self.config.limits).into(),
        )?
        .value;
        Ok((rec, skel))
    }

    /// Stored skeletons `offset..offset + limit` by name, then id, each with
    /// the motions that use it and the standard joints it lacks.
    pub fn list_skeletons(
        &self,
        offset: usize,
        limit: usize,
    ) -> Result<Listing<SkeletonInfo>, Error> {
        let mut all = self.store.skeletons()?;
        all.sort_by(|a, b| (&a.name, &a.id).cmp(&(&b.name, &b.id)));
        let page = Listing::of(all, offset, limit);
        let uses = self.skeleton_uses()?;
        Ok(page.map(|rec| self.skeleton_info(rec, &uses)))
    }

    /// One stored skeleton, as [`Engine::list_skeletons`] lists it.
    pub fn skeleton(&self, id: &str) -> Result<SkeletonInfo, Error> {
        let rec = self.store.skeleton(id)?.ok_or_else(|| Error::NotFound {
            what: "skeleton",
            id: id.to_string(),
        })?;
        Ok(self.skeleton_info(rec, &self.skeleton_uses()?))
    }

    /// Skeleton id → the number of catalogued motions that use it.
    fn skeleton_uses(&self) -> Result<std::collections::HashMap<String, usize>, Error> {
        let mut uses = std::collections::HashMap::new();
        for m in self.store.motions()? {
            if let Some(s) = m.skeleton_id {
                *uses.entry(s).or_insert(0) += 1;
            }
        }
        Ok(uses)
    }

    fn skeleton_info(
        &self,
        record: crate::store::SkeletonRecord,
        uses: &std::collections::HashMap<String, usize>,
    ) -> SkeletonInfo {
        // Parsed again from its blob (an ASF of a few KiB): the standard
        // joints are not in the record.
        let missing = match self.stored_skeleton(&record.id) {
            Ok((_, skel)) => Some(match JointMap::asf().resolve(&skel) {
                Ok(_) => Vec::new(),
                Err(missing) => missing.iter().map(|j| j.name().to_string()).collect(),
            }),
            Err(e) => {
                tracing::warn!(skeleton = %record.id, error = %e, "a stored skeleton does not read");
                None
            }
        };
        SkeletonInfo {
            n_motions: uses.get(&record.id).copied().unwrap_or(0),
            missing_standard_joints: missing,
            record,
        }
    }

    /// A stored motion's file, checked against its hash. A motion deleted
    /// meanwhile is [`Error::NotFound`].
    fn motion_bytes(&self, rec: &MotionRecord) -> Result<Vec<u8>, Error> {
        self.store.get_blob(&rec.motion_blob).map_err(|e| match e {
            StoreError::MissingBlob(_) if matches!(self.store.motion(&rec.id), Ok(None)) => {
                Error::NotFound {
                    what: "motion",
                    id: rec.id.clone(),
                }
            }
            e => e.into(),
        })
    }

    /// Re-reads a stored AMC or BVH motion from its blobs (for
    /// trajectories). A motion deleted meanwhile is [`Error::NotFound`]; a
    /// C3D motion is read with [`Engine::reload_c3d`].
    pub fn reload(&self, rec: &MotionRecord) -> Result<Motion, Error> {
        let bytes = self.motion_bytes(rec)?;
        let skeleton = match &rec.skeleton_id {
            Some(sid) => Some(self.stored_skeleton(sid)?.1),
            None => None,
        };
        Ok(rebuild::load_stored_motion(
            rec,
            &bytes,
            skeleton.as_ref(),
            &(&self.config.limits).into(),
        )?)
    }

    /// Re-reads a stored C3D motion from its blob as it was uploaded: its
    /// standard joints and markers.
    pub fn reload_c3d(&self, rec: &MotionRecord) -> Result<crate::mocap::load::C3dRead, Error> {
        let bytes = self.motion_bytes(rec)?;
        Ok(rebuild::load_stored_c3d(
            rec,
            &bytes,
            &(&self.config.limits).into(),
        )?)
    }

    /// A stored motion's features recomputed from its files (any format),
    /// and its frames.
    fn recompute_features(&self, rec: &MotionRecord) -> Result<(FeatureMatrix, usize), Error> {
        let bytes = self.motion_bytes(rec)?;
        let skeleton = match &rec.skeleton_id {
            Some(sid) => Some(self.stored_skeleton(sid)?.1),
            None => None,
        };
        let (f, _, n) = rebuild::stored_features(
            rec,
            &bytes,
            skeleton.as_ref(),
            &(&self.config.limits).into(),
        )?;
        Ok((f, n))
    }

    /// The task registry.
    pub fn tasks(&self) -> &tasks::Registry {
        &self.tasks
    }

    /// Flushes the store (graceful shutdown, after [`Engine::drain`]).
    pub fn shutdown(&self) -> Result<(), Error> {
        self.stopping.store(true, Ordering::SeqCst);
        self.ready.store(false, Ordering::SeqCst);
        self.store.flush()?;
        Ok(())
    }
}

/// What `reindex` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ReindexReport {
    /// Motions whose features were recomputed from their files.
    pub motions: usize,
    /// Frames processed.
    pub frames: usize,
    /// Motions that could not be recomputed: `(motion id, reason)`; their
    /// stored features were kept.
    pub skipped: Vec<(String, String)>,
}

impl Engine {
    /// Recomputes every catalogued motion's feature matrix from its stored
    /// files (parse → FK → features on the CPU pool) and rebuilds the index.
    /// A motion whose files are damaged is reported and keeps its features.
    pub fn reindex(&self) -> Result<ReindexReport, Error> {
        use rayon::prelude::*;
        let motions = self.store.motions()?;
        type Recomputed = (String, Result<(StoredFeatures, usize), Error>);
        let computed: Vec<Recomputed> = self.pool.install(|| {
            motions
                .par_iter()
                .map(|rec| {
                    let r = self
                        .recompute_features(rec)
                        .map(|(f, n)| (StoredFeatures::of(&f), n));
                    (rec.id.clone(), r)
                })
                .collect()
        });
        let mut report = ReindexReport {
            motions: 0,
            frames: 0,
            skipped: Vec::new(),
        };
        for (id, c) in computed {
            match c {
                Ok((f, n)) => {
                    self.store.put_features(&id, &f)?;
                    report.motions += 1;
                    report.frames += n;
                }
                Err(e) => report.skipped.push((id, ingest::public_message(&e))),
            }
        }
        {
            let rebuilt = query::open_index(&self.store, true)?;
            let mut st = self.write_index();
            *st = rebuilt.succeeding(&st);
        }
        self.changed();
        self.store.flush()?;
        Ok(report)
    }
}
