//! Counters for `GET /metrics` (Prometheus text format 0.0.4).

use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;

/// Process-wide counters.
#[derive(Debug, Default)]
pub struct Metrics {
    http_requests: [AtomicU64; 5],
    motions_ingested: AtomicU64,
    frames_ingested: AtomicU64,
    ingest_failures: AtomicU64,
    queries: AtomicU64,
    query_micros: AtomicU64,
    rejected: AtomicU64,
    cpu: Arc<CpuCounters>,
}

/// Counters of the CPU pool's tasks, shared with the closures themselves
/// (they may outlive the request that started them).
#[derive(Debug, Default)]
pub struct CpuCounters {
    running: AtomicU64,
    panics: AtomicU64,
    cancelled: AtomicU64,
}

impl CpuCounters {
    /// Counts a task as running until the guard is dropped (also when the
    /// task panics).
    pub fn enter(self: &Arc<Self>) -> RunningTask {
        self.running.fetch_add(1, Ordering::SeqCst);
        RunningTask(self.clone())
    }

    /// Counts a task that panicked.
    pub fn panicked(&self) {
        self.panics.fetch_add(1, Ordering::Relaxed);
    }

    /// Counts a task stopped by cancellation (client gone, deadline).
    pub fn cancelled(&self) {
        self.cancelled.fetch_add(1, Ordering::Relaxed);
    }
}

/// A running CPU task ([`CpuCounters::enter`]).
#[derive(Debug)]
pub struct RunningTask(Arc<CpuCounters>);

impl Drop for RunningTask {
    fn drop(&mut self) {
        self.0.running.fetch_sub(1, Ordering::SeqCst);
    }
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

    /// Counts a request turned away with 503 (queue or in-flight budget full).
    pub fn rejected(&self) {
        self.rejected.fetch_add(1, Ordering::Relaxed);
    }

    /// The CPU task counters (for the closures run on the pool).
    pub fn cpu(&self) -> &Arc<CpuCounters> {
        &self.cpu
    }

    /// CPU tasks running on the pool now.
    pub fn cpu_tasks_running(&self) -> u64 {
        self.cpu.running.load(Ordering::SeqCst)
    }

    /// CPU tasks that panicked since start.
    pub fn cpu_task_panics(&self) -> u64 {
        self.cpu.panics.load(Ordering::Relaxed)
    }

    /// CPU tasks stopped by cancellation since start.
    pub fn cpu_tasks_cancelled(&self) -> u64 {
        self.cpu.cancelled.load(Ordering::Relaxed)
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
                "relmo_rejected_total",
                "Requests turned away with 503 because a queue or budget was full.",
                "counter",
                g(&self.rejected),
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
                "relmo_cpu_tasks_running",
                "Tasks running on the CPU pool.",
                "gauge",
                self.cpu_tasks_running(),
            ),
            (
                "relmo_cpu_task_panics_total",
                "CPU tasks that panicked (answered 500; the server went on).",
                "counter",
                self.cpu_task_panics(),
            ),
            (
                "relmo_cpu_tasks_cancelled_total",
                "CPU tasks stopped because their client went away or their deadline passed.",
                "counter",
                self.cpu_tasks_cancelled(),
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
