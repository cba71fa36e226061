//! Persistent storage: content-addressed files (the source of truth) and a
//! sled database (the catalogue and everything derived, rebuildable).
//!
//! Layout under the data directory:
//! - `blobs/` ([`files`]): every uploaded file named by its SHA-256, one
//!   sidecar record per motion, skeleton and template, and one file per
//!   upload task. Everything acknowledged is here, synced, before the
//!   answer says so.
//! - `db/`: sled, with one tree per kind of record: the motion and
//!   skeleton catalogue, feature matrices, content keys (deduplication), blob
//!   reference counts, templates and the schema version. `relmo reindex`
//!   rebuilds all of it from `blobs/` alone.
//!
//! **Architecture invariants**:
//! - nothing but this module touches sled;
//! - the writes for one motion (record, features, content key, blob
//!   reference count) are one sled transaction: a crash never leaves half a
//!   motion visible, and a blob's count changes with the catalogue;
//! - a motion's blob and sidecar are on disk before its sled transaction,
//!   and its sidecar is gone only after its removal committed;
//! - opening a store never rewrites it destructively: sled is not opened
//!   when the disk is below `store.min_free_mb` (sled 0.34's recovery
//!   writes to the files it recovers, and a failed recovery on a full disk
//!   corrupts them), and a database that does not open is moved aside,
//!   never deleted.
//!
//! [`FORMAT_VERSION`] is checked at open; older stores are migrated
//! ([`migrate`], notes in `migrations/`).

mod codec;
pub mod files;
pub mod migrate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use sled::transaction::{ConflictableTransactionError, TransactionError};
use sled::Transactional;

pub use codec::{decode_features, encode_features, StoredFeatures};
pub use files::{Files, RecordEntry, Sidecar};

/// The store format this build writes. Older formats are migrated at open.
pub const FORMAT_VERSION: u32 = 3;

/// Bytes an edit of a motion's record must find free beyond what it writes
/// and `store.min_free_mb` (sled's log grows by more than the record).
const EDIT_SPACE: u64 = 1 << 16;

/// Errors of the storage layer. Their messages may name server paths: the
/// HTTP layer logs them and answers without them.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    /// The database engine failed.
    #[error("store: {0}")]
    Sled(#[from] sled::Error),
    /// A file of the store could not be read or written.
    #[error("store: {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The disk is full, or below `store.min_free_mb`.
    #[error("store: no space left: {0}")]
    NoSpace(String),
    /// A blob the catalogue refers to is missing.
    #[error("store: the stored file {0} is missing")]
    MissingBlob(String),
    /// A blob's bytes do not match its hash.
    #[error("store: the stored file {0} is damaged (its bytes do not match its hash)")]
    DamagedBlob(String),
    /// Stored bytes do not decode.
    #[error("store: corrupt record: {0}")]
    Corrupt(String),
    /// The database does not open; it was left as it was.
    #[error("store: the database does not open: {0}")]
    DamagedDb(String),
    /// The store was written by a newer relmo.
    #[error("store: format version {found} is newer than this relmo supports ({supported}); upgrade relmo")]
    IncompatibleFormat {
        /// The version found on disk.
        found: u32,
        /// [`FORMAT_VERSION`].
        supported: u32,
    },
}

impl StoreError {
    /// An IO error on `path`; "no space left" becomes [`StoreError::NoSpace`].
    pub fn from_io(path: &Path, source: std::io::Error) -> StoreError {
        if is_no_space(&source) {
            return StoreError::NoSpace(format!("writing {}", path.display()));
        }
        StoreError::Io {
            path: path.display().to_string(),
            source,
        }
    }

    /// True when the cause is a full disk (or a quota).
    pub fn is_no_space(&self) -> bool {
        match self {
            StoreError::NoSpace(_) => true,
            StoreError::Io { source, .. } => is_no_space(source),
            StoreError::Sled(sled::Error::Io(e)) => is_no_space(e),
            _ => false,
        }
    }
}

fn is_no_space(e: &std::io::Error) -> bool {
    // ENOSPC (28) and EDQUOT (122) on Linux.
    matches!(e.raw_os_error(), Some(28) | Some(122))
        || e.kind() == std::io::ErrorKind::StorageFull
        || e.to_string().contains("No space left")
}

/// Free bytes on the file system holding `dir`.
pub fn free_bytes(dir: &Path) -> Result<u64, StoreError> {
    fs2::available_space(dir).map_err(|e| StoreError::from_io(dir, e))
}

/// A stored motion: what the catalogue knows about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MotionRecord {
    /// Motion id (stable, derived from the content).
    pub id: String,
    /// Display name (the file name unless given).
    pub name: String,
    /// Class label, if given.
    pub label: Option<String>,
    /// `amc`, `bvh` or `c3d`.
    pub format: String,
    /// Native frame rate (Hz).
    pub fps: f64,
    /// Frames at the native rate.
    pub n_frames: usize,
    /// Duration in seconds.
    pub duration_s: f64,
    /// The skeleton (ASF) of an AMC motion.
    pub skeleton_id: Option<String>,
    /// Skeleton name (the ASF `:name` or the BVH file; C3D: the marker map).
    pub skeleton_name: String,
    /// SHA-256 of the motion file (its blob).
    pub motion_blob: String,
    /// The user joint map given at upload (TOML or JSON), if any.
    pub joint_map: Option<String>,
    /// Metres per file unit (BVH, C3D) given at upload, if any.
    pub unit: Option<f64>,
    /// Frame-rate override given at upload, if any.
    pub fps_override: Option<f64>,
    /// C3D: the marker map that made its standard joints (a built-in map's
    /// name, given at upload or guessed from the labels then), so that a
    /// rebuild from the files applies the same one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub marker_map: Option<String>,
    /// C3D: the longest marker gap (seconds) filled by interpolation.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_gap_s: Option<f64>,
    /// Parser warnings (e.g. a truncated last frame that was dropped).
    pub warnings: Vec<String>,
    /// Seconds since the Unix epoch when it was stored.
    pub created_at: u64,
}

/// A stored ASF skeleton.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkeletonRecord {
    /// Skeleton id (derived from the content).
    pub id: String,
    /// The ASF `:name`, or the file name.
    pub name: String,
    /// File name at upload.
    pub file_name: String,
    /// SHA-256 of the file (its blob).
    pub blob: String,
    /// Number of bones (root included).
    pub n_joints: usize,
    /// Seconds since the Unix epoch.
    pub created_at: u64,
}

/// A motion for [`Store::insert_motions`].
#[derive(Debug, Clone)]
pub struct NewMotion {
    /// Its catalogue record.
    pub record: MotionRecord,
    /// Its deduplication key.
    pub content_key: String,
    /// The blob of its ASF skeleton (AMC motions).
    pub skeleton_blob: Option<String>,
    /// The upload task storing it.
    pub task: Option<String>,
    /// Its feature matrix at the native rate.
    pub features: StoredFeatures,
    /// Its document in the engine's index (opaque to the store).
    pub index_doc: Vec<u8>,
}

impl NewMotion {
    fn sidecar(&self) -> Sidecar {
        Sidecar::Motion {
            record: Box::new(self.record.clone()),
            content_key: self.content_key.clone(),
            skeleton_blob: self.skeleton_blob.clone(),
            task: self.task.clone(),
        }
    }
}

/// The sled trees (private to the store; migrations use them).
#[derive(Debug, Clone)]
pub(crate) struct Trees {
    /// `format_version` and other store-wide values.
    pub meta: sled::Tree,
    /// id → [`MotionRecord`] (JSON).
    pub motions: sled::Tree,
    /// id → [`SkeletonRecord`] (JSON).
    pub skeletons: sled::Tree,
    /// motion id → feature matrix at the native rate (the store's `codec` module).
    pub features: sled::Tree,
    /// content key → id (deduplication of identical uploads).
    pub hashes: sled::Tree,
    /// motion id → its content key.
    pub keys: sled::Tree,
    /// blob hash → number of motions whose file it is (u64 BE).
    pub refs: sled::Tree,
    /// template id → template (JSON), owned by the engine.
    pub templates: sled::Tree,
    /// motion id → the group that stored it (u64 BE) and the task (UTF-8
    /// after the 8 bytes, may be empty); absent for motions of format 2.
    pub groups: sled::Tree,
    /// motion id → its document in the engine's index (the engine's bytes),
    /// written in the transaction that stores the motion.
    pub docs: sled::Tree,
    /// Tasks of format 1 (read by the 1 → 2 migration only).
    pub tasks: sled::Tree,
}

/// The trees one motion's catalogue entry spans, for one transaction.
type CatalogueTrees<'a> = (
    &'a sled::Tree,
    &'a sled::Tree,
    &'a sled::Tree,
    &'a sled::Tree,
    &'a sled::Tree,
    &'a sled::Tree,
    &'a sled::Tree,
);

impl Trees {
    /// motions, features, hashes, keys, refs, groups, docs.
    fn catalogue(&self) -> CatalogueTrees<'_> {
        (
            &self.motions,
            &self.features,
            &self.hashes,
            &self.keys,
            &self.refs,
            &self.groups,
            &self.docs,
        )
    }
}

/// The store.
#[derive(Debug, Clone)]
pub struct Store {
    db: sled::Db,
    trees: Trees,
    files: std::sync::Arc<Files>,
    dir: PathBuf,
    min_free: u64,
}

/// SHA-256 of `bytes` as lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    let d = Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in d {
        let _ = write!(s, "{b:02x}");
    }
    s
}

/// Seconds since the Unix epoch.
pub fn now_s() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0)
}

fn json<T: Serialize>(v: &T) -> Vec<u8> {
    serde_json::to_vec(v).expect("records serialise")
}

fn from_json<T: for<'a> Deserialize<'a>>(what: &str, b: &[u8]) -> Result<T, StoreError> {
    serde_json::from_slice(b).map_err(|e| StoreError::Corrupt(format!("{what}: {e}")))
}

fn storage<E>(e: TransactionError<E>) -> StoreError {
    match e {
        TransactionError::Storage(e) => StoreError::Sled(e),
        TransactionError::Abort(_) => StoreError::Corrupt("aborted transaction".into()),
    }
}

fn count(v: Option<sled::IVec>) -> u64 {
    v.and_then(|v| <[u8; 8]>::try_from(v.as_ref()).ok())
        .map(u64::from_be_bytes)
        .unwrap_or(0)
}

/// How to open a store.
#[derive(Debug, Clone, Copy)]
pub struct OpenOptions {
    /// Free MiB the data directory must keep (`store.min_free_mb`).
    pub min_free_mb: u64,
}

impl Default for OpenOptions {
    fn default() -> Self {
        OpenOptions { min_free_mb: 64 }
    }
}

impl Store {
    /// Opens (or creates) the store under `dir` with default options.
    pub fn open(dir: &Path) -> Result<Store, StoreError> {
        Store::open_with(dir, OpenOptions::default())
    }

    /// Opens (or creates) the store under `dir`, checking and migrating its
    /// format. Refuses, changing nothing, when the disk has less than
    /// `min_free_mb` free; a database that does not open is reported as
    /// [`StoreError::DamagedDb`] and left as it is.
    pub fn open_with(dir: &Path, opts: OpenOptions) -> Result<Store, StoreError> {
        Store::open_db(dir, &dir.join("db"), opts, true)
    }

    /// Opens the files of `dir` with the database at `db_path` (a rebuild
    /// writes a new database beside the old one).
    fn open_db(
        dir: &Path,
        db_path: &Path,
        opts: OpenOptions,
        live: bool,
    ) -> Result<Store, StoreError> {
        files::create_dir_durably(dir)?;
        let min_free = opts.min_free_mb.saturating_mul(1 << 20);
        let free = free_bytes(dir)?;
        if free < min_free {
            return Err(StoreError::NoSpace(format!(
                "{} MiB free under the data directory, below store.min_free_mb = {}; \
                 the store was not opened (sled's recovery rewrites its files and can \
                 corrupt them on a full disk); free some space and start again",
                free >> 20,
                opts.min_free_mb
            )));
        }
        let files = Files::open(&dir.join("blobs"))?;
        // sled 0.34 panics on some damaged files (spacejam/sled#1533): that
        // is a damaged database too, not a reason to abort.
        let opened = std::panic::catch_unwind(|| {
            sled::Config::new()
                .path(db_path)
                .mode(sled::Mode::HighThroughput)
                .open()
        })
        .map_err(|_| {
            StoreError::DamagedDb("the database engine panicked while opening it".into())
        })?;
        let db = opened.map_err(|e| match e {
            sled::Error::Corruption { .. } | sled::Error::Unsupported(_) => {
                StoreError::DamagedDb(e.to_string())
            }
            sled::Error::Io(ref io) if is_no_space(io) => {
                StoreError::NoSpace(format!("opening the database: {e}"))
            }
            sled::Error::Io(ref io) if io.kind() == std::io::ErrorKind::InvalidData => {
                StoreError::DamagedDb(e.to_string())
            }
            e => StoreError::Sled(e),
        })?;
        let trees = Trees {
            meta: db.open_tree("meta")?,
            motions: db.open_tree("motions")?,
            skeletons: db.open_tree("skeletons")?,
            features: db.open_tree("features")?,
            hashes: db.open_tree("hashes")?,
            keys: db.open_tree("keys")?,
            refs: db.open_tree("refs")?,
            templates: db.open_tree("templates")?,
            tasks: db.open_tree("tasks")?,
            groups: db.open_tree("groups")?,
            docs: db.open_tree("docs")?,
        };
        let store = Store {
            db,
            trees,
            files: std::sync::Arc::new(files),
            dir: dir.to_path_buf(),
            min_free,
        };
        migrate::run(&store)?;
        if live {
            store.finish_interrupted_deletes()?;
            store.finish_interrupted_edits()?;
        }
        Ok(store)
    }

    /// The trees (for migrations).
    fn trees(&self) -> &Trees {
        &self.trees
    }

    /// The stored files.
    pub fn files(&self) -> &Files {
        &self.files
    }

    /// The data directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The stored format version (0 for a store written before versions existed).
    pub fn format_version(&self) -> Result<u32, StoreError> {
        match self.trees.meta.get("format_version")? {
            None => Ok(0),
            Some(v) if v.len() == 4 => Ok(u32::from_be_bytes([v[0], v[1], v[2], v[3]])),
            Some(_) => Err(StoreError::Corrupt("meta/format_version".into())),
        }
    }

    pub(crate) fn set_format_version(&self, v: u32) -> Result<(), StoreError> {
        self.trees.meta.insert("format_version", &v.to_be_bytes())?;
        Ok(())
    }

    /// Writes everything to disk (sled also does every 500 ms on its own).
    pub fn flush(&self) -> Result<(), StoreError> {
        self.db.flush()?;
        Ok(())
    }

    /// Fails with [`StoreError::NoSpace`] unless `extra` bytes can be written
    /// while keeping `store.min_free_mb` free.
    pub fn ensure_space(&self, extra: u64) -> Result<(), StoreError> {
        let free = free_bytes(&self.dir)?;
        if free < self.min_free.saturating_add(extra) {
            return Err(StoreError::NoSpace(format!(
                "{} MiB free, and {} MiB must stay free (store.min_free_mb)",
                free >> 20,
                self.min_free >> 20
            )));
        }
        Ok(())
    }

    /// A store-wide value (e.g. the serialised index).
    pub fn meta(&self, key: &str) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.trees.meta.get(key)?.map(|v| v.to_vec()))
    }

    /// Sets a store-wide value.
    pub fn put_meta(&self, key: &str, value: &[u8]) -> Result<(), StoreError> {
        self.trees.meta.insert(key, value)?;
        Ok(())
    }

    /// Removes a store-wide value.
    pub fn remove_meta(&self, key: &str) -> Result<(), StoreError> {
        self.trees.meta.remove(key)?;
        Ok(())
    }

    /// Stores a raw file durably and returns its SHA-256; `pin` runs while
    /// no removal of the same blob can (see [`Files::put_blob_pinned`]).
    pub fn put_blob_pinned(
        &self,
        bytes: &[u8],
        pin: impl FnOnce(&str),
    ) -> Result<String, StoreError> {
        let hash = sha256_hex(bytes);
        self.put_blob_hashed(&hash, bytes, pin)?;
        Ok(hash)
    }

    /// [`Store::put_blob_pinned`] of bytes whose SHA-256 the caller has
    /// computed already (`hash`, lower-case hex).
    pub fn put_blob_hashed(
        &self,
        hash: &str,
        bytes: &[u8],
        pin: impl FnOnce(&str),
    ) -> Result<(), StoreError> {
        debug_assert_eq!(hash, sha256_hex(bytes));
        self.files.put_blob_pinned(hash, bytes, || pin(hash))
    }

    /// Stores a raw file durably and returns its SHA-256.
    pub fn put_blob(&self, bytes: &[u8]) -> Result<String, StoreError> {
        self.put_blob_pinned(bytes, |_| {})
    }

    /// Reads a blob, checked against its hash.
    pub fn get_blob(&self, hash: &str) -> Result<Vec<u8>, StoreError> {
        self.files.get_blob(hash)
    }

    /// How many stored motions use blob `hash`.
    pub fn blob_refs(&self, hash: &str) -> Result<u64, StoreError> {
        Ok(count(self.trees.refs.get(hash)?))
    }

    /// Removes blob `hash` if no motion uses it and `pinned` (uploads
    /// accepted but not yet stored) does not claim it.
    pub fn remove_blob_if_unused(
        &self,
        hash: &str,
        pinned: impl FnOnce(&str) -> bool,
    ) -> Result<bool, StoreError> {
        self.files
            .remove_blob_if(hash, || Ok(self.blob_refs(hash)? == 0 && !pinned(hash)))
    }

    /// The id stored under a content key, if any.
    pub fn lookup_hash(&self, key: &str) -> Result<Option<String>, StoreError> {
        Ok(self
            .trees
            .hashes
            .get(key)?
            .map(|v| String::from_utf8_lossy(&v).into_owned()))
    }

    /// Stores motions in one group commit: the sidecars of those not stored
    /// yet go to one group file (synced once), then every record, feature
    /// matrix, content key, blob reference, group and index document goes
    /// in one transaction, then the database is flushed once. Returns per
    /// motion whether it was stored; false for a content key already taken
    /// (an identical upload, or the same file twice in `motions`), which
    /// changes nothing.
    pub fn insert_motions(&self, motions: &[NewMotion]) -> Result<Vec<bool>, StoreError> {
        // Identical uploads share the blob's lock: a sidecar always belongs
        // to the motion that is catalogued.
        let _g = self
            .files
            .lock_all(motions.iter().map(|m| m.record.motion_blob.as_str()));
        let mut fresh = vec![false; motions.len()];
        let mut keys = std::collections::HashSet::new();
        for (i, m) in motions.iter().enumerate() {
            fresh[i] = self.lookup_hash(&m.content_key)?.is_none() && keys.insert(&m.content_key);
        }
        let new: Vec<&NewMotion> = motions
            .iter()
            .zip(&fresh)
            .filter(|(_, &f)| f)
            .map(|(m, _)| m)
            .collect();
        if new.is_empty() {
            return Ok(fresh);
        }
        let sidecars: Vec<Sidecar> = new.iter().map(|m| m.sidecar()).collect();
        let group = self.files.put_group(sidecars.iter())?;
        // A re-upload of a deleted motion: its tombstone is older than the
        // group, so it no longer hides it (files docs); it can go.
        let encoded: Vec<(Vec<u8>, Vec<u8>, Vec<u8>)> = new
            .iter()
            .map(|m| {
                let mut g = group.to_be_bytes().to_vec();
                g.extend_from_slice(m.task.as_deref().unwrap_or("").as_bytes());
                (json(&m.record), encode_features(&m.features), g)
            })
            .collect();
        let res = self
            .trees
            .catalogue()
            .transaction(|(mt, ft, ht, kt, rt, gt, dt)| {
                for (m, (rbytes, fbytes, gbytes)) in new.iter().zip(&encoded) {
                    let id = m.record.id.as_bytes();
                    if ht.get(&m.content_key)?.is_some() {
                        return Err(ConflictableTransactionError::Abort(()));
                    }
                    mt.insert(id, rbytes.as_slice())?;
                    ft.insert(id, fbytes.as_slice())?;
                    ht.insert(m.content_key.as_bytes(), id)?;
                    kt.insert(id, m.content_key.as_bytes())?;
                    let n = count(rt.get(&m.record.motion_blob)?) + 1;
                    rt.insert(m.record.motion_blob.as_bytes(), &n.to_be_bytes())?;
                    gt.insert(id, gbytes.as_slice())?;
                    dt.insert(id, m.index_doc.as_slice())?;
                }
                Ok(())
            });
        match res {
            Ok(()) => {}
            // Not reachable under the stripe locks; nothing was written.
            Err(TransactionError::Abort(())) => return Ok(vec![false; motions.len()]),
            Err(TransactionError::Storage(e)) => return Err(e.into()),
        }
        self.flush()?;
        for m in &new {
            if self.files.tombstone(&m.record.id)?.is_some() {
                self.files.remove_tombstone(&m.record.id)?;
            }
        }
        Ok(fresh)
    }

    /// The group that stored a motion and the task that uploaded it
    /// (`(0, None)` for a motion stored by format 2).
    pub fn motion_origin(&self, id: &str) -> Result<(u64, Option<String>), StoreError> {
        Ok(match self.trees.groups.get(id)? {
            Some(v) if v.len() >= 8 => {
                let g = u64::from_be_bytes(v[..8].try_into().expect("8 bytes"));
                let task = String::from_utf8_lossy(&v[8..]).into_owned();
                (g, (!task.is_empty()).then_some(task))
            }
            _ => (0, None),
        })
    }

    /// Changes a motion's catalogue record with `edit` (its name and label:
    /// the fields the blobs do not give) the way a group commit stores one:
    /// the changed sidecar goes to a group file of its own (synced), which
    /// supersedes the motion's earlier sidecars (the files list a motion
    /// from its latest group), then the record and its group are one
    /// transaction, flushed. The group's number is written first as an edit
    /// mark (`records/<id>.editing`), removed once the transaction is
    /// durable: an edit a crash (or a full disk) interrupts before its
    /// transaction is undone (its group file removed) when the store next
    /// opens, or at once when its commit fails, so the files never say
    /// what the catalogue does not; the change was not acknowledged, and
    /// sending it again makes it. Below `store.min_free_mb` free (plus what
    /// it writes) it is refused before writing anything.
    /// The caller serialises it with deletes and uploads of the motion.
    /// Returns the record as it is now, `None` when absent; an edit that
    /// changes nothing writes nothing.
    pub fn update_motion(
        &self,
        id: &str,
        edit: impl FnOnce(&mut MotionRecord),
    ) -> Result<Option<MotionRecord>, StoreError> {
        let Some(old) = self.motion(id)? else {
            return Ok(None);
        };
        let mut rec = old.clone();
        edit(&mut rec);
        rec.id = old.id.clone();
        if rec == old {
            return Ok(Some(rec));
        }
        let _g = self.files.lock(&rec.motion_blob);
        let content_key = self
            .trees
            .keys
            .get(id)?
            .map(|k| String::from_utf8_lossy(&k).into_owned())
            .ok_or_else(|| StoreError::Corrupt(format!("motion {id} has no content key")))?;
        // The task that stored it: in `groups`, or in a format-2 sidecar.
        let task = match self.motion_origin(id)? {
            (_, Some(t)) => Some(t),
            _ => match self.files.record(id) {
                Ok(Some(Sidecar::Motion { task, .. })) => task,
                _ => None,
            },
        };
        let skeleton_blob = match &rec.skeleton_id {
            Some(s) => self.skeleton(s)?.map(|s| s.blob),
            None => None,
        };
        let sidecar = Sidecar::Motion {
            record: Box::new(rec.clone()),
            content_key,
            skeleton_blob,
            task: task.clone(),
        };
        let lines = Files::group_lines(std::iter::once(&sidecar));
        let rbytes = json(&rec);
        // The group, its record and the mark, with room to spare for sled.
        self.ensure_space(2 * (lines.len() + rbytes.len()) as u64 + EDIT_SPACE)?;
        let group = self.files.reserve_group();
        self.files.put_edit_mark(id, group)?;
        let mut gbytes = group.to_be_bytes().to_vec();
        gbytes.extend_from_slice(task.as_deref().unwrap_or("").as_bytes());
        let committed = self.files.put_group_at(group, &lines).and_then(|()| {
            (&self.trees.motions, &self.trees.groups)
                .transaction(|(m, g)| {
                    m.insert(id.as_bytes(), rbytes.as_slice())?;
                    g.insert(id.as_bytes(), gbytes.as_slice())?;
                    Ok::<(), ConflictableTransactionError<()>>(())
                })
                .map_err(storage)?;
            self.flush()
        });
        match committed {
            Ok(()) => {
                self.files.remove_edit_mark(id)?;
                Ok(Some(rec))
            }
            Err(e) => {
                // Undone now if its transaction did not happen; otherwise
                // (only its flush failed) the mark stays, and the next open
                // settles the edit by what sled kept.
                if self.motion_origin(id).is_ok_and(|(g, _)| g != group) {
                    let _ = self.settle_edit(id, group);
                }
                Err(e)
            }
        }
    }

    /// Settles an edit through `group` that did not finish (its mark is on
    /// disk): when the catalogue does not hold the motion at `group` (the
    /// transaction did not happen), the group file goes, so the files say
    /// what the catalogue says; then the mark goes. Run at open for every
    /// mark, and by [`Store::update_motion`] when its commit fails.
    fn settle_edit(&self, id: &str, group: u64) -> Result<(), StoreError> {
        if self.motion_origin(id)?.0 != group {
            self.files.remove_group(group)?;
        }
        self.files.remove_edit_mark(id)
    }

    /// Settles the edits a crash interrupted ([`Store::settle_edit`]).
    fn finish_interrupted_edits(&self) -> Result<(), StoreError> {
        for (id, group) in self.files.edit_marks()? {
            self.settle_edit(&id, group)?;
        }
        Ok(())
    }

    /// Every motion's index document: `(motion id, the engine's bytes)`.
    pub fn index_docs(&self) -> Result<Vec<(String, Vec<u8>)>, StoreError> {
        self.trees
            .docs
            .iter()
            .map(|kv| {
                let (k, v) = kv?;
                Ok((String::from_utf8_lossy(&k).into_owned(), v.to_vec()))
            })
            .collect()
    }

    /// Writes one motion's index document (flushed with the next flush).
    pub fn put_index_doc(&self, id: &str, bytes: &[u8]) -> Result<(), StoreError> {
        self.trees.docs.insert(id, bytes)?;
        Ok(())
    }

    /// Replaces every index document (the engine's rebuild of its index
    /// from the feature matrices), in one batch, flushed.
    pub fn replace_index_docs(&self, docs: &[(String, Vec<u8>)]) -> Result<(), StoreError> {
        let mut batch = sled::Batch::default();
        for kv in self.trees.docs.iter() {
            batch.remove(kv?.0);
        }
        for (id, bytes) in docs {
            batch.insert(id.as_bytes(), bytes.as_slice());
        }
        self.trees.docs.apply_batch(batch)?;
        self.flush()
    }

    fn commit_motion(
        &self,
        rec: &MotionRecord,
        content_key: &str,
        features: &StoredFeatures,
    ) -> Result<bool, StoreError> {
        let t = &self.trees;
        let fbytes = encode_features(features);
        let rbytes = json(rec);
        let res = (&t.motions, &t.features, &t.hashes, &t.keys, &t.refs).transaction(
            |(m, f, h, k, r)| {
                if h.get(content_key)?.is_some() {
                    return Err(ConflictableTransactionError::Abort(()));
                }
                m.insert(rec.id.as_bytes(), rbytes.as_slice())?;
                f.insert(rec.id.as_bytes(), fbytes.as_slice())?;
                h.insert(content_key.as_bytes(), rec.id.as_bytes())?;
                k.insert(rec.id.as_bytes(), content_key.as_bytes())?;
                let n = count(r.get(&rec.motion_blob)?) + 1;
                r.insert(rec.motion_blob.as_bytes(), &n.to_be_bytes())?;
                Ok(())
            },
        );
        match res {
            Ok(()) => Ok(true),
            Err(TransactionError::Abort(())) => Ok(false),
            Err(TransactionError::Storage(e)) => Err(e.into()),
        }
    }

    /// One motion's record.
    pub fn motion(&self, id: &str) -> Result<Option<MotionRecord>, StoreError> {
        self.trees
            .motions
            .get(id)?
            .map(|b| from_json("motion", &b))
            .transpose()
    }

    /// Every motion, in id order.
    pub fn motions(&self) -> Result<Vec<MotionRecord>, StoreError> {
        self.trees
            .motions
            .iter()
            .values()
            .map(|v| from_json("motion", &v?))
            .collect()
    }

    /// A motion's feature matrix at its native rate.
    pub fn features(&self, id: &str) -> Result<Option<StoredFeatures>, StoreError> {
        self.trees
            .features
            .get(id)?
            .map(|b| decode_features(&b))
            .transpose()
    }

    /// Deletes a motion: its tombstone is written (synced), then record,
    /// features, content key, blob reference, group and index document go
    /// in one transaction, then a format-2 sidecar is removed, then the blob
    /// unless a motion uses it or `pinned` claims it. Returns false when
    /// absent.
    pub fn delete_motion(
        &self,
        id: &str,
        pinned: impl FnOnce(&str) -> bool,
    ) -> Result<bool, StoreError> {
        let Some(rec) = self.motion(id)? else {
            return Ok(false);
        };
        self.files.put_tombstone(id, self.files.next_group())?;
        let removed = self
            .trees
            .catalogue()
            .transaction(|(m, f, h, k, r, g, d)| {
                if m.remove(id.as_bytes())?.is_none() {
                    return Ok(false);
                }
                f.remove(id.as_bytes())?;
                g.remove(id.as_bytes())?;
                d.remove(id.as_bytes())?;
                if let Some(key) = k.remove(id.as_bytes())? {
                    h.remove(key)?;
                }
                let n = count(r.get(&rec.motion_blob)?).saturating_sub(1);
                if n == 0 {
                    r.remove(rec.motion_blob.as_bytes())?;
                } else {
                    r.insert(rec.motion_blob.as_bytes(), &n.to_be_bytes())?;
                }
                Ok::<bool, ConflictableTransactionError<()>>(true)
            })
            .map_err(storage)?;
        self.flush()?;
        self.files.remove_record(id)?;
        self.remove_blob_if_unused(&rec.motion_blob, pinned)?;
        Ok(removed)
    }

    /// Undoes deletes a crash interrupted before their transaction: a
    /// tombstone newer than the group of a motion still catalogued is
    /// removed, and so is a format-2 marker (`<id>.json.deleting`), which
    /// is renamed back when its motion is still catalogued.
    fn finish_interrupted_deletes(&self) -> Result<(), StoreError> {
        for (id, t) in self.files.tombstones()? {
            if self.trees.motions.contains_key(&id)? && self.motion_origin(&id)?.0 < t {
                self.files.remove_tombstone(&id)?;
            }
        }
        let records = self.files.root().join("records");
        let entries = std::fs::read_dir(&records).map_err(|e| StoreError::from_io(&records, e))?;
        for e in entries {
            let e = e.map_err(|e| StoreError::from_io(&records, e))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(id) = name.strip_suffix(".json.deleting") else {
                continue;
            };
            if self.trees.motions.contains_key(id)? {
                let back = records.join(format!("{id}.json"));
                std::fs::rename(e.path(), &back).map_err(|e| StoreError::from_io(&back, e))?;
            } else {
                let _ = std::fs::remove_file(e.path());
            }
        }
        Ok(())
    }

    /// Stores a skeleton: its sidecar (synced), then its record and content
    /// key (idempotent by id).
    pub fn insert_skeleton(&self, rec: &SkeletonRecord) -> Result<(), StoreError> {
        if self.trees.skeletons.contains_key(&rec.id)? {
            return Ok(());
        }
        self.files.put_record(
            &rec.id,
            &Sidecar::Skeleton {
                record: Box::new(rec.clone()),
            },
        )?;
        self.commit_skeleton(rec)
    }

    fn commit_skeleton(&self, rec: &SkeletonRecord) -> Result<(), StoreError> {
        let t = &self.trees;
        let key = format!("skeleton:{}", rec.blob);
        let bytes = json(rec);
        (&t.skeletons, &t.hashes)
            .transaction(|(s, h)| {
                s.insert(rec.id.as_bytes(), bytes.as_slice())?;
                h.insert(key.as_bytes(), rec.id.as_bytes())?;
                Ok::<(), ConflictableTransactionError<()>>(())
            })
            .map_err(storage)?;
        Ok(())
    }

    /// One skeleton's record.
    pub fn skeleton(&self, id: &str) -> Result<Option<SkeletonRecord>, StoreError> {
        self.trees
            .skeletons
            .get(id)?
            .map(|b| from_json("skeleton", &b))
            .transpose()
    }

    /// Every skeleton, in id order.
    pub fn skeletons(&self) -> Result<Vec<SkeletonRecord>, StoreError> {
        self.trees
            .skeletons
            .iter()
            .values()
            .map(|v| from_json("skeleton", &v?))
            .collect()
    }

    /// Replaces the feature matrix of a motion (reindex).
    pub fn put_features(&self, id: &str, features: &StoredFeatures) -> Result<(), StoreError> {
        self.trees.features.insert(id, encode_features(features))?;
        Ok(())
    }

    /// Number of stored motions.
    pub fn n_motions(&self) -> usize {
        self.trees.motions.len()
    }

    /// Stores a template (the engine's JSON record): sidecar, then sled, synced.
    pub fn put_template(&self, id: &str, record: &serde_json::Value) -> Result<(), StoreError> {
        self.files.put_record(
            id,
            &Sidecar::Template {
                id: id.to_string(),
                record: record.clone(),
            },
        )?;
        self.trees.templates.insert(id, json(record))?;
        self.flush()
    }

    /// One template's JSON record.
    pub fn template(&self, id: &str) -> Result<Option<Vec<u8>>, StoreError> {
        Ok(self.trees.templates.get(id)?.map(|v| v.to_vec()))
    }

    /// Every template's JSON record, in id order.
    pub fn templates(&self) -> Result<Vec<Vec<u8>>, StoreError> {
        self.trees
            .templates
            .iter()
            .values()
            .map(|v| Ok(v?.to_vec()))
            .collect()
    }

    /// Deletes a template (sled, then its sidecar). Returns false when absent.
    pub fn delete_template(&self, id: &str) -> Result<bool, StoreError> {
        let existed = self.trees.templates.remove(id)?.is_some();
        if existed {
            self.flush()?;
            self.files.remove_record(id)?;
        }
        Ok(existed)
    }
}

/// What a rebuild from the stored files did.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct RebuildReport {
    /// Motions restored.
    pub motions: usize,
    /// Skeletons restored.
    pub skeletons: usize,
    /// Templates restored.
    pub templates: usize,
    /// Frames whose features were recomputed.
    pub frames: usize,
    /// Items skipped: `(file, reason)`.
    pub skipped: Vec<(String, String)>,
}

/// A new database being filled from the stored files ([`Store::rebuild`]).
pub struct Rebuild {
    store: Store,
    dir: PathBuf,
    db_path: PathBuf,
}

impl std::fmt::Debug for Rebuild {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Rebuild").field("dir", &self.dir).finish()
    }
}

impl Store {
    /// Starts rebuilding the database of the store under `dir` from its
    /// files alone: a new database is written beside `db/` (which is not
    /// opened or changed; it may be missing or damaged) and replaces it only
    /// at [`Rebuild::commit`].
    pub fn rebuild(dir: &Path, opts: OpenOptions) -> Result<Rebuild, StoreError> {
        let db_path = dir.join("db.rebuild");
        if db_path.exists() {
            // A rebuild that did not finish: ours, never the live database.
            std::fs::remove_dir_all(&db_path).map_err(|e| StoreError::from_io(&db_path, e))?;
        }
        let store = Store::open_db(dir, &db_path, opts, false)?;
        Ok(Rebuild {
            store,
            dir: dir.to_path_buf(),
            db_path,
        })
    }
}

impl Rebuild {
    /// The new store (files shared with the old one, new database).
    pub fn store(&self) -> &Store {
        &self.store
    }

    /// Every sidecar record of the files.
    pub fn records(&self) -> Result<Vec<files::RecordEntry>, StoreError> {
        self.store.files.records()
    }

    /// Restores a skeleton's record (its blob is checked by the caller).
    pub fn add_skeleton(&self, rec: &SkeletonRecord) -> Result<(), StoreError> {
        self.store.commit_skeleton(rec)
    }

    /// Restores a motion's record with its recomputed features.
    pub fn add_motion(
        &self,
        rec: &MotionRecord,
        content_key: &str,
        features: &StoredFeatures,
    ) -> Result<bool, StoreError> {
        self.store.commit_motion(rec, content_key, features)
    }

    /// Restores a template's record.
    pub fn add_template(&self, id: &str, record: &serde_json::Value) -> Result<(), StoreError> {
        self.store.trees.templates.insert(id, json(record))?;
        Ok(())
    }

    /// Makes the new database the store's: it is flushed and closed, the old
    /// `db/` (if any) is kept as `db.previous/` (replacing an older one), and
    /// the new one is renamed to `db/`.
    pub fn commit(self) -> Result<(), StoreError> {
        self.store.flush()?;
        let Rebuild {
            store,
            dir,
            db_path,
            ..
        } = self;
        drop(store);
        let live = dir.join("db");
        let previous = dir.join("db.previous");
        if live.exists() {
            if previous.exists() {
                std::fs::remove_dir_all(&previous)
                    .map_err(|e| StoreError::from_io(&previous, e))?;
            }
            std::fs::rename(&live, &previous).map_err(|e| StoreError::from_io(&live, e))?;
        }
        std::fs::rename(&db_path, &live).map_err(|e| StoreError::from_io(&db_path, e))?;
        std::fs::File::open(&dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| StoreError::from_io(&dir, e))?;
        Ok(())
    }
}

/// Helpers for tests of other crates (integration tests): not an API.
#[doc(hidden)]
pub mod testing {
    use std::path::Path;

    /// Turns a closed store of this format into what format 1 had: no
    /// content keys by id, no blob reference counts, version 1 (the sidecar
    /// records are the caller's to remove).
    pub fn downgrade_to_format_1(dir: &Path) {
        let db = sled::open(dir.join("db")).expect("the store opens");
        for t in ["keys", "refs"] {
            db.open_tree(t).expect("tree").clear().expect("clear");
        }
        db.open_tree("meta")
            .expect("meta")
            .insert("format_version", &1u32.to_be_bytes())
            .expect("version");
        db.flush().expect("flush");
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(id: &str, blob: &str) -> MotionRecord {
        MotionRecord {
            id: id.into(),
            name: format!("{id}.bvh"),
            label: Some("walk".into()),
            format: "bvh".into(),
            fps: 120.0,
            n_frames: 2,
            duration_s: 2.0 / 120.0,
            skeleton_id: None,
            skeleton_name: "s".into(),
            motion_blob: blob.into(),
            joint_map: None,
            unit: None,
            fps_override: None,
            marker_map: None,
            max_gap_s: None,
            warnings: vec![],
            created_at: 1,
        }
    }

    fn feats() -> StoredFeatures {
        StoredFeatures {
            fps: 120.0,
            mask: 1,
            rows: vec![0, 1],
            known: None,
        }
    }

    trait InsertOne {
        fn insert_motion(
            &self,
            rec: &MotionRecord,
            key: &str,
            skeleton_blob: Option<&str>,
            task: Option<&str>,
            features: &StoredFeatures,
        ) -> Result<bool, StoreError>;
    }

    impl InsertOne for Store {
        fn insert_motion(
            &self,
            rec: &MotionRecord,
            key: &str,
            skeleton_blob: Option<&str>,
            task: Option<&str>,
            features: &StoredFeatures,
        ) -> Result<bool, StoreError> {
            let m = NewMotion {
                record: rec.clone(),
                content_key: key.into(),
                skeleton_blob: skeleton_blob.map(str::to_string),
                task: task.map(str::to_string),
                features: features.clone(),
                index_doc: Vec::new(),
            };
            Ok(self.insert_motions(&[m])?[0])
        }
    }

    #[test]
    fn a_group_commit_stores_each_key_once_and_lists_every_record() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path()).unwrap();
        let blob = s.put_blob(b"bytes").unwrap();
        let m = |id: &str, key: &str| NewMotion {
            record: rec(id, &blob),
            content_key: key.into(),
            skeleton_blob: None,
            task: Some("t1".into()),
            features: feats(),
            index_doc: id.as_bytes().to_vec(),
        };
        let fresh = s
            .insert_motions(&[m("m1", "k1"), m("m2", "k2"), m("m2", "k2")])
            .unwrap();
        assert_eq!(fresh, vec![true, true, false]);
        assert_eq!(s.insert_motions(&[m("m1", "k1")]).unwrap(), vec![false]);
        assert_eq!(s.blob_refs(&blob).unwrap(), 2);
        assert_eq!(s.motion_origin("m2").unwrap(), (1, Some("t1".into())));
        assert_eq!(s.index_docs().unwrap().len(), 2);
        let ids = |s: &Store| -> Vec<String> {
            s.files()
                .records()
                .unwrap()
                .into_iter()
                .filter_map(|(_, r)| match r {
                    Ok(Sidecar::Motion { record, .. }) => Some(record.id),
                    _ => None,
                })
                .collect()
        };
        assert_eq!(ids(&s), ["m1", "m2"]);
        // Deleted: hidden by its tombstone; stored again: listed once, live.
        assert!(s.delete_motion("m1", |_| false).unwrap());
        assert_eq!(ids(&s), ["m2"]);
        assert!(s.index_docs().unwrap().iter().all(|(id, _)| id != "m1"));
        assert_eq!(s.insert_motions(&[m("m1", "k1")]).unwrap(), vec![true]);
        let from_group_2 = |s: &Store| {
            s.files().records().unwrap().iter().any(|(file, r)| {
                file.starts_with("records/g-00000000000000000002.jsonl:")
                    && matches!(r, Ok(Sidecar::Motion { record, .. }) if record.id == "m1")
            })
        };
        assert_eq!(ids(&s), ["m1", "m2"]);
        assert!(from_group_2(&s));
        drop(s);
        let s = Store::open(dir.path()).unwrap();
        assert_eq!(ids(&s), ["m1", "m2"]);
        assert!(from_group_2(&s));
        assert!(s.motion("m1").unwrap().is_some());
    }

    #[test]
    fn an_updated_record_supersedes_its_sidecar_and_a_delete_hides_both() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path()).unwrap();
        let blob = s.put_blob(b"bytes").unwrap();
        s.insert_motion(&rec("m1", &blob), "k1", None, Some("t1"), &feats())
            .unwrap();
        let labels = |s: &Store| -> Vec<(String, Option<String>, String, Option<String>)> {
            s.files()
                .records()
                .unwrap()
                .into_iter()
                .filter_map(|(_, r)| match r {
                    Ok(Sidecar::Motion {
                        record,
                        content_key,
                        task,
                        ..
                    }) => Some((record.name, record.label, content_key, task)),
                    _ => None,
                })
                .collect()
        };
        let changed = s
            .update_motion("m1", |r| {
                r.label = None;
                r.name = "renamed".into();
                r.id = "other".into();
            })
            .unwrap()
            .unwrap();
        assert_eq!(
            (changed.id.as_str(), changed.label.as_deref()),
            ("m1", None)
        );
        assert_eq!(s.motion("m1").unwrap().unwrap(), changed);
        assert_eq!(s.motion_origin("m1").unwrap(), (2, Some("t1".into())));
        let want = vec![(
            "renamed".to_string(),
            None,
            "k1".to_string(),
            Some("t1".to_string()),
        )];
        assert_eq!(labels(&s), want);
        // Nothing changed: no group written.
        s.update_motion("m1", |_| {}).unwrap();
        assert_eq!(s.files().next_group(), 3);
        assert!(s.update_motion("m2", |_| {}).unwrap().is_none());
        drop(s);
        let s = Store::open(dir.path()).unwrap();
        assert_eq!(s.motion("m1").unwrap().unwrap(), changed);
        assert_eq!(labels(&s), want);
        assert!(s.delete_motion("m1", |_| false).unwrap());
        assert_eq!(labels(&s), vec![]);
    }

    /// An edit of m1's label to "jump" stopped at crash point `stop` (0:
    /// after its mark; 1: after its group file; 2: after its transaction,
    /// flushed, before the mark's removal), then the store reopened: the
    /// catalogue's record of m1 and the files' (what a rebuild reads) must
    /// agree, and no mark may stay. Returns m1's label.
    fn edit_stopped_at(stop: usize) -> Option<String> {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(dir.path()).unwrap();
            let blob = s.put_blob(b"bytes").unwrap();
            s.insert_motion(&rec("m1", &blob), "k1", None, Some("t1"), &feats())
                .unwrap();
            let mut new = rec("m1", &blob);
            new.label = Some("jump".into());
            let sidecar = Sidecar::Motion {
                record: Box::new(new.clone()),
                content_key: "k1".into(),
                skeleton_blob: None,
                task: Some("t1".into()),
            };
            // The steps of `update_motion`, as far as `stop`.
            let group = s.files().reserve_group();
            s.files().put_edit_mark("m1", group).unwrap();
            if stop >= 1 {
                let lines = Files::group_lines(std::iter::once(&sidecar));
                s.files().put_group_at(group, &lines).unwrap();
            }
            if stop >= 2 {
                let mut g = group.to_be_bytes().to_vec();
                g.extend_from_slice(b"t1");
                s.trees.motions.insert("m1", json(&new)).unwrap();
                s.trees.groups.insert("m1", g).unwrap();
                s.flush().unwrap();
            }
        }
        let s = Store::open(dir.path()).unwrap();
        assert_eq!(s.files().edit_marks().unwrap(), vec![]);
        let sled_label = s.motion("m1").unwrap().unwrap().label;
        let files_label: Vec<Option<String>> = s
            .files()
            .records()
            .unwrap()
            .into_iter()
            .filter_map(|(_, r)| match r {
                Ok(Sidecar::Motion { record, .. }) => Some(record.label),
                _ => None,
            })
            .collect();
        assert_eq!(files_label, vec![sled_label.clone()], "stopped at {stop}");
        // Opening again changes nothing more.
        drop(s);
        let s = Store::open(dir.path()).unwrap();
        assert_eq!(s.motion("m1").unwrap().unwrap().label, sled_label);
        sled_label
    }

    #[test]
    fn an_edit_interrupted_at_any_point_leaves_files_and_catalogue_agreeing() {
        assert_eq!(edit_stopped_at(0).as_deref(), Some("walk"));
        assert_eq!(edit_stopped_at(1).as_deref(), Some("walk"));
        assert_eq!(edit_stopped_at(2).as_deref(), Some("jump"));
    }

    #[test]
    fn an_edit_refused_for_space_writes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open_with(dir.path(), OpenOptions { min_free_mb: 1 }).unwrap();
        let blob = s.put_blob(b"bytes").unwrap();
        s.insert_motion(&rec("m1", &blob), "k1", None, None, &feats())
            .unwrap();
        let before = s.files().next_group();
        // Pretend the disk is nearly full: more must stay free than it has.
        let s = Store {
            min_free: u64::MAX / 2,
            ..s
        };
        let err = s
            .update_motion("m1", |r| r.label = Some("jump".into()))
            .unwrap_err();
        assert!(err.is_no_space(), "{err}");
        assert_eq!(s.files().next_group(), before);
        assert_eq!(s.files().edit_marks().unwrap(), vec![]);
        assert_eq!(
            s.motion("m1").unwrap().unwrap().label.as_deref(),
            Some("walk")
        );
    }

    #[test]
    fn a_delete_interrupted_after_its_tombstone_is_undone_at_open() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(dir.path()).unwrap();
            let blob = s.put_blob(b"bytes").unwrap();
            s.insert_motion(&rec("m1", &blob), "k1", None, None, &feats())
                .unwrap();
            // A crash after the tombstone, before the transaction.
            s.files()
                .put_tombstone("m1", s.files().next_group())
                .unwrap();
        }
        let s = Store::open(dir.path()).unwrap();
        assert!(s.motion("m1").unwrap().is_some());
        assert_eq!(s.files().tombstone("m1").unwrap(), None);
        let listed = s.files().records().unwrap();
        assert_eq!(listed.len(), 1, "{listed:?}");
    }

    #[test]
    fn a_blob_used_by_two_motions_stays_until_the_last_is_deleted() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path()).unwrap();
        let blob = s.put_blob(b"bytes").unwrap();
        assert!(s
            .insert_motion(&rec("m1", &blob), "k1", None, None, &feats())
            .unwrap());
        assert!(s
            .insert_motion(&rec("m2", &blob), "k2", None, None, &feats())
            .unwrap());
        assert!(!s
            .insert_motion(&rec("m3", &blob), "k2", None, None, &feats())
            .unwrap());
        assert_eq!(s.blob_refs(&blob).unwrap(), 2);
        assert!(s.delete_motion("m1", |_| false).unwrap());
        assert!(s.files().has_blob(&blob));
        assert!(s.delete_motion("m2", |_| false).unwrap());
        assert!(!s.files().has_blob(&blob));
        assert!(!s.delete_motion("m2", |_| false).unwrap());
    }

    #[test]
    fn a_pinned_blob_survives_the_delete_of_its_last_motion() {
        let dir = tempfile::tempdir().unwrap();
        let s = Store::open(dir.path()).unwrap();
        let blob = s.put_blob(b"bytes").unwrap();
        assert!(s
            .insert_motion(&rec("m1", &blob), "k1", None, None, &feats())
            .unwrap());
        assert!(s.delete_motion("m1", |h| h == blob).unwrap());
        assert!(s.files().has_blob(&blob));
    }

    #[test]
    fn an_interrupted_delete_is_undone_when_the_motion_is_still_catalogued() {
        let dir = tempfile::tempdir().unwrap();
        {
            let s = Store::open(dir.path()).unwrap();
            let blob = s.put_blob(b"bytes").unwrap();
            s.insert_motion(&rec("m1", &blob), "k1", None, None, &feats())
                .unwrap();
            s.flush().unwrap();
        }
        let records = dir.path().join("blobs/records");
        // Format 2: a crash after the sidecar was marked, before the transaction.
        let rec1 = Sidecar::Motion {
            record: Box::new(rec("m1", "b")),
            content_key: "k1".into(),
            skeleton_blob: None,
            task: None,
        };
        std::fs::write(
            records.join("m1.json.deleting"),
            serde_json::to_vec(&rec1).unwrap(),
        )
        .unwrap();
        let s = Store::open(dir.path()).unwrap();
        assert!(records.join("m1.json").is_file());
        assert!(s.motion("m1").unwrap().is_some());
    }

    #[test]
    fn a_full_disk_refuses_to_open_and_changes_nothing() {
        let dir = tempfile::tempdir().unwrap();
        // More free space than any disk has: the check must refuse.
        let opts = OpenOptions {
            min_free_mb: u64::MAX >> 21,
        };
        match Store::open_with(dir.path(), opts) {
            Err(StoreError::NoSpace(m)) => assert!(m.contains("store.min_free_mb"), "{m}"),
            other => panic!("expected NoSpace, got {other:?}"),
        }
        assert!(!dir.path().join("db").exists());
    }
}
