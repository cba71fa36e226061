//! Motion capture data: skeletons, motions, file formats and forward kinematics.
//!
//! Pure and synchronous: parsers take bytes and a display name for error
//! messages; only [`io`] touches the file system.

mod standard;
mod trajectories;

pub use standard::{standard_names, StandardJoint, StandardTrajectories};
pub use trajectories::Trajectories;
