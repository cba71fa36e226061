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
