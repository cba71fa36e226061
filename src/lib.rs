//! relmo: relational motion retrieval for 3D motion capture.
#![warn(missing_docs)]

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
