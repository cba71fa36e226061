//! Query-by-example answers as they are shown.

use serde::Serialize;
use utoipa::ToSchema;

use crate::engine::query as eq;

/// One hit of a query.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct QueryHit {
    /// The motion.
    pub motion_id: String,
    /// Its name.
    pub name: String,
    /// First frame at the motion's native rate.
    pub start_frame: u32,
    /// Last frame (inclusive) at the native rate.
    pub end_frame: u32,
    /// Start time in seconds.
    pub start_s: f64,
    /// End time in seconds (end of the last frame).
    pub end_s: f64,
    /// Score: higher is better (segment-length agreement, or 1 − DTW cost).
    pub score: f64,
}

/// The answer to a query.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct QueryResult {
    /// Hits, best first, at most `limit`.
    pub hits: Vec<QueryHit>,
    /// Hits before the limit.
    pub n_hits: usize,
    /// Server-side time in microseconds.
    pub took_us: u64,
}

impl From<eq::QueryResult> for QueryResult {
    fn from(r: eq::QueryResult) -> QueryResult {
        QueryResult {
            hits: r
                .hits
                .into_iter()
                .map(|h| QueryHit {
                    motion_id: h.motion_id,
                    name: h.name,
                    start_frame: h.start_frame,
                    end_frame: h.end_frame,
                    start_s: h.start_s,
                    end_s: h.end_s,
                    score: h.score,
                })
                .collect(),
            n_hits: r.n_hits,
            took_us: r.took_us,
        }
    }
}
