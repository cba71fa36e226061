//! The file-system edge of the mocap layer: read files, then hand their
//! bytes to the pure parsers.

use std::path::Path;

use super::load::{load, load_motion, LoadOptions, Loaded, Source};
use super::{Error, JointMap, MarkerMap, Motion, Parsed, StandardTrajectories};

/// Largest file relmo reads (2 GiB): a guard against absurd inputs.
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// Reads a whole file, refusing files over [`MAX_FILE_BYTES`].
pub fn read_file(path: &Path) -> Result<Vec<u8>, Error> {
    let io = |source| Error::Io {
        path: path.display().to_string(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(Error::Format {
            file: path.display().to_string(),
            message: format!(
                "file is {} bytes, more than the limit of {MAX_FILE_BYTES}",
                meta.len()
            ),
        });
    }
    std::fs::read(path).map_err(io)
}

/// Reads a joint map file (TOML or JSON).
pub fn read_joint_map(path: &Path) -> Result<JointMap, Error> {
    let bytes = read_file(path)?;
    let text = String::from_utf8_lossy(&bytes);
    JointMap::parse(&text, &path.display().to_string())
}

/// A marker map: a built-in one by name (`plug-in-gait`, `hdm05`), else a
/// TOML file.
pub fn read_marker_map(name_or_path: &Path) -> Result<MarkerMap, Error> {
    if let Some(m) = name_or_path.to_str().and_then(MarkerMap::by_name) {
        return Ok(m);
    }
    let bytes = read_file(name_or_path)?;
    MarkerMap::parse(
        &String::from_utf8_lossy(&bytes),
        &name_or_path.display().to_string(),
    )
}

/// Reads a motion file (and its ASF skeleton for AMC).
pub fn load_files(
    motion: &Path,
    skeleton: Option<&Path>,
    opts: &LoadOptions,
) -> Result<Parsed<Motion>, Error> {
    let m_bytes = read_file(motion)?;
    let m_name = motion.display().to_string();
    let s = match skeleton {
        Some(p) => Some((read_file(p)?, p.display().to_string())),
        None => None,
    };
    load_motion(
        Source {
            name: &m_name,
            bytes: &m_bytes,
        },
        s.as_ref().map(|(b, n)| Source { name: n, bytes: b }),
        opts,
    )
}

/// Reads a motion and returns its standard-joint trajectories.
pub fn load_standard(
    motion: &Path,
    skeleton: Option<&Path>,
    joint_map: Option<&Path>,
) -> Result<StandardTrajectories, Error> {
    let opts = LoadOptions {
        joint_map: joint_map.map(read_joint_map).transpose()?,
        ..LoadOptions::default()
    };
    load_standard_with(motion, skeleton, &opts)
}

/// [`load_standard`] with full [`LoadOptions`] (e.g. a frame-rate override);
/// a C3D file goes through the marker map of `opts.c3d`.
pub fn load_standard_with(
    motion: &Path,
    skeleton: Option<&Path>,
    opts: &LoadOptions,
) -> Result<StandardTrajectories, Error> {
    Ok(load_path(motion, skeleton, opts)?.into_standard())
}

/// Reads a motion file (and, for AMC, its ASF skeleton) with [`load`].
pub fn load_path(
    motion: &Path,
    skeleton: Option<&Path>,
    opts: &LoadOptions,
) -> Result<Loaded, Error> {
    let bytes = read_file(motion)?;
    let name = motion.display().to_string();
    let s = match skeleton {
        Some(p) => Some((read_file(p)?, p.display().to_string())),
        None => None,
    };
    load(
        Source {
            name: &name,
            bytes: &bytes,
        },
        s.as_ref().map(|(b, n)| Source { name: n, bytes: b }).into(),
        opts,
    )
}
