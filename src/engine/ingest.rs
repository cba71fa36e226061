//! Uploads: parse while the request waits (bad files → 400, nothing stored),
//! then kinematics, features and storage as a task.

use std::sync::Arc;

use super::error::FileError;
use super::{Engine, Error, TaskState, TaskView};
use crate::features::{FeatureMatrix, FeatureSet};
use crate::mocap::load::{
    load_amc, load_motion, load_skeleton, standard_trajectories, Format, LoadOptions, Source,
};
use crate::mocap::{resolve_standard, JointMap, Motion, Skeleton};
use crate::store::{now_s, sha256_hex, MotionRecord, SkeletonRecord, StoredFeatures};

/// An uploaded file.
#[derive(Debug, Clone)]
pub struct NamedFile {
    /// File name as sent.
    pub name: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// One upload request: motion files and what they need.
#[derive(Debug, Clone, Default)]
pub struct Upload {
    /// Motion files (.amc or .bvh).
    pub motions: Vec<NamedFile>,
    /// An ASF for the AMC files.
    pub skeleton: Option<NamedFile>,
    /// Or the id of a stored skeleton.
    pub skeleton_id: Option<String>,
    /// Display name (single-motion uploads only).
    pub name: Option<String>,
    /// Class label for every motion of the upload.
    pub label: Option<String>,
    /// Frame-rate override.
    pub fps: Option<f64>,
    /// A joint map (TOML or JSON) for BVH skeletons.
    pub joint_map: Option<String>,
    /// BVH metres per file unit.
    pub unit: Option<f64>,
}

struct Prepared {
    skeleton: Option<(SkeletonRecord, Vec<u8>)>,
    items: Vec<Item>,
}

struct Item {
    rec: MotionRecord,
    motion: Motion,
    bytes: Vec<u8>,
    key: String,
    joint_map: Option<JointMap>,
}

fn content_key(
    motion_hash: &str,
    skeleton_blob: Option<&str>,
    joint_map: Option<&str>,
    fps: Option<f64>,
    unit: Option<f64>,
) -> String {
    format!(
        "motion:{motion_hash}:{}:{}:{}:{}",
        skeleton_blob.unwrap_or("-"),
        joint_map
            .map(|j| sha256_hex(j.as_bytes()))
            .unwrap_or_else(|| "-".into()),
        fps.map(|f| f.to_string()).unwrap_or_else(|| "-".into()),
        unit.map(|f| f.to_string()).unwrap_or_else(|| "-".into()),
    )
}

fn id_of(prefix: char, key: &str) -> String {
    format!("{prefix}{}", &sha256_hex(key.as_bytes())[..16])
}

/// The content key a stored motion was filed under.
pub(super) fn content_key_of(engine: &Engine, rec: &MotionRecord) -> Result<String, Error> {
    let skel_blob = match &rec.skeleton_id {
        Some(sid) => Some(
            engine
                .store
                .skeleton(sid)?
                .ok_or_else(|| Error::NotFound {
                    what: "skeleton",
                    id: sid.clone(),
                })?
                .blob,
        ),
        None => None,
    };
    Ok(content_key(
        &rec.motion_blob,
        skel_blob.as_deref(),
        rec.joint_map.as_deref(),
        rec.fps_override,
        rec.unit,
    ))
}

fn base_name(name: &str) -> String {
    name.rsplit(['/', '\\']).next().unwrap_or(name).to_string()
}

fn prepare(engine: &Engine, up: Upload) -> Result<Prepared, Error> {
    let bad = |code, message: String| Error::BadRequest { code, message };
    if up.motions.is_empty() {
        return Err(bad(
            "missing_motion",
            "the upload has no `motion` file".into(),
        ));
    }
    if up.motions.len() > engine.config.ingest.max_files_per_request {
        return Err(bad(
            "too_many_files",
            format!(
                "{} motion files, at most {} per request",
                up.motions.len(),
                engine.config.ingest.max_files_per_request
            ),
        ));
    }
    if up.name.is_some() && up.motions.len() > 1 {
        return Err(bad(
            "invalid_field",
            "`name` applies to an upload of a single motion".into(),
        ));
    }
    if let Some(f) = up.fps {
        if !(f.is_finite() && f > 0.0 && f <= 100_000.0) {
            return Err(bad("invalid_field", format!("fps {f} is not a frame rate")));
        }
    }
    if let Some(u) = up.unit {
        if !(u.is_finite() && u > 0.0) {
            return Err(bad(
                "invalid_field",
                format!("unit {u} is not a positive number of metres"),
            ));
        }
    }
    let joint_map = match &up.joint_map {
        Some(t) => Some(JointMap::parse(t, "joint_map")?),
        None => None,
    };
    // The skeleton: uploaded, or stored.
    let skeleton: Option<(Arc<Skeleton>, SkeletonRecord, Option<Vec<u8>>)> =
        match (&up.skeleton, &up.skeleton_id) {
            (Some(_), Some(_)) => {
                return Err(bad(
                    "invalid_field",
                    "give either a `skeleton` file or a `skeleton_id`, not both".into(),
                ))
            }
            (Some(f), None) => {
                let parsed = load_skeleton(Source {
                    name: &f.name,
                    bytes: &f.bytes,
                })
                .map_err(|e| Error::Uploads(vec![FileError::from_mocap(&f.name, &e)]))?;
                let blob = sha256_hex(&f.bytes);
                let rec = SkeletonRecord {
                    id: id_of('s', &blob),
                    name: parsed.value.name.clone(),
                    file_name: base_name(&f.name),
                    blob,
                    n_joints: parsed.value.n_joints(),
                    created_at: now_s(),
                };
                Some((parsed.value, rec, Some(f.bytes.clone())))
            }
            (None, Some(id)) => {
                let (rec, skel) = engine.stored_skeleton(id)?;
                Some((skel, rec, None))
            }
            (None, None) => None,
        };
    let mut errors = Vec::new();
    let mut items = Vec::new();
    for f in up.motions {
        let fname = base_name(&f.name);
        let opts = LoadOptions {
            fps: up.fps,
            metres_per_unit: up.unit,
            joint_map: joint_map.clone(),
        };
        let src = Source {
            name: &fname,
            bytes: &f.bytes,
        };
        let parsed = match (Format::detect(&fname, &f.bytes), &skeleton) {
            (Some(Format::Amc), Some((skel, _, _))) => {
                load_amc(src, skel.clone(), Vec::new()).map(|mut p| {
                    if let Some(fps) = up.fps {
                        p.value.set_fps(fps);
                    }
                    p
                })
            }
            (Some(Format::Amc), None) => Err(crate::mocap::Error::MissingSkeleton {
                file: fname.clone(),
            }),
            _ => load_motion(src, None, &opts),
        };
        let parsed = match parsed {
            Ok(p) => p,
            Err(e) => {
                errors.push(FileError::from_mocap(&fname, &e));
                continue;
            }
        };
        let is_amc = parsed.value.skeleton().format == crate::mocap::SkeletonFormat::Asf;
        // A joint map names BVH joints; ASF skeletons use the built-in bone map.
        let item_map = if is_amc { None } else { joint_map.clone() };
        if let Err(e) = resolve_standard(parsed.value.skeleton(), item_map.as_ref()) {
            errors.push(FileError::from_mocap(&fname, &e));
            continue;
        }
        let m = parsed.value;
        let motion_blob = sha256_hex(&f.bytes);
        let skel_rec = if is_amc {
            skeleton.as_ref().map(|s| &s.1)
        } else {
            None
        };
        let jm_text = if is_amc {
            None
        } else {
            up.joint_map.as_deref()
        };
        let unit = if is_amc { None } else { up.unit };
        let key = content_key(
            &motion_blob,
            skel_rec.map(|s| s.blob.as_str()),
            jm_text,
            up.fps,
            unit,
        );
        let rec = MotionRecord {
            id: id_of('m', &key),
            name: up.name.clone().unwrap_or_else(|| fname.clone()),
            label: up.label.clone(),
            format: if is_amc { "amc".into() } else { "bvh".into() },
            fps: m.fps(),
            n_frames: m.n_frames(),
            duration_s: m.duration_s(),
            skeleton_id: skel_rec.map(|s| s.id.clone()),
            skeleton_name: m.skeleton().name.clone(),
            motion_blob,
            joint_map: jm_text.map(str::to_string),
            unit,
            fps_override: up.fps,
            warnings: parsed.warnings.iter().map(|w| w.to_string()).collect(),
            created_at: now_s(),
        };
        items.push(Item {
            rec,
            motion: m,
            bytes: f.bytes,
            key,
            joint_map: item_map,
        });
    }
    if !errors.is_empty() {
        return Err(Error::Uploads(errors));
    }
    let skeleton = match skeleton {
        Some((_, rec, Some(bytes))) => Some((rec, bytes)),
        _ => None,
    };
    Ok(Prepared { skeleton, items })
}

impl Engine {
    /// Validates and parses an upload (on the CPU pool), then starts a task
    /// that computes and stores its motions. Bad files fail the request and
    /// store nothing.
    pub async fn ingest(self: &Arc<Self>, up: Upload) -> Result<TaskView, Error> {
        let engine = self.clone();
        let prepared = self.cpu(move || prepare(&engine, up)).await??;
        let task = self.tasks.create("ingest", prepared.items.len())?;
        let engine = self.clone();
        let id = task.id.clone();
        tokio::spawn(async move {
            if let Err(e) = engine.run_ingest(&id, prepared).await {
                tracing::error!(task = %id, error = %e, "ingest task failed");
                let _ = engine.tasks.update(&id, |t| {
                    t.state = TaskState::Failed;
                    t.finished_at = Some(now_s());
                    t.errors.push(
                        FileError {
                            file: String::new(),
                            line: None,
                            code: "internal".into(),
                            message: e.to_string(),
                        }
                        .into(),
                    );
                });
            }
        });
        Ok(task)
    }

    async fn run_ingest(self: &Arc<Self>, task_id: &str, p: Prepared) -> Result<(), Error> {
        self.tasks
            .update(task_id, |t| t.state = TaskState::Processing)?;
        if let Some((rec, bytes)) = p.skeleton {
            let engine = self.clone();
            self.blocking(move || -> Result<(), Error> {
                engine.store.put_blob(&bytes)?;
                engine.store.insert_skeleton(&rec)?;
                engine.store.flush()?;
                Ok(())
            })
            .await??;
        }
        let mut failed = false;
        for item in p.items {
            let n = item.rec.n_frames;
            let engine = self.clone();
            let result = async {
                if let Some(existing) = engine.store.lookup_hash(&item.key)? {
                    return Ok::<_, Error>((existing, true));
                }
                let Item {
                    rec,
                    motion,
                    bytes,
                    key,
                    joint_map,
                } = item;
                let features = engine
                    .cpu(move || -> Result<StoredFeatures, Error> {
                        let st = standard_trajectories(&motion, joint_map.as_ref())?;
                        let set = FeatureSet::standard();
                        let f = set.compute(&st);
                        Ok(StoredFeatures {
                            fps: f.fps(),
                            mask: f.feature_mask(),
                            rows: f.rows().to_vec(),
                        })
                    })
                    .await??;
                let engine2 = engine.clone();
                engine
                    .blocking(move || -> Result<(String, bool), Error> {
                        engine2.store.put_blob(&bytes)?;
                        let stored = engine2.store.insert_motion(&rec, &key, &features)?;
                        if stored {
                            let fm = FeatureMatrix::from_rows(
                                features.fps,
                                features.rows.clone(),
                                features.mask,
                                FeatureSet::standard().mirror_permutation(),
                            );
                            engine2.index_add(&rec.id, &rec.name, &fm)?;
                        }
                        // Durable before the task acknowledges it (sled alone syncs every 500 ms).
                        engine2.store.flush()?;
                        if stored {
                            Ok((rec.id, false))
                        } else {
                            Ok((engine2.store.lookup_hash(&key)?.unwrap_or(rec.id), true))
                        }
                    })
                    .await?
            }
            .await;
            match result {
                Ok((id, dup)) => {
                    if !dup {
                        self.metrics.ingested(n);
                    }
                    self.tasks.update(task_id, |t| {
                        t.progress.done += 1;
                        t.progress.frames += n;
                        if dup {
                            t.duplicates.push(id);
                        } else {
                            t.motion_ids.push(id);
                        }
                    })?;
                }
                Err(e) => {
                    failed = true;
                    self.metrics.ingest_failed();
                    self.tasks.update(task_id, |t| {
                        t.progress.done += 1;
                        t.errors.push(
                            FileError {
                                file: String::new(),
                                line: None,
                                code: "store_failed".into(),
                                message: e.to_string(),
                            }
                            .into(),
                        );
                    })?;
                }
            }
        }
        let engine = self.clone();
        self.blocking(move || engine.store.flush()).await??;
        self.tasks.update(task_id, |t| {
            t.state = if failed {
                TaskState::Failed
            } else {
                TaskState::Succeeded
            };
            t.finished_at = Some(now_s());
        })?;
        Ok(())
    }
}
