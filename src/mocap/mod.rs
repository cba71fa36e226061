//! Motion capture data: skeletons, motions, file formats and forward kinematics.
//!
//! Pure and synchronous: the parsers take bytes and a display name for error
//! messages ([`mod@load`], [`load()`]); only [`io`] touches the file system.
//!
//! - [`Skeleton`] / [`Joint`]: named joints, parents, rest offsets, axes,
//!   channels, rotation orders, units ([`asf`], [`bvh`]).
//! - [`Motion`]: a skeleton, a frame rate and per-frame channel values ([`amc`], [`bvh`]).
//! - [`c3d::MarkerMotion`]: labelled markers over time from C3D files ([`c3d`]).
//! - [`MarkerMap`] / [`MarkerJoints`]: the standard joints from markers
//!   (`config/markermaps/`), with a known bit per frame and joint.
//! - [`Limits`]: the sizes and rates the readers accept, checked before
//!   anything is allocated.
//! - [`Trajectories`]: world positions from [`kinematics::forward`], metres, Y up.
//! - [`StandardJoint`] / [`StandardTrajectories`] / [`JointMap`]: the 22
//!   points the features are defined on (algorithms.md §1.1).

pub mod amc;
pub mod asf;
pub mod bvh;
pub mod c3d;
mod error;
pub mod io;
mod jointmap;
pub mod kinematics;
pub mod limits;
pub mod load;
pub mod markermap;
mod motion;
mod skeleton;
mod standard;
mod text;
mod trajectories;
mod trig;

pub use error::{Error, ErrorKind, ParseError, Warning};
pub use jointmap::{resolve_standard, unit_factor, JointMap};
pub use limits::Limits;
pub use load::{load, C3dOptions, LoadOptions, Loaded, MocapFormat, SkeletonSource, Source};
pub use markermap::{MarkerJoints, MarkerMap};
pub use motion::Motion;
pub use skeleton::{AngleUnit, Axis, Channel, Joint, Skeleton, SkeletonFormat};
pub use standard::{standard_names, StandardJoint, StandardTrajectories};
pub use trajectories::Trajectories;

/// A parse result together with the problems the parser survived.
#[derive(Debug, Clone)]
pub struct Parsed<T> {
    /// What was read.
    pub value: T,
    /// Problems survived (e.g. a truncated last frame that was dropped).
    pub warnings: Vec<Warning>,
}
