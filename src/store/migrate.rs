//! Store format migrations, applied in order at open. Each step has a note
//! in `migrations/NNNN-*.md` saying what changed and why.
//!
//! | version | note |
//! |---|---|
//! | 0 → 1 | `migrations/0001-initial.md`: a store without a version key is an empty store of this build (no earlier format was released) |

use super::{Store, StoreError, FORMAT_VERSION};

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
            other => unreachable!("no migration from version {other}"),
        }
        v += 1;
        store.set_format_version(v)?;
    }
    Ok(())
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
