//! Counters for `GET /metrics` (Prometheus text format 0.0.4).

use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};

/// Process-wide counters.
#[derive(Debug, Default)]
pub struct Metrics {
    http_requests: [AtomicU64; 5],
    motions_ingested: AtomicU64,
    frames_ingested: AtomicU64,
    ingest_failures: AtomicU64,
    queries: AtomicU64,
    query_micros: AtomicU64,
}

impl Metrics {
    /// Counts an HTTP response by status class (1xx … 5xx).
    pub fn http_response(&self, status: u16) {
        let class = ((status / 100).clamp(1, 5) - 1) as usize;
        self.http_requests[class].fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a stored motion of `frames` frames.
    pub fn ingested(&self, frames: usize) {
        self.motions_ingested.fetch_add(1, Ordering::Relaxed);
        self.frames_ingested
            .fetch_add(frames as u64, Ordering::Relaxed);
    }

    /// Counts an item that failed to be stored.
    pub fn ingest_failed(&self) {
        self.ingest_failures.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a query that took `micros`.
    pub fn query(&self, micros: u64) {
        self.queries.fetch_add(1, Ordering::Relaxed);
        self.query_micros.fetch_add(micros, Ordering::Relaxed);
    }

    /// The Prometheus text exposition; `motions` is the current catalogue size.
    pub fn render(&self, motions: usize) -> String {
        let mut s = String::new();
        let g = |a: &AtomicU64| a.load(Ordering::Relaxed);
        let _ = writeln!(
            s,
            "# HELP relmo_http_responses_total HTTP responses by status class."
        );
        let _ = writeln!(s, "# TYPE relmo_http_responses_total counter");
        for (i, c) in self.http_requests.iter().enumerate() {
            let _ = writeln!(
                s,
                "relmo_http_responses_total{{class=\"{}xx\"}} {}",
                i + 1,
                g(c)
            );
        }
        for (name, help, kind, v) in [
            (
                "relmo_motions",
                "Motions in the store.",
                "gauge",
                motions as u64,
            ),
            (
                "relmo_motions_ingested_total",
                "Motions stored since start.",
                "counter",
                g(&self.motions_ingested),
            ),
            (
                "relmo_frames_ingested_total",
                "Frames stored since start.",
                "counter",
                g(&self.frames_ingested),
            ),
            (
                "relmo_ingest_failures_total",
                "Upload items that failed to be stored.",
                "counter",
                g(&self.ingest_failures),
            ),
            (
                "relmo_queries_total",
                "Queries answered.",
                "counter",
                g(&self.queries),
            ),
            (
                "relmo_query_seconds_total",
                "Time spent answering queries.",
                "counter",
                0,
            ),
        ] {
            let _ = writeln!(s, "# HELP {name} {help}\n# TYPE {name} {kind}");
            if name == "relmo_query_seconds_total" {
                let _ = writeln!(s, "{name} {}", g(&self.query_micros) as f64 / 1e6);
            } else {
                let _ = writeln!(s, "{name} {v}");
            }
        }
        s
    }
}
