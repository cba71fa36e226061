//! Sizes and rates a mocap file may declare or hold, checked by the readers
//! before anything is allocated (issue 15).
//!
//! The defaults equal the `[limits]` section of `config/default.toml`; the
//! engine converts its `config::LimitsConfig` into a [`Limits`] (the mocap
//! core does not know the configuration). Every check failure is an
//! [`ErrorKind::Limit`] naming the limit's config key (`limits.max_fps`, …),
//! so the HTTP layer can answer `limit_exceeded` with `details.limit`.

use super::error::{Ctx, ErrorKind, ParseError};

/// Config key of [`Limits::min_fps`].
pub const MIN_FPS_KEY: &str = "limits.min_fps";
/// Config key of [`Limits::max_fps`].
pub const MAX_FPS_KEY: &str = "limits.max_fps";
/// Config key of [`Limits::max_frames`].
pub const MAX_FRAMES_KEY: &str = "limits.max_frames";
/// Config key of [`Limits::max_values`].
pub const MAX_VALUES_KEY: &str = "limits.max_values";
/// Config key of [`Limits::max_joints`].
pub const MAX_JOINTS_KEY: &str = "limits.max_joints";
/// Config key of [`Limits::max_depth`].
pub const MAX_DEPTH_KEY: &str = "limits.max_depth";
/// Config key of [`Limits::max_c3d_points`].
pub const MAX_C3D_POINTS_KEY: &str = "limits.max_c3d_points";
/// Config key of [`Limits::max_c3d_parameter_bytes`].
pub const MAX_C3D_PARAMETER_BYTES_KEY: &str = "limits.max_c3d_parameter_bytes";

/// Relative slack of the frame-rate bounds, so that a file written at
/// exactly the bound (`Frame Time: 0.0005` = 2000 Hz, which 1/dt gives as
/// 1999.9999999999998 or 2000.0000000000002) is accepted.
const FPS_SLACK: f64 = 1e-9;

/// The limits the readers check.
#[derive(Debug, Clone, PartialEq)]
pub struct Limits {
    /// Lowest frame rate (Hz) of a file or an fps override.
    pub min_fps: f64,
    /// Highest frame rate (Hz) of a file or an fps override.
    pub max_fps: f64,
    /// Most frames one motion file may declare or hold.
    pub max_frames: usize,
    /// Most numbers one motion may hold: frames × channels, and also
    /// frames × 3 × joints (the positions forward kinematics computes).
    pub max_values: usize,
    /// Most joints (ASF bones with the root, BVH joints with End Sites).
    pub max_joints: usize,
    /// Longest chain of joints from the root, the root included (a root
    /// alone has depth 1).
    pub max_depth: usize,
    /// Most 3D points (markers) a C3D file may declare.
    pub max_c3d_points: usize,
    /// Largest C3D parameter section (header block to data start), bytes.
    pub max_c3d_parameter_bytes: usize,
}

impl Default for Limits {
    /// The `[limits]` defaults of `config/default.toml`.
    fn default() -> Limits {
        Limits {
            min_fps: 1.0,
            max_fps: 2000.0,
            max_frames: 1_000_000,
            max_values: 120_000_000,
            max_joints: 1000,
            max_depth: 200,
            max_c3d_points: 10_000,
            max_c3d_parameter_bytes: 4 << 20,
        }
    }
}

impl Limits {
    /// No limits at all (for tools that read trusted files).
    pub fn unlimited() -> Limits {
        Limits {
            min_fps: f64::MIN_POSITIVE,
            max_fps: f64::MAX,
            max_frames: usize::MAX,
            max_values: usize::MAX,
            max_joints: usize::MAX,
            max_depth: usize::MAX,
            max_c3d_points: usize::MAX,
            max_c3d_parameter_bytes: usize::MAX,
        }
    }

    /// Checks a frame rate (`what` describes where it comes from, e.g.
    /// `"frame rate"` or `"frame time 0.001 s is"`): finite and within
    /// [`Limits::min_fps`] ..= [`Limits::max_fps`]. The error names `file`
    /// and `line` (0 when the rate is not from a line, e.g. an override).
    pub fn check_fps(
        &self,
        file: &str,
        line: usize,
        what: &str,
        fps: f64,
    ) -> Result<(), ParseError> {
        let ctx = Ctx { file };
        if fps.is_nan() {
            return Err(ctx.expected(line, "a frame rate", format!("{what} NaN")));
        }
        if fps > self.max_fps * (1.0 + FPS_SLACK) {
            return Err(limit_error(
                &ctx,
                line,
                MAX_FPS_KEY,
                format!(
                    "{what} {} Hz, above {MAX_FPS_KEY} = {}",
                    fmt_number(fps),
                    fmt_number(self.max_fps)
                ),
            ));
        }
        if fps < self.min_fps * (1.0 - FPS_SLACK) {
            return Err(limit_error(
                &ctx,
                line,
                MIN_FPS_KEY,
                format!(
                    "{what} {} Hz, below {MIN_FPS_KEY} = {}",
                    fmt_number(fps),
                    fmt_number(self.min_fps)
                ),
            ));
        }
        Ok(())
    }

    /// The most frames a motion with `n_channels` channels per frame and
    /// `n_joints` joints may hold, and the key of the limit that decides it.
    pub fn frame_cap(&self, n_channels: usize, n_joints: usize) -> (usize, &'static str) {
        let mut cap = (self.max_frames, MAX_FRAMES_KEY);
        let per_frame = n_channels.max(n_joints.saturating_mul(3));
        if per_frame > 0 && self.max_values / per_frame < cap.0 {
            cap = (self.max_values / per_frame, MAX_VALUES_KEY);
        }
        cap
    }

    /// The error for a motion of more than `cap` frames (from
    /// [`Limits::frame_cap`]); `found` describes what was seen.
    pub(crate) fn frames_error(
        &self,
        ctx: &Ctx<'_>,
        line: usize,
        key: &'static str,
        found: &str,
        n_channels: usize,
        n_joints: usize,
    ) -> ParseError {
        let message = if key == MAX_FRAMES_KEY {
            format!("{found}, more than {MAX_FRAMES_KEY} = {}", self.max_frames)
        } else {
            format!(
                "{found} of {n_channels} channels and {n_joints} joints, more than \
                 {MAX_VALUES_KEY} = {} values (frames × channels, frames × 3 × joints)",
                self.max_values
            )
        };
        limit_error(ctx, line, key, message)
    }

    /// Checks a joint count.
    pub(crate) fn check_joints(
        &self,
        ctx: &Ctx<'_>,
        line: usize,
        n: usize,
    ) -> Result<(), ParseError> {
        if n > self.max_joints {
            return Err(limit_error(
                ctx,
                line,
                MAX_JOINTS_KEY,
                format!(
                    "the skeleton has more than {} joints, above {MAX_JOINTS_KEY} = {}",
                    n - 1,
                    self.max_joints
                ),
            ));
        }
        Ok(())
    }

    /// Checks the depth of a joint (`name`, at `depth` joints from the root,
    /// the root included).
    pub(crate) fn check_depth(
        &self,
        ctx: &Ctx<'_>,
        line: usize,
        name: &str,
        depth: usize,
    ) -> Result<(), ParseError> {
        if depth > self.max_depth {
            return Err(limit_error(
                ctx,
                line,
                MAX_DEPTH_KEY,
                format!(
                    "joint \"{name}\" is {depth} joints deep, above {MAX_DEPTH_KEY} = {}",
                    self.max_depth
                ),
            ));
        }
        Ok(())
    }
}

/// A number for a message, to 10 significant digits: plain decimals for
/// ordinary magnitudes, scientific notation for huge or tiny ones (1/1e-300
/// is shown as `1e300`, not `9.999999999999999e299` or 300 digits).
pub(crate) fn fmt_number(v: f64) -> String {
    let r: f64 = format!("{v:.9e}").parse().unwrap_or(v);
    let a = r.abs();
    if a != 0.0 && a.is_finite() && !(1e-4..1e9).contains(&a) {
        format!("{r:e}")
    } else {
        format!("{r}")
    }
}

/// A [`ErrorKind::Limit`] parse error.
pub(crate) fn limit_error(
    ctx: &Ctx<'_>,
    line: usize,
    limit: &'static str,
    message: String,
) -> ParseError {
    ctx.err(line, ErrorKind::Limit { limit, message })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_equal_the_config_file() {
        let text = include_str!("../../config/default.toml");
        let doc: toml::Table = toml::from_str(text).unwrap();
        let l = doc["limits"].as_table().unwrap();
        let d = Limits::default();
        assert_eq!(l["min_fps"].as_float(), Some(d.min_fps));
        assert_eq!(l["max_fps"].as_float(), Some(d.max_fps));
        assert_eq!(l["max_frames"].as_integer(), Some(d.max_frames as i64));
        assert_eq!(l["max_values"].as_integer(), Some(d.max_values as i64));
        assert_eq!(l["max_joints"].as_integer(), Some(d.max_joints as i64));
        assert_eq!(l["max_depth"].as_integer(), Some(d.max_depth as i64));
        assert_eq!(
            l["max_c3d_points"].as_integer(),
            Some(d.max_c3d_points as i64)
        );
        assert_eq!(
            l["max_c3d_parameter_bytes"].as_integer(),
            Some(d.max_c3d_parameter_bytes as i64)
        );
        for key in [
            MIN_FPS_KEY,
            MAX_FPS_KEY,
            MAX_FRAMES_KEY,
            MAX_VALUES_KEY,
            MAX_JOINTS_KEY,
            MAX_DEPTH_KEY,
            MAX_C3D_POINTS_KEY,
            MAX_C3D_PARAMETER_BYTES_KEY,
        ] {
            let k = key.strip_prefix("limits.").unwrap();
            assert!(l.contains_key(k), "{key}");
        }
    }

    #[test]
    fn fps_bounds_accept_the_bound_itself_and_name_the_key() {
        let l = Limits::default();
        assert!(l.check_fps("f", 1, "rate", 1.0 / 0.0005).is_ok());
        assert!(l.check_fps("f", 1, "rate", 1.0).is_ok());
        let e = l
            .check_fps("f.bvh", 12, "frame time 1e-300 s is", 1e300)
            .unwrap_err();
        assert_eq!(
            e.to_string(),
            "f.bvh:12: frame time 1e-300 s is 1e300 Hz, above limits.max_fps = 2000"
        );
        assert_eq!(e.kind.limit_key(), Some(MAX_FPS_KEY));
        let e = l.check_fps("f", 3, "rate", 0.5).unwrap_err();
        assert_eq!(e.kind.limit_key(), Some(MIN_FPS_KEY));
        assert!(l.check_fps("f", 3, "rate", f64::NAN).is_err());
        assert!(l.check_fps("f", 3, "rate", f64::INFINITY).is_err());
    }

    #[test]
    fn numbers_in_messages_are_short() {
        assert_eq!(fmt_number(1.0 / 1e-300), "1e300");
        assert_eq!(fmt_number(1.0 / 0.005), "200");
        assert_eq!(fmt_number(2000.1), "2000.1");
        assert_eq!(fmt_number(5e8), "500000000");
        assert_eq!(fmt_number(1e-7), "1e-7");
        assert_eq!(fmt_number(f64::INFINITY), "inf");
        assert_eq!(fmt_number(-3.0), "-3");
    }

    #[test]
    fn frame_cap_takes_the_tighter_limit() {
        let l = Limits::default();
        assert_eq!(l.frame_cap(62, 31), (1_000_000, MAX_FRAMES_KEY));
        assert_eq!(l.frame_cap(600, 10), (200_000, MAX_VALUES_KEY));
        assert_eq!(l.frame_cap(6, 1000), (40_000, MAX_VALUES_KEY));
        assert_eq!(l.frame_cap(0, 0), (1_000_000, MAX_FRAMES_KEY));
    }
}
