//! The stored files: the source of truth of a store.
//!
//! Under `DATA_DIR/blobs/`:
//! - `ab/abcdef…`: every uploaded file, named by its SHA-256;
//! - `records/<id>.json`: one sidecar record per skeleton and template
//!   ([`Sidecar`]), and per motion stored by format 2: everything sled knows
//!   about it that is not derived from the blobs (names, labels, skeleton
//!   pairing, fps overrides, units, joint maps, creation times);
//! - `records/g-<seq>.jsonl`: the sidecars of the motions one group commit
//!   stored (format 3), one per line, written and synced once for the group
//!   ([`Files::put_group`]); `seq` grows with every group;
//! - `records/<id>.deleted`: a tombstone holding the group sequence number at
//!   the motion's deletion: it hides the motion's records in every older
//!   group (and a format-2 `<id>.json`), never a later re-upload;
//! - `tasks/<id>.json`: one file per upload task, written before the upload
//!   is acknowledged, so an accepted upload survives any crash and resumes.
//!
//! Every file is written to a temporary name in its directory, synced,
//! renamed into place, and the directory is synced: a file is either whole
//! or absent, and a rename that returned is on disk. A write that fails
//! (disk full) removes its temporary file; [`Files::open`] removes the
//! temporary files a crash left. Blobs are checked against their name when
//! read: a damaged blob is an error, never wrong data.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use serde::{Deserialize, Serialize};

use super::{sha256_hex, MotionRecord, SkeletonRecord, StoreError};

/// A sidecar record: the part of the catalogue that the blobs alone cannot
/// give, so that `relmo reindex` can rebuild sled from `blobs/`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Sidecar {
    /// A stored motion.
    Motion {
        /// Its catalogue record (the derived fields are recomputed at rebuild).
        record: Box<MotionRecord>,
        /// The deduplication key it was stored under.
        content_key: String,
        /// The blob of its ASF skeleton (AMC motions).
        skeleton_blob: Option<String>,
        /// The upload task that stored it.
        #[serde(default)]
        task: Option<String>,
    },
    /// A stored ASF skeleton.
    Skeleton {
        /// Its record.
        record: Box<SkeletonRecord>,
    },
    /// A stored motion template (its JSON, as the engine writes it).
    Template {
        /// Template id.
        id: String,
        /// The engine's template record.
        record: serde_json::Value,
    },
}

/// One sidecar record as listed: its file (`records/<id>.json`) and the
/// record, or why it could not be read.
pub type RecordEntry = (String, Result<Sidecar, String>);

/// Striped locks that make "store a blob" and "remove an unreferenced blob"
/// atomic with respect to each other for the same hash.
const STRIPES: usize = 64;

/// The file side of a store.
#[derive(Debug)]
pub struct Files {
    root: PathBuf,
    stripes: Vec<parking_lot::Mutex<()>>,
    /// The sequence number of the next group file.
    next_group: AtomicU64,
}

/// The file name of group `seq`.
fn group_name(seq: u64) -> String {
    format!("g-{seq:020}.jsonl")
}

/// The sequence number of a group file name.
fn group_seq(name: &str) -> Option<u64> {
    name.strip_prefix("g-")?
        .strip_suffix(".jsonl")?
        .parse()
        .ok()
}

static NEXT_TMP: AtomicU64 = AtomicU64::new(0);

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> StoreError + '_ {
    move |source| StoreError::from_io(path, source)
}

/// Syncs a directory so that a rename or removal in it is durable.
fn sync_dir(dir: &Path) -> Result<(), StoreError> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io(dir))
}

/// Creates a directory and its missing ancestors durably: after each is
/// created, the directory holding its entry is synced, so that a file
/// synced inside it later cannot lose its path in a crash (POSIX makes a
/// new directory entry durable only through its parent's sync; some file
/// systems order it anyway, others do not). Existing directories cost one
/// `stat`.
pub(crate) fn create_dir_durably(dir: &Path) -> Result<(), StoreError> {
    if dir.is_dir() {
        return Ok(());
    }
    let mut missing = Vec::new();
    let mut d = dir;
    while !d.is_dir() {
        missing.push(d);
        match d.parent() {
            Some(p) if !p.as_os_str().is_empty() => d = p,
            _ => break,
        }
    }
    for m in missing.iter().rev() {
        match std::fs::create_dir(m) {
            Ok(()) => {}
            // created meanwhile by another writer, which syncs it too
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
            Err(e) => return Err(StoreError::from_io(m, e)),
        }
        if let Some(parent) = m.parent().filter(|p| !p.as_os_str().is_empty()) {
            sync_dir(parent)?;
        }
    }
    Ok(())
}

/// Removes a file and syncs its directory (a file already gone is not an
/// error).
fn remove_durably(path: &Path) -> Result<(), StoreError> {
    match std::fs::remove_file(path) {
        Ok(()) => sync_dir(path.parent().expect("a file in a directory")),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(()),
        Err(e) => Err(StoreError::from_io(path, e)),
    }
}

/// Writes `bytes` to `path` atomically and durably (temporary file, sync,
/// rename, directory sync). On failure the temporary file is removed.
pub(crate) fn write_atomic(path: &Path, bytes: &[u8], durable: bool) -> Result<(), StoreError> {
    let dir = path.parent().expect("store paths have a parent");
    let n = NEXT_TMP.fetch_add(1, Ordering::Relaxed);
    let file = path
        .file_name()
        .map(|f| f.to_string_lossy())
        .unwrap_or_default();
    // Unique per call: two requests storing the same bytes at once must not
    // share a temporary file.
    let tmp = dir.join(format!(".{file}.{}.{n}.tmp", std::process::id()));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        if durable {
            f.sync_all()?;
        }
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(StoreError::from_io(path, e));
    }
    if durable {
        sync_dir(dir)?;
    }
    Ok(())
}

fn stripe_of(hash: &str) -> usize {
    hash.get(..2)
        .and_then(|h| usize::from_str_radix(h, 16).ok())
        .unwrap_or(0)
        % STRIPES
}

fn is_hash(s: &str) -> bool {
    s.len() == 64 && s.bytes().all(|b| matches!(b, b'0'..=b'9' | b'a'..=b'f'))
}

fn is_id(s: &str) -> bool {
    !s.is_empty() && s.len() <= 64 && s.bytes().all(|b| b.is_ascii_alphanumeric())
}

impl Files {
    /// Opens the file side under `root` (`DATA_DIR/blobs`), creating its
    /// directories, and removes the temporary files an interrupted write left.
    pub fn open(root: &Path) -> Result<Files, StoreError> {
        for d in [root.to_path_buf(), root.join("records"), root.join("tasks")] {
            create_dir_durably(&d)?;
        }
        let mut files = Files {
            root: root.to_path_buf(),
            stripes: (0..STRIPES).map(|_| parking_lot::Mutex::new(())).collect(),
            next_group: AtomicU64::new(1),
        };
        files.remove_temporaries()?;
        let records = root.join("records");
        let mut next = 1;
        for e in std::fs::read_dir(&records).map_err(io(&records))? {
            let e = e.map_err(io(&records))?;
            if let Some(seq) = group_seq(&e.file_name().to_string_lossy()) {
                next = next.max(seq + 1);
            }
        }
        files.next_group = AtomicU64::new(next);
        Ok(files)
    }

    fn remove_temporaries(&self) -> Result<(), StoreError> {
        let mut dirs = vec![self.root.join("records"), self.root.join("tasks")];
        for e in std::fs::read_dir(&self.root).map_err(io(&self.root))? {
            let e = e.map_err(io(&self.root))?;
            if e.file_type().map(|t| t.is_dir()).unwrap_or(false) {
                dirs.push(e.path());
            }
        }
        dirs.sort();
        dirs.dedup();
        for d in dirs {
            for e in std::fs::read_dir(&d).map_err(io(&d))? {
                let e = e.map_err(io(&d))?;
                let name = e.file_name().to_string_lossy().into_owned();
                if name.starts_with('.') && name.ends_with(".tmp") {
                    let _ = std::fs::remove_file(e.path());
                }
            }
        }
        Ok(())
    }

    fn stripe(&self, hash: &str) -> parking_lot::MutexGuard<'_, ()> {
        self.stripes[stripe_of(hash)].lock()
    }

    /// Holds the lock of `hash`'s stripe: no blob of it is stored or
    /// removed meanwhile.
    pub fn lock(&self, hash: &str) -> parking_lot::MutexGuard<'_, ()> {
        self.stripe(hash)
    }

    /// Holds the stripe locks of every hash (taken in stripe order, so two
    /// callers never deadlock).
    pub fn lock_all<'a>(
        &self,
        hashes: impl Iterator<Item = &'a str>,
    ) -> Vec<parking_lot::MutexGuard<'_, ()>> {
        let mut idx: Vec<usize> = hashes.map(stripe_of).collect();
        idx.sort_unstable();
        idx.dedup();
        idx.into_iter().map(|i| self.stripes[i].lock()).collect()
    }

    fn blob_path(&self, hash: &str) -> PathBuf {
        self.root.join(&hash[..2]).join(hash)
    }

    /// Stores a raw file under its SHA-256 (given) durably, then runs `pin`
    /// while no removal of the same hash can run, so that a concurrent
    /// delete never removes a blob that `pin` has just claimed.
    pub fn put_blob_pinned(
        &self,
        hash: &str,
        bytes: &[u8],
        pin: impl FnOnce(),
    ) -> Result<(), StoreError> {
        if !is_hash(hash) {
            return Err(StoreError::Corrupt(format!("blob name \"{hash}\"")));
        }
        let _g = self.stripe(hash);
        let path = self.blob_path(hash);
        if !path.is_file() {
            create_dir_durably(path.parent().expect("blob paths have a parent"))?;
            write_atomic(&path, bytes, true)?;
        }
        pin();
        Ok(())
    }

    /// Reads a blob and checks it against its hash.
    pub fn get_blob(&self, hash: &str) -> Result<Vec<u8>, StoreError> {
        if !is_hash(hash) {
            return Err(StoreError::Corrupt(format!("blob name \"{hash}\"")));
        }
        let path = self.blob_path(hash);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(StoreError::MissingBlob(hash.to_string()))
            }
            Err(e) => return Err(StoreError::from_io(&path, e)),
        };
        if sha256_hex(&bytes) != hash {
            return Err(StoreError::DamagedBlob(hash.to_string()));
        }
        Ok(bytes)
    }

    /// Whether a blob file exists (not checked).
    pub fn has_blob(&self, hash: &str) -> bool {
        is_hash(hash) && self.blob_path(hash).is_file()
    }

    /// Removes a blob if `unused()` says so, atomically with respect to
    /// [`Files::put_blob_pinned`] of the same hash.
    pub fn remove_blob_if(
        &self,
        hash: &str,
        unused: impl FnOnce() -> Result<bool, StoreError>,
    ) -> Result<bool, StoreError> {
        if !is_hash(hash) {
            return Ok(false);
        }
        let _g = self.stripe(hash);
        if !unused()? {
            return Ok(false);
        }
        let path = self.blob_path(hash);
        match std::fs::remove_file(&path) {
            Ok(()) => Ok(true),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(false),
            Err(e) => Err(StoreError::from_io(&path, e)),
        }
    }

    fn record_path(&self, id: &str) -> Result<PathBuf, StoreError> {
        if !is_id(id) {
            return Err(StoreError::Corrupt(format!("record id \"{id}\"")));
        }
        Ok(self.root.join("records").join(format!("{id}.json")))
    }

    /// Writes a sidecar record durably.
    pub fn put_record(&self, id: &str, rec: &Sidecar) -> Result<(), StoreError> {
        let bytes = serde_json::to_vec_pretty(rec).expect("sidecars serialise");
        write_atomic(&self.record_path(id)?, &bytes, true)
    }

    /// One sidecar record, if present and readable.
    pub fn record(&self, id: &str) -> Result<Option<Sidecar>, StoreError> {
        let path = self.record_path(id)?;
        match std::fs::read(&path) {
            Ok(b) => serde_json::from_slice(&b)
                .map(Some)
                .map_err(|e| StoreError::Corrupt(format!("record {id}: {e}"))),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(StoreError::from_io(&path, e)),
        }
    }

    /// Removes a sidecar record (durably).
    pub fn remove_record(&self, id: &str) -> Result<(), StoreError> {
        remove_durably(&self.record_path(id)?)
    }

    /// Writes the sidecars of one group commit as one file, synced once,
    /// and returns its sequence number (larger than every group's before).
    pub fn put_group<'a>(
        &self,
        records: impl Iterator<Item = &'a Sidecar>,
    ) -> Result<u64, StoreError> {
        let bytes = Files::group_lines(records);
        let seq = self.reserve_group();
        self.put_group_at(seq, &bytes)?;
        Ok(seq)
    }

    /// Takes the next group sequence number without writing anything: for
    /// a change that marks its intent ([`Files::put_edit_mark`]) before its
    /// group is written. A number reserved and never written is a gap in
    /// the sequence, which nothing minds.
    pub fn reserve_group(&self) -> u64 {
        self.next_group.fetch_add(1, Ordering::SeqCst)
    }

    /// Writes group `seq` (reserved by [`Files::reserve_group`]) from its
    /// serialised lines, synced.
    pub fn put_group_at(&self, seq: u64, lines: &[u8]) -> Result<(), StoreError> {
        let path = self.root.join("records").join(group_name(seq));
        write_atomic(&path, lines, true)
    }

    /// The serialised lines of sidecars, as [`Files::put_group_at`] takes them.
    pub fn group_lines<'a>(records: impl Iterator<Item = &'a Sidecar>) -> Vec<u8> {
        let mut bytes = Vec::new();
        for r in records {
            serde_json::to_writer(&mut bytes, r).expect("sidecars serialise");
            bytes.push(b'\n');
        }
        bytes
    }

    /// Removes group `seq` (durably; a group already gone is not an error):
    /// the undo of an edit whose transaction did not happen.
    pub fn remove_group(&self, seq: u64) -> Result<(), StoreError> {
        remove_durably(&self.root.join("records").join(group_name(seq)))
    }

    fn edit_mark_path(&self, id: &str) -> Result<PathBuf, StoreError> {
        if !is_id(id) {
            return Err(StoreError::Corrupt(format!("record id \"{id}\"")));
        }
        Ok(self.root.join("records").join(format!("{id}.editing")))
    }

    /// Marks, durably, that motion `id` is being edited through group `seq`
    /// (`records/<id>.editing`, holding `seq`), before that group is
    /// written; [`Files::remove_edit_mark`] clears it once the edit's
    /// transaction is durable. A mark found at open is an interrupted edit
    /// (`Store::open` settles it).
    pub fn put_edit_mark(&self, id: &str, seq: u64) -> Result<(), StoreError> {
        write_atomic(&self.edit_mark_path(id)?, seq.to_string().as_bytes(), true)
    }

    /// Removes motion `id`'s edit mark (durably).
    pub fn remove_edit_mark(&self, id: &str) -> Result<(), StoreError> {
        remove_durably(&self.edit_mark_path(id)?)
    }

    /// Every edit mark: `(motion id, group)`, in id order.
    pub fn edit_marks(&self) -> Result<Vec<(String, u64)>, StoreError> {
        self.marks(".editing")
    }

    /// The sequence number the next group will have: a tombstone written
    /// now hides every group stored before it and none stored after.
    pub fn next_group(&self) -> u64 {
        self.next_group.load(Ordering::SeqCst)
    }

    fn tombstone_path(&self, id: &str) -> Result<PathBuf, StoreError> {
        if !is_id(id) {
            return Err(StoreError::Corrupt(format!("record id \"{id}\"")));
        }
        Ok(self.root.join("records").join(format!("{id}.deleted")))
    }

    /// Writes a motion's tombstone durably (module docs): its records in
    /// groups before `group` no longer count.
    pub fn put_tombstone(&self, id: &str, group: u64) -> Result<(), StoreError> {
        write_atomic(
            &self.tombstone_path(id)?,
            group.to_string().as_bytes(),
            true,
        )
    }

    /// A motion's tombstone, if any: the group sequence number it holds.
    pub fn tombstone(&self, id: &str) -> Result<Option<u64>, StoreError> {
        let path = self.tombstone_path(id)?;
        match std::fs::read_to_string(&path) {
            Ok(t) => Ok(Some(t.trim().parse().map_err(|_| {
                StoreError::Corrupt(format!("tombstone of {id}: \"{}\"", t.trim()))
            })?)),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(StoreError::from_io(&path, e)),
        }
    }

    /// Removes a motion's tombstone (durably).
    pub fn remove_tombstone(&self, id: &str) -> Result<(), StoreError> {
        remove_durably(&self.tombstone_path(id)?)
    }

    /// Every motion tombstone: `(motion id, group)`.
    pub fn tombstones(&self) -> Result<Vec<(String, u64)>, StoreError> {
        self.marks(".deleted")
    }

    /// The `records/<id><suffix>` files that hold a group number (tombstones,
    /// edit marks): `(id, group)`, in id order.
    fn marks(&self, suffix: &str) -> Result<Vec<(String, u64)>, StoreError> {
        let dir = self.root.join("records");
        let mut out = Vec::new();
        for e in std::fs::read_dir(&dir).map_err(io(&dir))? {
            let e = e.map_err(io(&dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            let Some(id) = name.strip_suffix(suffix) else {
                continue;
            };
            if !is_id(id) {
                continue;
            }
            let path = dir.join(&name);
            let text = match std::fs::read_to_string(&path) {
                Ok(t) => t,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(StoreError::from_io(&path, e)),
            };
            let g = text
                .trim()
                .parse()
                .map_err(|_| StoreError::Corrupt(format!("records/{name}: \"{}\"", text.trim())))?;
            out.push((id.to_string(), g));
        }
        out.sort();
        Ok(out)
    }

    /// Every live sidecar record: `(file, record or why it could not be
    /// read)`, single records in file-name order, then the groups' in group
    /// order. A motion hidden by its tombstone is left out; a motion stored
    /// by several groups (a group commit a crash interrupted and that ran
    /// again) is listed once, from its latest group. A group line is named
    /// `records/g-….jsonl:LINE (motion ID)`.
    pub fn records(&self) -> Result<Vec<RecordEntry>, StoreError> {
        let dir = self.root.join("records");
        let tomb: std::collections::HashMap<String, u64> = self.tombstones()?.into_iter().collect();
        let hidden = |id: &str, group: u64| tomb.get(id).is_some_and(|&t| t > group);
        let mut singles = Vec::new();
        let mut groups = Vec::new();
        for e in std::fs::read_dir(&dir).map_err(io(&dir))? {
            let e = e.map_err(io(&dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') {
                continue;
            }
            if let Some(seq) = group_seq(&name) {
                groups.push((seq, name));
            } else if name.ends_with(".json") {
                singles.push(name);
            }
        }
        singles.sort();
        groups.sort();
        let mut out: Vec<RecordEntry> = Vec::new();
        for name in singles {
            let rec = std::fs::read(dir.join(&name))
                .map_err(|e| e.to_string())
                .and_then(|b| serde_json::from_slice::<Sidecar>(&b).map_err(|e| e.to_string()));
            if let Ok(Sidecar::Motion { record, .. }) = &rec {
                if hidden(&record.id, 0) {
                    continue;
                }
            }
            out.push((format!("records/{name}"), rec));
        }
        // Motion id → its entry in `out`, so a later group replaces it.
        let mut at: std::collections::HashMap<String, usize> = out
            .iter()
            .enumerate()
            .filter_map(|(i, (_, r))| match r {
                Ok(Sidecar::Motion { record, .. }) => Some((record.id.clone(), i)),
                _ => None,
            })
            .collect();
        for (seq, name) in groups {
            let text = match std::fs::read(dir.join(&name)) {
                Ok(t) => t,
                Err(e) => {
                    out.push((format!("records/{name}"), Err(e.to_string())));
                    continue;
                }
            };
            for (i, line) in text.split(|&b| b == b'\n').enumerate() {
                if line.iter().all(u8::is_ascii_whitespace) {
                    continue;
                }
                let rec = serde_json::from_slice::<Sidecar>(line).map_err(|e| e.to_string());
                let id = match &rec {
                    Ok(Sidecar::Motion { record, .. }) => Some(record.id.clone()),
                    _ => None,
                };
                let file = match &id {
                    Some(id) => format!("records/{name}:{} (motion {id})", i + 1),
                    None => format!("records/{name}:{}", i + 1),
                };
                match id {
                    Some(id) if hidden(&id, seq) => {}
                    Some(id) => match at.get(&id) {
                        Some(&k) => out[k] = (file, rec),
                        None => {
                            at.insert(id, out.len());
                            out.push((file, rec));
                        }
                    },
                    None => out.push((file, rec)),
                }
            }
        }
        Ok(out)
    }

    fn task_path(&self, id: &str) -> Result<PathBuf, StoreError> {
        if !is_id(id) {
            return Err(StoreError::Corrupt(format!("task id \"{id}\"")));
        }
        Ok(self.root.join("tasks").join(format!("{id}.json")))
    }

    /// Writes a task file; `durable` syncs it (creation and completion).
    pub fn put_task(&self, id: &str, bytes: &[u8], durable: bool) -> Result<(), StoreError> {
        write_atomic(&self.task_path(id)?, bytes, durable)
    }

    /// Every task file: `(file name, bytes)`, in name order.
    pub fn tasks(&self) -> Result<Vec<(String, Vec<u8>)>, StoreError> {
        let dir = self.root.join("tasks");
        let mut out = Vec::new();
        for e in std::fs::read_dir(&dir).map_err(io(&dir))? {
            let e = e.map_err(io(&dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with('.') || !name.ends_with(".json") {
                continue;
            }
            let bytes = std::fs::read(e.path()).map_err(io(&e.path()))?;
            out.push((name, bytes));
        }
        out.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(out)
    }

    /// The directory (for free-space checks and copies).
    pub fn root(&self) -> &Path {
        &self.root
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn directories_created_at_once_from_many_threads() {
        let dir = tempfile::tempdir().unwrap();
        let deep = dir.path().join("a").join("b").join("c");
        std::thread::scope(|s| {
            for _ in 0..8 {
                s.spawn(|| create_dir_durably(&deep).unwrap());
            }
        });
        assert!(deep.is_dir());
        create_dir_durably(&deep).unwrap();
        // a file where a directory should be is an error, not a panic
        std::fs::write(dir.path().join("f"), b"x").unwrap();
        assert!(create_dir_durably(&dir.path().join("f").join("g")).is_err());
    }

    #[test]
    fn the_same_blob_stored_at_once_from_many_threads() {
        let dir = tempfile::tempdir().unwrap();
        let files = Files::open(dir.path()).unwrap();
        let bytes = vec![7u8; 1 << 16];
        let hash = sha256_hex(&bytes);
        std::thread::scope(|s| {
            for _ in 0..8 {
                s.spawn(|| {
                    for _ in 0..20 {
                        files.put_blob_pinned(&hash, &bytes, || {}).unwrap();
                    }
                });
            }
        });
        assert_eq!(files.get_blob(&hash).unwrap(), bytes);
    }

    #[test]
    fn a_damaged_blob_is_an_error_not_data() {
        let dir = tempfile::tempdir().unwrap();
        let files = Files::open(dir.path()).unwrap();
        let bytes = b"HIERARCHY\n".to_vec();
        let hash = sha256_hex(&bytes);
        files.put_blob_pinned(&hash, &bytes, || {}).unwrap();
        let path = dir.path().join(&hash[..2]).join(&hash);
        std::fs::write(&path, b"HIERARCHX\n").unwrap();
        assert!(matches!(
            files.get_blob(&hash),
            Err(StoreError::DamagedBlob(_))
        ));
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(
            files.get_blob(&hash),
            Err(StoreError::MissingBlob(_))
        ));
    }

    #[test]
    fn temporaries_of_interrupted_writes_are_removed_at_open() {
        let dir = tempfile::tempdir().unwrap();
        drop(Files::open(dir.path()).unwrap());
        std::fs::create_dir_all(dir.path().join("ab")).unwrap();
        let stale = dir.path().join("ab").join(".abc.1.2.tmp");
        std::fs::write(&stale, b"half").unwrap();
        let stale_task = dir.path().join("tasks").join(".t1.json.1.2.tmp");
        std::fs::write(&stale_task, b"half").unwrap();
        drop(Files::open(dir.path()).unwrap());
        assert!(!stale.exists() && !stale_task.exists());
    }
}
