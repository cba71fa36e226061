//! relmo: relational motion retrieval for 3D motion capture.
#![warn(missing_docs)]
// Every unsafe operation sits in an `unsafe` block of its own with a
// `SAFETY:` comment saying why it is sound, also inside an `unsafe fn`.
#![deny(unsafe_op_in_unsafe_fn)]
#![deny(clippy::undocumented_unsafe_blocks)]

pub mod cancel;
pub mod cli;
pub mod client;
pub mod config;
pub mod corpus;
pub mod engine;
pub mod features;
pub mod http;
pub mod index;
pub mod mocap;
pub mod render;
pub mod segment;
pub mod simd;
pub mod store;
pub mod templates;
