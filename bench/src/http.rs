//! `relmo-bench http`: queries/s and latency over HTTP on loopback with 1, 8
//! and 64 concurrent keep-alive clients, next to `/healthz` in the same run.
//!
//! The server runs in this process on 127.0.0.1:0 with a temporary store
//! holding the corpus' HDM05 and BVH motions; the clients are plain
//! HTTP/1.1 connections on their own tokio tasks, bounded in count and time.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::Context;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use relmo::config::Config;
use relmo::engine::{Engine, NamedFile, Upload};

/// Options of `relmo-bench http`.
#[derive(Debug, clap::Args)]
pub struct BenchHttpArgs {
    /// Corpus folder with a `labels.csv`, e.g. ../shared/data.
    #[arg(long, default_value = "../shared/data", env = "RELMO_DATA_DIR")]
    pub data: PathBuf,
    /// Seconds per measurement (per endpoint and client count).
    #[arg(long, default_value_t = 3.0)]
    pub seconds: f64,
}

/// One keep-alive HTTP/1.1 request; returns the status.
async fn request(s: &mut TcpStream, req: &[u8], buf: &mut Vec<u8>) -> anyhow::Result<u16> {
    s.write_all(req).await?;
    buf.clear();
    let mut tmp = [0u8; 16384];
    let (head_end, len) = loop {
        let n = s.read(&mut tmp).await?;
        anyhow::ensure!(n > 0, "connection closed");
        buf.extend_from_slice(&tmp[..n]);
        if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&buf[..i]).to_ascii_lowercase();
            let len = head
                .lines()
                .find_map(|l| {
                    l.strip_prefix("content-length:")
                        .map(|v| v.trim().parse::<usize>().unwrap_or(0))
                })
                .context("response without content-length")?;
            break (i + 4, len);
        }
    };
    while buf.len() < head_end + len {
        let n = s.read(&mut tmp).await?;
        anyhow::ensure!(n > 0, "connection closed");
        buf.extend_from_slice(&tmp[..n]);
    }
    let status = std::str::from_utf8(&buf[9..12])
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(0);
    Ok(status)
}

pub(crate) struct Run {
    pub(crate) requests: usize,
    pub(crate) per_s: f64,
    pub(crate) p50_ms: f64,
    pub(crate) p99_ms: f64,
}

pub(crate) async fn measure(
    addr: std::net::SocketAddr,
    req: Vec<u8>,
    clients: usize,
    seconds: f64,
) -> anyhow::Result<Run> {
    let deadline = Instant::now() + Duration::from_secs_f64(seconds);
    let start = Instant::now();
    let mut handles = Vec::new();
    for _ in 0..clients {
        let req = req.clone();
        handles.push(tokio::spawn(async move {
            let mut s = TcpStream::connect(addr).await?;
            s.set_nodelay(true)?;
            let mut buf = Vec::new();
            let mut lat = Vec::new();
            while Instant::now() < deadline {
                let t = Instant::now();
                let status = request(&mut s, &req, &mut buf).await?;
                anyhow::ensure!(status == 200, "status {status}");
                lat.push(t.elapsed().as_secs_f64() * 1e3);
            }
            Ok::<_, anyhow::Error>(lat)
        }));
    }
    let mut all = Vec::new();
    for h in handles {
        all.extend(h.await??);
    }
    let elapsed = start.elapsed().as_secs_f64();
    all.sort_by(|a, b| a.total_cmp(b));
    let q = |p: f64| {
        all.get(((all.len() as f64 * p) as usize).min(all.len().saturating_sub(1)))
            .copied()
            .unwrap_or(0.0)
    };
    Ok(Run {
        requests: all.len(),
        per_s: all.len() as f64 / elapsed,
        p50_ms: q(0.5),
        p99_ms: q(0.99),
    })
}

/// Runs the benchmark.
pub fn run(a: &BenchHttpArgs) -> anyhow::Result<()> {
    let dir = std::env::temp_dir().join(format!("relmo-bench-http-{}", std::process::id()));
    let mut cfg = Config::defaults();
    cfg.store.data_dir = dir.clone();
    let rt = tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?;
    let result = rt.block_on(async {
        let engine = Engine::open(cfg)?;
        // The corpus: HDM05 clips per actor (with their ASF), and every BVH.
        let rows = crate::parse::corpus_files(&a.data)?;
        let mut by_skel: std::collections::BTreeMap<Option<PathBuf>, Vec<PathBuf>> = Default::default();
        for (m, s, _) in rows {
            by_skel.entry(s).or_default().push(m);
        }
        for (skel, motions) in by_skel {
            let up = Upload {
                motions: motions.iter().map(|m| Ok(NamedFile { name: m.display().to_string(), bytes: std::fs::read(m)? })).collect::<std::io::Result<_>>()?,
                skeleton: match &skel {
                    Some(s) => Some(NamedFile { name: s.display().to_string(), bytes: std::fs::read(s)? }),
                    None => None,
                },
                ..Default::default()
            };
            let task = engine.ingest(up).await?;
            loop {
                let t = engine.tasks().get(&task.id)?;
                if matches!(t.state, relmo::engine::TaskState::Succeeded | relmo::engine::TaskState::Failed) {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
        let motions = engine.store().motions()?;
        let example = motions.iter().find(|m| m.name.contains("kickLFront")).or(motions.first()).context("no motions")?.clone();
        let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await?;
        let addr = listener.local_addr()?;
        let app = relmo::http::app(engine.clone());
        tokio::spawn(async move { axum::serve(listener, app).await });
        let health = format!("GET /healthz HTTP/1.1\r\nHost: {addr}\r\n\r\n").into_bytes();
        let body = serde_json::json!({
            "example": {"motion_id": example.id, "from_s": 0.5, "to_s": 1.5},
            "features": [17, 18, 20, 21],
            "mode": "fuzzy",
            "limit": 10
        })
        .to_string();
        let query = format!("POST /v1/queries HTTP/1.1\r\nHost: {addr}\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n{body}", body.len()).into_bytes();
        outln!(
            "{} motions ({} frames) in the store; fuzzy query: 1 s of {} on F17, F18, F20, F21",
            motions.len(),
            motions.iter().map(|m| m.n_frames).sum::<usize>(),
            example.name
        );
        outln!("| clients | endpoint | requests | req/s | p50 ms | p99 ms |");
        outln!("|---|---|---|---|---|---|");
        let mut ratio_64 = 0.0;
        for clients in [1, 8, 64] {
            let h = measure(addr, health.clone(), clients, a.seconds).await?;
            let q = measure(addr, query.clone(), clients, a.seconds).await?;
            for (name, r) in [("/healthz", &h), ("fuzzy query", &q)] {
                outln!("| {clients} | {name} | {} | {:.0} | {:.3} | {:.3} |", r.requests, r.per_s, r.p50_ms, r.p99_ms);
            }
            if clients == 64 {
                ratio_64 = q.per_s / h.per_s;
            }
        }
        outln!("fuzzy query throughput at 64 clients: {:.0} % of /healthz", ratio_64 * 100.0);
        engine.shutdown()?;
        Ok::<_, anyhow::Error>(())
    });
    let _ = std::fs::remove_dir_all(&dir);
    result
}
