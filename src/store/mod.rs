//! Persistent storage: a sled database plus content-addressed raw uploads.
//!
//! Layout under the data directory:
//! - `db/`: sled, with one tree per kind of record ([`Trees`]): the motion and
//!   skeleton catalogue, feature matrices, content hashes (deduplication),
//!   tasks and the schema version;
//! - `blobs/ab/abcdef…`: every uploaded file, named by its SHA-256, written
//!   to a temporary file and renamed into place, so a blob is either whole
//!   or absent.
//!
//! **Architecture invariant**: everything in sled except the catalogue and
//! the tasks is derived from the blobs and can be rebuilt (`relmo reindex`).
//! The writes for one motion go through one sled transaction over all the
//! trees they touch: a crash mid-ingest leaves no half motion visible.
//! [`FORMAT_VERSION`] is checked at open; older stores are migrated
//! ([`migrate`], notes in `migrations/`).

mod codec;
pub mod migrate;

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use sled::transaction::{ConflictableTransactionError, TransactionError};
use sled::Transactional;

pub use codec::{decode_features, encode_features, StoredFeatures};

/// The store format this build writes. Older formats are migrated at open.
pub const FORMAT_VERSION: u32 = 1;

/// Errors of the storage layer.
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
    /// Stored bytes do not decode.
    #[error("store: corrupt record: {0}")]
    Corrupt(String),
    /// The store was written by a newer relmo.
    #[error("store: format version {found} is newer than this relmo supports ({supported}); upgrade relmo")]
    IncompatibleFormat {
        /// The version found on disk.
        found: u32,
        /// [`FORMAT_VERSION`].
        supported: u32,
    },
}

/// A stored motion: what the catalogue knows about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct MotionRecord {
    /// Motion id (stable, derived from the content).
    pub id: String,
    /// Display name (the file name unless given).
    pub name: String,
    /// Class label, if given.
    pub label: Option<String>,
    /// `amc` or `bvh`.
    pub format: String,
    /// Native frame rate (Hz).
    pub fps: f64,
    /// Frames at the native rate.
    pub n_frames: usize,
    /// Duration in seconds.
    pub duration_s: f64,
    /// The skeleton (ASF) of an AMC motion.
    pub skeleton_id: Option<String>,
    /// Skeleton name (the ASF `:name` or the BVH file).
    pub skeleton_name: String,
    /// SHA-256 of the motion file (its blob).
    pub motion_blob: String,
    /// The user joint map given at upload (TOML or JSON), if any.
    pub joint_map: Option<String>,
    /// BVH metres per file unit used at upload, if given.
    pub unit: Option<f64>,
    /// Frame-rate override given at upload, if any.
    pub fps_override: Option<f64>,
    /// Parser warnings (e.g. a truncated last frame that was dropped).
    pub warnings: Vec<String>,
    /// Seconds since the Unix epoch when it was stored.
    pub created_at: u64,
}

/// A stored ASF skeleton.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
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

/// The sled trees.
#[derive(Debug, Clone)]
pub struct Trees {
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
    /// task id → task record (JSON), owned by the engine.
    pub tasks: sled::Tree,
    /// template id → template (JSON), owned by the engine.
    pub templates: sled::Tree,
}

/// The store.
#[derive(Debug, Clone)]
pub struct Store {
    db: sled::Db,
    trees: Trees,
    blobs: PathBuf,
}

/// SHA-256 of `bytes` as lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    let d = Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in d {
        s.push_str(&format!("{b:02x}"));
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

impl Store {
    /// Opens (or creates) the store under `dir`, checking and migrating its format.
    pub fn open(dir: &Path) -> Result<Store, StoreError> {
        let io = |path: &Path| {
            let path = path.display().to_string();
            move |source| StoreError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let blobs = dir.join("blobs");
        std::fs::create_dir_all(&blobs).map_err(io(&blobs))?;
        let db = sled::Config::new()
            .path(dir.join("db"))
            .mode(sled::Mode::HighThroughput)
            .open()?;
        let trees = Trees {
            meta: db.open_tree("meta")?,
            motions: db.open_tree("motions")?,
            skeletons: db.open_tree("skeletons")?,
            features: db.open_tree("features")?,
            hashes: db.open_tree("hashes")?,
            tasks: db.open_tree("tasks")?,
            templates: db.open_tree("templates")?,
        };
        let store = Store { db, trees, blobs };
        migrate::run(&store)?;
        Ok(store)
    }

    /// The trees (for the engine's own records and for migrations).
    pub fn trees(&self) -> &Trees {
        &self.trees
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

    fn blob_path(&self, hash: &str) -> PathBuf {
        self.blobs.join(&hash[..2]).join(hash)
    }

    /// Stores a raw file under its SHA-256 and returns the hash. Idempotent;
    /// the file is written to a temporary name, synced, then renamed.
    pub fn put_blob(&self, bytes: &[u8]) -> Result<String, StoreError> {
        let hash = sha256_hex(bytes);
        let path = self.blob_path(&hash);
        if path.is_file() {
            return Ok(hash);
        }
        let dir = path.parent().expect("blob paths have a parent");
        let io = |p: &Path| {
            let path = p.display().to_string();
            move |source| StoreError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        // Unique per call: two requests storing the same bytes at once (e.g. the
        // same skeleton in two uploads) must not share a temporary file.
        static NEXT_TMP: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);
        let n = NEXT_TMP.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let tmp = dir.join(format!(".{hash}.{}.{n}.tmp", std::process::id()));
        {
            use std::io::Write;
            let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
            f.write_all(bytes).map_err(io(&tmp))?;
            f.sync_all().map_err(io(&tmp))?;
        }
        std::fs::rename(&tmp, &path).map_err(io(&path))?;
        Ok(hash)
    }

    /// Reads a blob.
    pub fn get_blob(&self, hash: &str) -> Result<Vec<u8>, StoreError> {
        if hash.len() != 64 || !hash.bytes().all(|b| b.is_ascii_hexdigit()) {
            return Err(StoreError::Corrupt(format!("blob name \"{hash}\"")));
        }
        let path = self.blob_path(hash);
        std::fs::read(&path).map_err(|source| StoreError::Io {
            path: path.display().to_string(),
            source,
        })
    }

    fn remove_blob_if_unused(&self, hash: &str) -> Result<(), StoreError> {
        let used = self.motions()?.iter().any(|m| m.motion_blob == hash)
            || self.skeletons()?.iter().any(|s| s.blob == hash);
        if !used {
            let path = self.blob_path(hash);
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => {
                    return Err(StoreError::Io {
                        path: path.display().to_string(),
                        source,
                    })
                }
            }
        }
        Ok(())
    }

    /// The id stored under a content key, if any.
    pub fn lookup_hash(&self, key: &str) -> Result<Option<String>, StoreError> {
        Ok(self
            .trees
            .hashes
            .get(key)?
            .map(|v| String::from_utf8_lossy(&v).into_owned()))
    }

    /// Stores a motion: its record, its feature matrix and its content key,
    /// in one transaction. Returns false (and writes nothing) when the key
    /// is already taken (a concurrent identical upload).
    pub fn insert_motion(
        &self,
        rec: &MotionRecord,
        content_key: &str,
        features: &StoredFeatures,
    ) -> Result<bool, StoreError> {
        let t = &self.trees;
        let fbytes = encode_features(features);
        let rbytes = json(rec);
        let res = (&t.motions, &t.features, &t.hashes).transaction(|(m, f, h)| {
            if h.get(content_key)?.is_some() {
                return Err(ConflictableTransactionError::Abort(()));
            }
            m.insert(rec.id.as_bytes(), rbytes.as_slice())?;
            f.insert(rec.id.as_bytes(), fbytes.as_slice())?;
            h.insert(content_key.as_bytes(), rec.id.as_bytes())?;
            Ok(())
        });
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

    /// Deletes a motion (record, features, content key) in one transaction,
    /// then its blob unless another record uses it. Returns false when absent.
    pub fn delete_motion(&self, id: &str, content_key: &str) -> Result<bool, StoreError> {
        let Some(rec) = self.motion(id)? else {
            return Ok(false);
        };
        let t = &self.trees;
        (&t.motions, &t.features, &t.hashes)
            .transaction(|(m, f, h)| {
                m.remove(id.as_bytes())?;
                f.remove(id.as_bytes())?;
                h.remove(content_key.as_bytes())?;
                Ok::<(), ConflictableTransactionError<()>>(())
            })
            .map_err(|e| match e {
                TransactionError::Storage(e) => StoreError::Sled(e),
                TransactionError::Abort(()) => StoreError::Corrupt("aborted delete".into()),
            })?;
        self.remove_blob_if_unused(&rec.motion_blob)?;
        Ok(true)
    }

    /// Stores a skeleton record (idempotent by id) and its content key.
    pub fn insert_skeleton(&self, rec: &SkeletonRecord) -> Result<(), StoreError> {
        let t = &self.trees;
        let key = format!("skeleton:{}", rec.blob);
        let bytes = json(rec);
        (&t.skeletons, &t.hashes)
            .transaction(|(s, h)| {
                s.insert(rec.id.as_bytes(), bytes.as_slice())?;
                h.insert(key.as_bytes(), rec.id.as_bytes())?;
                Ok::<(), ConflictableTransactionError<()>>(())
            })
            .map_err(|e| match e {
                TransactionError::Storage(e) => StoreError::Sled(e),
                TransactionError::Abort(()) => {
                    StoreError::Corrupt("aborted skeleton insert".into())
                }
            })?;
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
}

#[cfg(test)]
mod blob_tests {
    use super::*;

    #[test]
    fn the_same_blob_stored_at_once_from_many_threads() {
        let dir = tempfile::tempdir().unwrap();
        let store = Store::open(dir.path()).unwrap();
        let bytes = vec![7u8; 1 << 16];
        std::thread::scope(|s| {
            for _ in 0..8 {
                s.spawn(|| {
                    for _ in 0..20 {
                        assert_eq!(store.put_blob(&bytes).unwrap(), sha256_hex(&bytes));
                    }
                });
            }
        });
        assert_eq!(store.get_blob(&sha256_hex(&bytes)).unwrap(), bytes);
    }
}
