//! A motion: a skeleton, a frame rate and per-frame channel values.

use std::sync::Arc;

use super::skeleton::{AngleUnit, Skeleton};
use super::{kinematics, Trajectories};

/// A motion clip: per-frame channel values for a skeleton.
///
/// Values are kept as written in the file (angles in [`Motion::angle_unit`],
/// lengths in file units), frame after frame, each frame laid out as
/// [`Skeleton`] channels in joint order.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    skeleton: Arc<Skeleton>,
    fps: f64,
    angle_unit: AngleUnit,
    n_frames: usize,
    values: Vec<f64>,
}

impl Motion {
    /// Assembles a motion; `values.len()` must be a multiple of the skeleton's
    /// channel count (checked). The readers check `fps` and the size against
    /// their [`super::Limits`] before they call this.
    pub fn new(
        skeleton: Arc<Skeleton>,
        fps: f64,
        angle_unit: AngleUnit,
        values: Vec<f64>,
    ) -> Result<Motion, String> {
        let nc = skeleton.n_channels();
        if !(fps.is_finite() && fps > 0.0) {
            return Err(format!("frame rate {fps} is not a positive number"));
        }
        let n_frames = if nc == 0 {
            0
        } else {
            if values.len() % nc != 0 {
                return Err(format!(
                    "{} values do not make whole frames of {nc} channels",
                    values.len()
                ));
            }
            values.len() / nc
        };
        Ok(Motion {
            skeleton,
            fps,
            angle_unit,
            n_frames,
            values,
        })
    }

    /// The skeleton.
    pub fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The shared skeleton handle.
    pub fn skeleton_arc(&self) -> &Arc<Skeleton> {
        &self.skeleton
    }

    /// Frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Overrides the frame rate (AMC files carry none; the caller may know it).
    /// Ignores a rate that is not a positive number. It does not know the
    /// configured [`super::Limits`]: check an untrusted rate first with
    /// [`super::load::check_fps_override`] ([`super::load::load_motion`]
    /// does for `LoadOptions::fps`).
    pub fn set_fps(&mut self, fps: f64) {
        if fps.is_finite() && fps > 0.0 {
            self.fps = fps;
        }
    }

    /// Unit of the rotation values.
    pub fn angle_unit(&self) -> AngleUnit {
        self.angle_unit
    }

    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Duration in seconds.
    pub fn duration_s(&self) -> f64 {
        self.n_frames as f64 / self.fps
    }

    /// Channel values of frame `t`.
    #[inline]
    pub fn frame(&self, t: usize) -> &[f64] {
        let nc = self.skeleton.n_channels();
        &self.values[t * nc..(t + 1) * nc]
    }

    /// Mutable channel values of frame `t`.
    pub fn frame_mut(&mut self, t: usize) -> &mut [f64] {
        let nc = self.skeleton.n_channels();
        &mut self.values[t * nc..(t + 1) * nc]
    }

    /// All values, frame after frame.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Forward kinematics: every joint's world position over time, in metres.
    pub fn trajectories(&self) -> Trajectories {
        kinematics::forward(self)
    }
}
