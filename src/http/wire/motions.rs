//! A stored motion as answers show it.

use serde::Serialize;
use utoipa::ToSchema;

use crate::store::MotionRecord;

/// A stored motion: what the catalogue knows about it.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Motion {
    /// Motion id.
    pub id: String,
    /// Display name (the file name unless given).
    pub name: String,
    /// Class label, if any.
    pub label: Option<String>,
    /// The file format: `amc`, `bvh` or `c3d`.
    pub format: String,
    /// Native frame rate (Hz).
    pub fps: f64,
    /// Frames at the native rate.
    pub n_frames: usize,
    /// Duration in seconds.
    pub duration_s: f64,
    /// The skeleton (ASF) of an AMC motion: an id of `GET /v1/skeletons`.
    pub skeleton_id: Option<String>,
    /// Skeleton name (the ASF `:name` or the BVH file's).
    pub skeleton_name: String,
    /// SHA-256 of the motion file as uploaded.
    pub motion_blob: String,
    /// The joint map given at upload (TOML or JSON), if any.
    pub joint_map: Option<String>,
    /// Metres per file unit (BVH, C3D) given at upload, if any.
    pub unit: Option<f64>,
    /// Frame-rate override given at upload, if any.
    pub fps_override: Option<f64>,
    /// C3D: the marker map that made its standard joints (given at upload,
    /// or guessed from the marker labels); absent for other formats.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub marker_map: Option<String>,
    /// C3D: the longest marker gap (seconds) filled by interpolation;
    /// absent for other formats.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_gap_s: Option<f64>,
    /// Parser warnings (e.g. a truncated last frame that was dropped).
    pub warnings: Vec<String>,
    /// Seconds since the Unix epoch when it was stored.
    pub created_at: u64,
}

impl From<MotionRecord> for Motion {
    fn from(r: MotionRecord) -> Motion {
        Motion {
            id: r.id,
            name: r.name,
            label: r.label,
            format: r.format,
            fps: r.fps,
            n_frames: r.n_frames,
            duration_s: r.duration_s,
            skeleton_id: r.skeleton_id,
            skeleton_name: r.skeleton_name,
            motion_blob: r.motion_blob,
            joint_map: r.joint_map,
            unit: r.unit,
            fps_override: r.fps_override,
            marker_map: r.marker_map,
            max_gap_s: r.max_gap_s,
            warnings: r.warnings,
            created_at: r.created_at,
        }
    }
}
