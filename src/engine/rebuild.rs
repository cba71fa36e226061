//! Rebuilding a store's database from its stored files alone
//! (`relmo reindex`, and at start-up when the database does not open).
//!
//! The files (`blobs/`: the uploads, one sidecar record per motion,
//! skeleton and template) are the source of truth; everything in sled is
//! derived from them. A rebuild writes a new database beside the old one,
//! recomputing every feature matrix from the blobs, and swaps it in only
//! when it is complete. Bad items (a missing or damaged blob, a record
//! that does not read, a file that no longer parses) are skipped and
//! reported one by one; they never stop the rebuild.

use std::collections::HashMap;
use std::sync::Arc;

use rayon::prelude::*;

use super::Error;
use crate::config::Config;
use crate::features::{FeatureMatrix, FeatureSet};
use crate::mocap::load::{
    load, load_c3d_markers, load_motion_with, load_skeleton, C3dOptions, C3dRead, LoadOptions,
    Loaded, MocapFormat, SkeletonSource, Source,
};
use crate::mocap::{JointMap, Limits, MarkerMap, Motion, Skeleton};
use crate::store::{MotionRecord, OpenOptions, RebuildReport, Sidecar, Store, StoredFeatures};

/// The options a stored motion was read with at upload, from its record:
/// its format, frame-rate override and unit, its joint map (BVH), its
/// marker map and gap (C3D).
pub(super) fn stored_options(
    rec: &MotionRecord,
    limits: &Limits,
) -> Result<LoadOptions, crate::mocap::Error> {
    let joint_map = rec
        .joint_map
        .as_deref()
        .map(|t| JointMap::parse(t, "joint_map"))
        .transpose()?;
    Ok(LoadOptions {
        format: MocapFormat::from_name(&rec.format),
        fps: rec.fps_override,
        metres_per_unit: rec.unit,
        joint_map,
        limits: limits.clone(),
        c3d: c3d_options(rec)?,
    })
}

/// Reads a stored motion's file as it was uploaded ([`stored_options`];
/// `skeleton`: its ASF, for AMC).
pub(super) fn load_stored(
    rec: &MotionRecord,
    bytes: &[u8],
    skeleton: Option<&Arc<Skeleton>>,
    limits: &Limits,
) -> Result<Loaded, crate::mocap::Error> {
    let src = Source {
        name: &rec.name,
        bytes,
    };
    let skeleton = skeleton.map_or(SkeletonSource::None, SkeletonSource::Parsed);
    load(src, skeleton, &stored_options(rec, limits)?)
}

/// Parses a stored AMC or BVH motion's file as it was uploaded, without its
/// standard joints (a page of its trajectories reads a few frames).
pub(super) fn load_stored_motion(
    rec: &MotionRecord,
    bytes: &[u8],
    skeleton: Option<&Arc<Skeleton>>,
    limits: &Limits,
) -> Result<Motion, crate::mocap::Error> {
    let src = Source {
        name: &rec.name,
        bytes,
    };
    let skeleton = skeleton.map_or(SkeletonSource::None, SkeletonSource::Parsed);
    Ok(load_motion_with(src, skeleton, &stored_options(rec, limits)?)?.value)
}

/// How a stored C3D motion's markers become joints: its recorded marker
/// map and gap ([`MotionRecord::marker_map`], [`MotionRecord::max_gap_s`]),
/// so that it is read as it was at upload.
fn c3d_options(rec: &MotionRecord) -> Result<C3dOptions, crate::mocap::Error> {
    let marker_map = match &rec.marker_map {
        Some(n) => Some(
            MarkerMap::by_name(n).ok_or_else(|| crate::mocap::Error::Format {
                file: rec.name.clone(),
                message: format!("its marker map \"{n}\" is not a built-in map"),
            })?,
        ),
        None => None,
    };
    Ok(C3dOptions {
        marker_map,
        max_gap_s: rec.max_gap_s.unwrap_or(C3dOptions::default().max_gap_s),
    })
}

/// Reads a stored C3D motion's file as it was uploaded (its marker map,
/// gap, unit and frame-rate override from its record), with its markers.
pub(super) fn load_stored_c3d(
    rec: &MotionRecord,
    bytes: &[u8],
    limits: &Limits,
) -> Result<C3dRead, crate::mocap::Error> {
    let src = Source {
        name: &rec.name,
        bytes,
    };
    let opts = stored_options(rec, limits)?;
    Ok(load_c3d_markers(src, &opts, &opts.c3d)?.value)
}

/// A stored motion's features from its file (any format) and its rate and
/// frames: `(features, fps, n_frames)`.
pub(super) fn stored_features(
    rec: &MotionRecord,
    bytes: &[u8],
    skeleton: Option<&Arc<Skeleton>>,
    limits: &Limits,
) -> Result<(FeatureMatrix, f64, usize), crate::mocap::Error> {
    let l = load_stored(rec, bytes, skeleton, limits)?;
    Ok((
        FeatureSet::standard().compute_loaded(&l),
        l.fps(),
        l.n_frames(),
    ))
}

/// Recomputes a stored motion's record fields and features from its file.
fn recompute(
    rec: &MotionRecord,
    bytes: &[u8],
    skeleton: Option<Arc<Skeleton>>,
    limits: &Limits,
) -> Result<(MotionRecord, StoredFeatures), crate::mocap::Error> {
    let (f, fps, n) = stored_features(rec, bytes, skeleton.as_ref(), limits)?;
    let mut rec = rec.clone();
    rec.fps = fps;
    rec.n_frames = n;
    rec.duration_s = n as f64 / fps;
    Ok((rec, StoredFeatures::of(&f)))
}

/// Rebuilds the database of the store under `config.store.data_dir` from
/// `blobs/` alone (the server must be stopped). The old database, if any,
/// is kept as `db.previous/`.
pub fn rebuild(config: &Config) -> Result<RebuildReport, Error> {
    let dir = &config.store.data_dir;
    let limits: Limits = (&config.limits).into();
    let rb = Store::rebuild(
        dir,
        OpenOptions {
            min_free_mb: config.store.min_free_mb,
        },
    )?;
    let mut report = RebuildReport::default();
    let mut motions = Vec::new();
    let mut templates = Vec::new();
    let mut skeletons: HashMap<String, Arc<Skeleton>> = HashMap::new();
    for (file, rec) in rb.records()? {
        match rec {
            Err(why) => report
                .skipped
                .push((file, format!("unreadable record: {why}"))),
            Ok(Sidecar::Skeleton { record }) => {
                let parsed = rb
                    .store()
                    .get_blob(&record.blob)
                    .map_err(|e| e.to_string())
                    .and_then(|b| {
                        load_skeleton(
                            Source {
                                name: &record.file_name,
                                bytes: &b,
                            },
                            &limits,
                        )
                        .map_err(|e| e.to_string())
                    });
                match parsed {
                    Ok(p) => {
                        rb.add_skeleton(&record)?;
                        skeletons.insert(record.id.clone(), p.value);
                        report.skeletons += 1;
                    }
                    Err(why) => report.skipped.push((file, why)),
                }
            }
            Ok(Sidecar::Motion {
                record,
                content_key,
                ..
            }) => motions.push((file, *record, content_key)),
            Ok(Sidecar::Template { id, record }) => templates.push((id, record)),
        }
    }
    let store = rb.store();
    let computed: Vec<_> = motions
        .par_iter()
        .map(|(file, rec, key)| {
            let skeleton = match &rec.skeleton_id {
                Some(sid) => match skeletons.get(sid) {
                    Some(s) => Some(s.clone()),
                    None => {
                        return (
                            file,
                            key,
                            Err(format!("its skeleton {sid} was not restored")),
                        )
                    }
                },
                None => None,
            };
            let r = store
                .get_blob(&rec.motion_blob)
                .map_err(|e| e.to_string())
                .and_then(|b| recompute(rec, &b, skeleton, &limits).map_err(|e| e.to_string()));
            (file, key, r)
        })
        .collect();
    for (file, key, r) in computed {
        match r {
            Ok((rec, f)) => {
                if rb.add_motion(&rec, key, &f)? {
                    report.motions += 1;
                    report.frames += rec.n_frames;
                } else {
                    report
                        .skipped
                        .push((file.clone(), "a duplicate of another record".into()));
                }
            }
            Err(why) => report.skipped.push((file.clone(), why)),
        }
    }
    for (id, record) in templates {
        rb.add_template(&id, &record)?;
        report.templates += 1;
    }
    rb.commit()?;
    Ok(report)
}
