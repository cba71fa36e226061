//! Store format migrations, applied in order at open. Each step has a note
//! in `migrations/NNNN-*.md` saying what changed and why.
//!
//! | version | note |
//! |---|---|
//! | 0 → 1 | `migrations/0001-initial.md`: a store without a version key is an empty store of this build (no earlier format was released) |
//! | 1 → 2 | `migrations/0002-sidecars.md`: sidecar records, blob reference counts, content keys by id, task files |
//!
//! A migration only adds: it never removes or rewrites what the older
//! format stored, so a failed migration leaves a store the older relmo opens.

use super::{count, Sidecar, Store, StoreError, FORMAT_VERSION};

/// Brings the store to [`FORMAT_VERSION`], or refuses a newer one.
pub fn run(store: &Store) -> Result<(), StoreError> {
    let mut v = store.format_version()?;
    if v > FORMAT_VERSION {
        return Err(StoreError::IncompatibleFormat {
            found: v,
            supported: FORMAT_VERSION,
        });
    }
    while v < FORMAT_VERSION {
        match v {
            0 => {
                // 0001: stamp the version. A versionless store must be empty:
                // every build that writes records also writes the version.
                if store.n_motions() > 0 {
                    return Err(StoreError::Corrupt(
                        "motions found in a store without a format version".into(),
                    ));
                }
            }
            1 => sidecars_and_refs(store)?,
            // 0003: group files, tombstones, the `groups` and `docs` trees.
            // Nothing to copy: a motion of format 2 keeps its `<id>.json`
            // sidecar (group 0), and the engine writes the index documents
            // from the feature matrices when it finds them missing.
            2 => {}
            other => unreachable!("no migration from version {other}"),
        }
        v += 1;
        store.set_format_version(v)?;
    }
    Ok(())
}

/// 0002: writes a sidecar record for every motion, skeleton and template,
/// the `keys` (motion id → content key) and `refs` (blob → motions) trees,
/// and one task file per stored task.
fn sidecars_and_refs(store: &Store) -> Result<(), StoreError> {
    let t = store.trees();
    let mut key_of = std::collections::HashMap::new();
    for kv in t.hashes.iter() {
        let (k, v) = kv?;
        if k.starts_with(b"motion:") {
            key_of.insert(v.to_vec(), String::from_utf8_lossy(&k).into_owned());
        }
    }
    t.refs.clear()?;
    for rec in store.motions()? {
        let Some(key) = key_of.get(rec.id.as_bytes()) else {
            return Err(StoreError::Corrupt(format!(
                "motion {} has no content key",
                rec.id
            )));
        };
        let skeleton_blob = match &rec.skeleton_id {
            Some(sid) => store.skeleton(sid)?.map(|s| s.blob),
            None => None,
        };
        t.keys.insert(rec.id.as_bytes(), key.as_bytes())?;
        let n = count(t.refs.get(&rec.motion_blob)?) + 1;
        t.refs
            .insert(rec.motion_blob.as_bytes(), &n.to_be_bytes())?;
        store.files().put_record(
            &rec.id,
            &Sidecar::Motion {
                record: Box::new(rec.clone()),
                content_key: key.clone(),
                skeleton_blob,
                task: None,
            },
        )?;
    }
    for rec in store.skeletons()? {
        store.files().put_record(
            &rec.id,
            &Sidecar::Skeleton {
                record: Box::new(rec.clone()),
            },
        )?;
    }
    for kv in t.templates.iter() {
        let (k, v) = kv?;
        let id = String::from_utf8_lossy(&k).into_owned();
        let record: serde_json::Value = serde_json::from_slice(&v)
            .map_err(|e| StoreError::Corrupt(format!("template {id}: {e}")))?;
        store.files().put_record(
            &id,
            &Sidecar::Template {
                id: id.clone(),
                record,
            },
        )?;
    }
    for kv in t.tasks.iter() {
        let (k, v) = kv?;
        let id = String::from_utf8_lossy(&k).into_owned();
        store.files().put_task(&id, &v, true)?;
    }
    store.flush()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_versionless_empty_store_is_stamped_and_newer_ones_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        {
            // A store as written before format versions existed: no meta key.
            let db = sled::open(dir.path().join("db")).unwrap();
            db.open_tree("motions").unwrap();
            db.flush().unwrap();
        }
        let s = Store::open(dir.path()).unwrap();
        assert_eq!(s.format_version().unwrap(), FORMAT_VERSION);
        s.set_format_version(FORMAT_VERSION + 1).unwrap();
        s.flush().unwrap();
        drop(s);
        match Store::open(dir.path()) {
            Err(StoreError::IncompatibleFormat { found, supported }) => {
                assert_eq!((found, supported), (FORMAT_VERSION + 1, FORMAT_VERSION))
            }
            other => panic!("expected IncompatibleFormat, got {other:?}"),
        }
    }

    #[test]
    fn a_versionless_store_with_motions_is_refused_as_corrupt() {
        let dir = tempfile::tempdir().unwrap();
        {
            let db = sled::open(dir.path().join("db")).unwrap();
            db.open_tree("motions").unwrap().insert("m1", "{}").unwrap();
            db.flush().unwrap();
        }
        assert!(matches!(
            Store::open(dir.path()),
            Err(StoreError::Corrupt(_))
        ));
    }
}
