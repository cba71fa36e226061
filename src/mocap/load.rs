//! Reading a motion from bytes: format detection, skeleton pairing, options,
//! and the standard-joint view the features use.

use std::sync::Arc;

use super::c3d;
use super::error::Error;
use super::jointmap::{resolve_standard, JointMap};
use super::markermap::{MarkerJoints, MarkerMap};
use super::skeleton::{Skeleton, SkeletonFormat};
use super::{
    amc, asf, bvh, standard_names, Limits, Motion, Parsed, StandardJoint, StandardTrajectories,
    Trajectories,
};

/// A mocap file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum MocapFormat {
    /// Acclaim skeleton.
    Asf,
    /// Acclaim motion (needs its ASF).
    Amc,
    /// Biovision hierarchy + motion.
    Bvh,
    /// C3D markers ([`load_c3d`]).
    C3d,
}

impl MocapFormat {
    /// The format named by its lower-case name (`amc`, `bvh`, `c3d`, `asf`:
    /// a stored motion's [`crate::store::MotionRecord::format`]).
    pub fn from_name(name: &str) -> Option<MocapFormat> {
        match name {
            "asf" => Some(MocapFormat::Asf),
            "amc" => Some(MocapFormat::Amc),
            "bvh" => Some(MocapFormat::Bvh),
            "c3d" => Some(MocapFormat::C3d),
            _ => None,
        }
    }

    /// The lower-case name ([`MocapFormat::from_name`]).
    pub fn name(self) -> &'static str {
        match self {
            MocapFormat::Asf => "asf",
            MocapFormat::Amc => "amc",
            MocapFormat::Bvh => "bvh",
            MocapFormat::C3d => "c3d",
        }
    }

    /// Detects the format from the file extension (case-insensitive), or,
    /// without a known extension, from the first bytes.
    pub fn detect(name: &str, bytes: &[u8]) -> Option<MocapFormat> {
        let ext = std::path::Path::new(name)
            .extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase());
        match ext.as_deref() {
            Some("asf") => return Some(MocapFormat::Asf),
            Some("amc") => return Some(MocapFormat::Amc),
            Some("bvh") => return Some(MocapFormat::Bvh),
            Some("c3d") => return Some(MocapFormat::C3d),
            _ => {}
        }
        let head = &bytes[..bytes.len().min(4096)];
        let head = String::from_utf8_lossy(head).to_ascii_lowercase();
        if head.trim_start().starts_with("hierarchy") {
            Some(MocapFormat::Bvh)
        } else if head.contains(":bonedata") || head.contains(":hierarchy") {
            Some(MocapFormat::Asf)
        } else if head.contains(":fully-specified")
            || head.contains(":degrees")
            || head.contains(":radians")
        {
            Some(MocapFormat::Amc)
        } else if bytes.len() >= 512 && c3d::is_c3d(bytes) {
            Some(MocapFormat::C3d)
        } else {
            None
        }
    }
}

/// One input file: a display name (for messages and format detection) and its bytes.
#[derive(Debug, Clone, Copy)]
pub struct Source<'a> {
    /// File name or other display name.
    pub name: &'a str,
    /// The raw bytes.
    pub bytes: &'a [u8],
}

/// Options for reading a motion ([`load`]).
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// The file's format when the caller knows it (a stored motion's
    /// record); `None` = [`MocapFormat::detect`] from the name and bytes.
    pub format: Option<MocapFormat>,
    /// Frame rate to use instead of the file's (AMC files carry none; the
    /// default is 120 Hz unless `:SAMPLES-PER-SECOND` says otherwise).
    pub fps: Option<f64>,
    /// Metres per file length unit for BVH (overrides the joint map's `unit`
    /// and the guess).
    pub metres_per_unit: Option<f64>,
    /// A user joint map for a BVH skeleton; `None` = the built-in maps.
    /// ASF skeletons always use the built-in bone map (algorithms.md §1.1).
    pub joint_map: Option<JointMap>,
    /// Sizes and rates checked while reading (the frame rate of the file
    /// and of `fps`); the default is `config/default.toml`'s `[limits]`.
    pub limits: Limits,
    /// How a C3D file's markers become the standard joints.
    pub c3d: C3dOptions,
}

/// Parses an ASF skeleton, checking `limits` (joints, depth).
pub fn load_skeleton(src: Source<'_>, limits: &Limits) -> Result<Parsed<Arc<Skeleton>>, Error> {
    match MocapFormat::detect(src.name, src.bytes) {
        Some(MocapFormat::Asf) | None => {
            let p = asf::parse_asf_with(src.bytes, src.name, limits)?;
            Ok(Parsed {
                value: Arc::new(p.value),
                warnings: p.warnings,
            })
        }
        Some(f) => Err(Error::Format {
            file: src.name.to_string(),
            message: format!("a skeleton must be an ASF file, this is {f:?}"),
        }),
    }
}

/// Where an AMC motion's skeleton comes from ([`load`]).
#[derive(Debug, Clone, Copy, Default)]
pub enum SkeletonSource<'a> {
    /// None given: BVH carries its own and C3D needs none; an AMC motion
    /// fails with [`Error::MissingSkeleton`].
    #[default]
    None,
    /// An ASF file, parsed here (its warnings come first).
    File(Source<'a>),
    /// An ASF parsed already (an upload's shared or a stored skeleton).
    Parsed(&'a Arc<Skeleton>),
}

impl<'a> From<Option<Source<'a>>> for SkeletonSource<'a> {
    fn from(s: Option<Source<'a>>) -> SkeletonSource<'a> {
        s.map_or(SkeletonSource::None, SkeletonSource::File)
    }
}

/// What [`load`] read: a skeleton's motion, or C3D markers mapped to joints.
#[derive(Debug, Clone)]
// One per file read, never in a collection: boxing a variant buys nothing.
#[allow(clippy::large_enum_variant)]
enum Body {
    /// AMC or BVH.
    Skeletal {
        /// The motion (frame rate overridden when asked).
        motion: Motion,
        /// Its standard joints' indices and the map that gave them
        /// ([`resolve_standard`]).
        joints: [usize; StandardJoint::COUNT],
        joint_map: String,
        /// Their trajectories, by forward kinematics on first use.
        standard: std::sync::OnceLock<StandardTrajectories>,
    },
    /// C3D: the marker map's joints, with a known bit per frame and joint.
    Markers(MarkerJoints),
}

/// A motion read by [`load`], ready for the features: a skeleton's motion
/// with its standard joints resolved (their trajectories computed on first
/// use, once), or C3D markers mapped to the standard joints.
#[derive(Debug, Clone)]
pub struct Loaded {
    /// The file's format (given in [`LoadOptions::format`], else detected).
    pub format: MocapFormat,
    /// Problems the readers survived (the skeleton's first).
    pub warnings: Vec<super::Warning>,
    body: Body,
}

impl Loaded {
    /// The standard joints' trajectories: for a skeleton's motion, forward
    /// kinematics (on the first call) with the `f64` positions kept for the
    /// features ([`StandardTrajectories::exact`]).
    pub fn standard(&self) -> &StandardTrajectories {
        match &self.body {
            Body::Skeletal {
                motion,
                joints,
                standard,
                ..
            } => standard.get_or_init(|| standard_of(motion, joints)),
            Body::Markers(j) => &j.trajectories,
        }
    }

    /// [`Loaded::standard`], by value.
    pub fn into_standard(self) -> StandardTrajectories {
        match self.body {
            Body::Skeletal {
                motion,
                joints,
                standard,
                ..
            } => standard
                .into_inner()
                .unwrap_or_else(|| standard_of(&motion, &joints)),
            Body::Markers(j) => j.trajectories,
        }
    }

    /// The skeleton's motion (AMC, BVH); `None` for C3D.
    pub fn motion(&self) -> Option<&Motion> {
        match &self.body {
            Body::Skeletal { motion, .. } => Some(motion),
            Body::Markers(_) => None,
        }
    }

    /// [`Loaded::motion`], by value.
    pub fn into_motion(self) -> Option<Motion> {
        match self.body {
            Body::Skeletal { motion, .. } => Some(motion),
            Body::Markers(_) => None,
        }
    }

    /// The name of the joint map that gave a skeleton's standard joints
    /// ([`resolve_standard`]); `None` for C3D.
    pub fn joint_map(&self) -> Option<&str> {
        match &self.body {
            Body::Skeletal { joint_map, .. } => Some(joint_map),
            Body::Markers(_) => None,
        }
    }

    /// The marker map's joints (C3D); `None` for a skeleton's motion.
    pub fn markers(&self) -> Option<&MarkerJoints> {
        match &self.body {
            Body::Skeletal { .. } => None,
            Body::Markers(j) => Some(j),
        }
    }

    /// Frame rate (after the override).
    pub fn fps(&self) -> f64 {
        match &self.body {
            Body::Skeletal { motion, .. } => motion.fps(),
            Body::Markers(j) => j.trajectories.fps(),
        }
    }

    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        match &self.body {
            Body::Skeletal { motion, .. } => motion.n_frames(),
            Body::Markers(j) => j.trajectories.n_frames(),
        }
    }
}

/// Reads a motion: the one entry every caller uses (uploads, stored
/// motions, query clips, the command line).
///
/// The format is `opts.format`, else detected once from the name and
/// bytes. AMC takes its ASF from `skeleton`; BVH carries its skeleton,
/// scaled by `opts.metres_per_unit`, else the joint map's unit, else a
/// guess; C3D goes through the marker map ([`load_c3d`] with `opts.c3d`).
/// The frame-rate override `opts.fps` is checked against `opts.limits`
/// and applied before anything depends on the rate. The standard joints
/// are resolved once, here (a skeleton without them fails): for BVH with
/// `opts.joint_map`, else the built-in maps; for ASF with the built-in bone
/// map. Their trajectories ([`Loaded::standard`]) come from forward
/// kinematics with the `f64` positions kept, so the features never see
/// positions rounded to `f32` and widened again.
pub fn load(
    motion: Source<'_>,
    skeleton: SkeletonSource<'_>,
    opts: &LoadOptions,
) -> Result<Loaded, Error> {
    let format = match opts.format {
        Some(f) => f,
        None => detect_motion(motion)?,
    };
    if format == MocapFormat::C3d {
        let (joints, _, warnings) = read_c3d(motion, opts, &opts.c3d, false)?;
        return Ok(Loaded {
            format,
            body: Body::Markers(joints),
            warnings,
        });
    }
    let parsed = parse_skeletal(motion, format, skeleton, opts)?;
    let map = match format {
        MocapFormat::Bvh => opts.joint_map.as_ref(),
        _ => None,
    };
    let (joints, joint_map) = resolve_standard(parsed.value.skeleton(), map)?;
    Ok(Loaded {
        format,
        body: Body::Skeletal {
            motion: parsed.value,
            joints,
            joint_map,
            standard: std::sync::OnceLock::new(),
        },
        warnings: parsed.warnings,
    })
}

fn detect_motion(motion: Source<'_>) -> Result<MocapFormat, Error> {
    MocapFormat::detect(motion.name, motion.bytes).ok_or_else(|| Error::Format {
        file: motion.name.to_string(),
        message: "not a motion file relmo can read (expected .amc with its .asf, or .bvh)".into(),
    })
}

/// Parses a motion file. AMC needs `skeleton` (its ASF); BVH carries its own.
/// Everything is checked against `opts.limits`, the `opts.fps` override too.
/// The parse step of [`load`], without the standard joints.
pub fn load_motion(
    motion: Source<'_>,
    skeleton: Option<Source<'_>>,
    opts: &LoadOptions,
) -> Result<Parsed<Motion>, Error> {
    load_motion_with(motion, skeleton.into(), opts)
}

/// [`load_motion`] with any [`SkeletonSource`] (a parsed skeleton too).
pub fn load_motion_with(
    motion: Source<'_>,
    skeleton: SkeletonSource<'_>,
    opts: &LoadOptions,
) -> Result<Parsed<Motion>, Error> {
    let format = match opts.format {
        Some(f) => f,
        None => detect_motion(motion)?,
    };
    parse_skeletal(motion, format, skeleton, opts)
}

fn parse_skeletal(
    motion: Source<'_>,
    format: MocapFormat,
    skeleton: SkeletonSource<'_>,
    opts: &LoadOptions,
) -> Result<Parsed<Motion>, Error> {
    let mut parsed = match format {
        MocapFormat::Asf => return Err(Error::Format {
            file: motion.name.to_string(),
            message:
                "an ASF file holds a skeleton only; give it as the AMC motion's skeleton (upload: the `skeleton` part; command line: --skeleton FILE.asf)"
                    .into(),
        }),
        MocapFormat::Amc => {
            let (skel, warnings) = match skeleton {
                SkeletonSource::None => {
                    return Err(Error::MissingSkeleton {
                        file: motion.name.to_string(),
                    })
                }
                SkeletonSource::File(src) => {
                    let s = load_skeleton(src, &opts.limits)?;
                    (s.value, s.warnings)
                }
                SkeletonSource::Parsed(s) => (s.clone(), Vec::new()),
            };
            load_amc(motion, skel, warnings, &opts.limits)?
        }
        MocapFormat::C3d => return Err(Error::Format {
            file: motion.name.to_string(),
            message:
                "a C3D file holds markers, not a skeleton's motion; it is read with a marker map"
                    .into(),
        }),
        MocapFormat::Bvh => {
            let unit = opts
                .metres_per_unit
                .or_else(|| opts.joint_map.as_ref().and_then(|m| m.metres_per_unit));
            bvh::parse_bvh_with(motion.bytes, motion.name, unit, &opts.limits)?
        }
    };
    if let Some(fps) = opts.fps {
        check_fps_override(motion.name, fps, &opts.limits)?;
        parsed.value.set_fps(fps);
    }
    Ok(parsed)
}

/// How C3D markers become standard joints ([`load_c3d`]).
#[derive(Debug, Clone)]
pub struct C3dOptions {
    /// The marker map; `None` = the built-in map that fits the labels
    /// ([`MarkerMap::guess`]).
    pub marker_map: Option<MarkerMap>,
    /// Longest gap (seconds) filled by linear interpolation per marker
    /// before mapping ([`c3d::MarkerMotion::fill_gaps`]).
    pub max_gap_s: f64,
}

impl Default for C3dOptions {
    /// The guessed map; gaps up to 0.1 s filled.
    fn default() -> C3dOptions {
        C3dOptions {
            marker_map: None,
            max_gap_s: 0.1,
        }
    }
}

/// Reads a C3D file into the standard joints: the reader (checking
/// `opts.limits`), `opts.fps` as a frame-rate override, gaps of at most
/// `c3d.max_gap_s` filled, the marker map (given or guessed) applied with
/// the file's POINT:UNITS (or `opts.metres_per_unit`).
pub fn load_c3d(
    src: Source<'_>,
    opts: &LoadOptions,
    c3d_opts: &C3dOptions,
) -> Result<Parsed<MarkerJoints>, Error> {
    let (joints, _, warnings) = read_c3d(src, opts, c3d_opts, false)?;
    Ok(Parsed {
        value: joints,
        warnings,
    })
}

/// A C3D file read by [`load_c3d_markers`]: the standard joints and the
/// markers themselves.
#[derive(Debug, Clone)]
pub struct C3dRead {
    /// The standard joints ([`load_c3d`]).
    pub joints: MarkerJoints,
    /// Every marker under its label, in metres with y up (the map's
    /// vertical axis), after gap filling; a sample still missing holds the
    /// nearest present one before it, else after (zero for a marker never
    /// present).
    pub markers: Trajectories,
    /// `present[t * n_markers + k]`: marker `k` was present (or filled) at
    /// frame `t`.
    pub present: Vec<bool>,
}

/// [`load_c3d`] that also gives the markers, in the joints' units and axes.
pub fn load_c3d_markers(
    src: Source<'_>,
    opts: &LoadOptions,
    c3d_opts: &C3dOptions,
) -> Result<Parsed<C3dRead>, Error> {
    let (joints, markers, warnings) = read_c3d(src, opts, c3d_opts, true)?;
    let (markers, present) = markers.expect("asked for");
    Ok(Parsed {
        value: C3dRead {
            joints,
            markers,
            present,
        },
        warnings,
    })
}

type C3dParts = (
    MarkerJoints,
    Option<(Trajectories, Vec<bool>)>,
    Vec<super::Warning>,
);

fn read_c3d(
    src: Source<'_>,
    opts: &LoadOptions,
    c3d_opts: &C3dOptions,
    with_markers: bool,
) -> Result<C3dParts, Error> {
    let p = c3d::parse_c3d_with(src.bytes, src.name, &opts.limits)?;
    let mut m = p.value;
    if let Some(fps) = opts.fps {
        check_fps_override(src.name, fps, &opts.limits)?;
        m.set_fps(fps);
    }
    let g = c3d_opts.max_gap_s;
    if !(g.is_finite() && g >= 0.0) {
        return Err(Error::Format {
            file: src.name.to_string(),
            message: format!("the longest gap to fill, {g} s, is not a number of seconds ≥ 0"),
        });
    }
    let metres_per_unit = opts
        .metres_per_unit
        .or_else(|| m.metres_per_unit())
        .ok_or_else(|| Error::Format {
            file: src.name.to_string(),
            message: format!(
                "POINT:UNITS \"{}\" is not a length unit relmo knows; give the unit (--unit)",
                m.units()
            ),
        })?;
    let map = match &c3d_opts.marker_map {
        Some(map) => map.clone(),
        None => MarkerMap::guess(&m, src.name)?,
    };
    // Within the frame-rate limits, so the product is a small number.
    let filled = m.fill_gaps((g * m.fps() + 1e-9).floor() as usize);
    let mut joints = map.apply(&m, metres_per_unit, src.name)?;
    joints.filled = filled;
    let markers = with_markers.then(|| map.marker_trajectories(&m, metres_per_unit));
    Ok((joints, markers, p.warnings))
}

/// Checks a frame-rate override (the `fps` field, `--fps`) against
/// `limits` before [`Motion::set_fps`]: a [`crate::mocap::ErrorKind::Limit`]
/// naming `limits.min_fps` or `limits.max_fps` (or NaN).
pub fn check_fps_override(file: &str, fps: f64, limits: &Limits) -> Result<(), Error> {
    limits.check_fps(file, 0, "the fps override", fps)?;
    Ok(())
}

/// Parses an AMC motion for an already parsed skeleton (`warnings` are the
/// skeleton's, carried along), checking `limits` (the file's rate, frames,
/// values). An fps override is the caller's: check it with
/// [`check_fps_override`] before [`Motion::set_fps`].
pub fn load_amc(
    motion: Source<'_>,
    skeleton: Arc<Skeleton>,
    mut warnings: Vec<super::Warning>,
    limits: &Limits,
) -> Result<Parsed<Motion>, Error> {
    let p = amc::parse_amc_with(motion.bytes, motion.name, skeleton, limits)?;
    warnings.extend(p.warnings);
    Ok(Parsed {
        value: p.value,
        warnings,
    })
}

/// The standard joints' trajectories of a motion (forward kinematics, then
/// the joint map). Missing joints give an error that names them.
pub fn standard_trajectories(
    motion: &Motion,
    map: Option<&JointMap>,
) -> Result<StandardTrajectories, Error> {
    let (idx, _) = resolve_standard(motion.skeleton(), map)?;
    Ok(standard_of(motion, &idx))
}

/// The standard joints `idx` (from [`resolve_standard`]) of `motion`, with
/// their `f64` positions kept for the features.
fn standard_of(motion: &Motion, idx: &[usize]) -> StandardTrajectories {
    let exact = super::kinematics::forward_points(motion, idx);
    StandardTrajectories::from_exact(motion.fps(), motion.n_frames(), exact)
}

/// The standard joints followed by every point of the skeleton under its own
/// name (`relmo positions --all`). A point whose name is exactly the standard name it
/// already stands for is not repeated (ASF `ltoes`, `lwrist`, …, and the
/// root); other names that equal a standard name (or `lclavicle` /
/// `rclavicle`, which algorithms.md §1.1 lists as aliases of `neck`) get a
/// suffix: `_bone` for ASF (`head_bone`), `_joint` for BVH. BVH End Sites
/// come after the joints.
pub fn all_trajectories(motion: &Motion, map: Option<&JointMap>) -> Result<Trajectories, Error> {
    let (idx, _) = resolve_standard(motion.skeleton(), map)?;
    let all = motion.trajectories();
    let skel = motion.skeleton();
    let mut sel: Vec<usize> = idx.to_vec();
    let mut names = standard_names();
    let suffix = match skel.format {
        SkeletonFormat::Asf => "_bone",
        SkeletonFormat::Bvh => "_joint",
    };
    let mut extra: Vec<usize> = (0..skel.n_joints()).collect();
    extra.sort_by_key(|&i| skel.joints[i].end_site);
    for i in extra {
        let n = &skel.joints[i].name;
        let std = StandardJoint::ALL.iter().find(|j| j.name() == n.as_str());
        if let Some(j) = std {
            if idx[j.index()] == i {
                continue;
            }
        }
        let alias = n == "lclavicle" || n == "rclavicle";
        let n = if std.is_some() || alias {
            format!("{n}{suffix}")
        } else {
            n.clone()
        };
        sel.push(i);
        names.push(n);
    }
    Ok(all.select(&sel, names))
}
