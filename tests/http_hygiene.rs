//! HTTP hygiene (issue 15, deliverable 7, and the trajectories part of 1):
//! header-read and idle timeouts, the connection limit and the bounded drain
//! on a real socket (`http::serve_until` on 127.0.0.1:0); 413 from
//! `Content-Length`; 405 whatever the key; the key check; panics as 500
//! JSON; no file system path in any answer; trajectories in pages; a
//! trajectories read racing a delete.

mod common;

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::Value;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;
use tower::ServiceExt;

use relmo::config::Config;
use relmo::engine::Engine;
use relmo::http::AppOptions;

// ---------------------------------------------------------------- helpers

fn config(dir: &Path, edit: impl FnOnce(&mut Config)) -> Config {
    let mut cfg = Config::defaults();
    cfg.store.data_dir = dir.to_path_buf();
    cfg.ingest.threads = 2;
    edit(&mut cfg);
    cfg
}

/// An engine called in-process through `http::app_with`.
struct TestApp {
    engine: Arc<Engine>,
    opts: AppOptions,
    dir: tempfile::TempDir,
}

/// A response: status, body as JSON (a JSON string when it is not JSON), and
/// the raw body text.
struct Answer {
    status: StatusCode,
    json: Value,
    text: String,
}

impl TestApp {
    fn with(opts: AppOptions, edit: impl FnOnce(&mut Config)) -> TestApp {
        let dir = tempfile::tempdir().unwrap();
        let engine = Engine::open(config(dir.path(), edit)).unwrap();
        TestApp { engine, opts, dir }
    }

    fn new() -> TestApp {
        TestApp::with(AppOptions::default(), |_| {})
    }

    async fn send(&self, req: Request<Body>) -> Answer {
        let res = relmo::http::app_with(self.engine.clone(), self.opts)
            .oneshot(req)
            .await
            .unwrap();
        let status = res.status();
        let bytes = axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap();
        let text = String::from_utf8_lossy(&bytes).into_owned();
        let json = if bytes.is_empty() {
            Value::Null
        } else {
            serde_json::from_slice(&bytes).unwrap_or(Value::String(text.clone()))
        };
        Answer { status, json, text }
    }

    async fn get(&self, uri: &str) -> Answer {
        self.send(Request::get(uri).body(Body::empty()).unwrap())
            .await
    }

    async fn method(&self, method: &str, uri: &str, key: Option<&str>) -> Answer {
        let mut b = Request::builder().method(method).uri(uri);
        if let Some(k) = key {
            b = b.header("x-api-key", k);
        }
        self.send(b.body(Body::empty()).unwrap()).await
    }

    async fn post_json(&self, uri: &str, body: &str) -> Answer {
        self.send(
            Request::post(uri)
                .header("content-type", "application/json")
                .body(Body::from(body.to_string()))
                .unwrap(),
        )
        .await
    }

    async fn upload(&self, parts: &[(&str, Option<&str>, Vec<u8>)]) -> Answer {
        let (ct, body) = common::multipart(parts);
        self.send(
            Request::post("/v1/motions")
                .header("content-type", ct)
                .body(Body::from(body))
                .unwrap(),
        )
        .await
    }

    async fn wait_task(&self, id: &str) -> Value {
        let start = Instant::now();
        loop {
            let a = self.get(&format!("/v1/tasks/{id}")).await;
            assert_eq!(a.status, StatusCode::OK, "{}", a.text);
            let state = a.json["state"].as_str().unwrap_or("").to_string();
            if state == "succeeded" || state == "failed" {
                return a.json;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "task {id} did not finish: {}",
                a.text
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Uploads the stick fixture and returns its motion id.
    async fn stick(&self) -> String {
        let a = self.upload(&common::stick_upload()).await;
        assert_eq!(a.status, StatusCode::ACCEPTED, "{}", a.text);
        let t = self.wait_task(a.json["id"].as_str().unwrap()).await;
        assert_eq!(t["state"], "succeeded", "{t}");
        t["motion_ids"][0].as_str().unwrap().to_string()
    }
}

fn local_stick() -> relmo::mocap::Trajectories {
    let m = relmo::mocap::io::load_files(
        &common::fixture("stick.amc"),
        Some(&common::fixture("stick.asf")),
        &Default::default(),
    )
    .unwrap()
    .value;
    relmo::mocap::load::standard_trajectories(&m, None)
        .unwrap()
        .into_trajectories()
}

/// `http::serve_until` on 127.0.0.1:0, stopped by `stop`.
struct Server {
    addr: std::net::SocketAddr,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
    done: tokio::task::JoinHandle<std::io::Result<()>>,
    _dir: tempfile::TempDir,
}

async fn start(edit: impl FnOnce(&mut Config)) -> Server {
    let dir = tempfile::tempdir().unwrap();
    let engine = Engine::open(config(dir.path(), edit)).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let done = tokio::spawn(relmo::http::serve_until(engine, listener, async {
        let _ = rx.await;
    }));
    Server {
        addr,
        stop: Some(tx),
        done,
        _dir: dir,
    }
}

/// Timeouts in seconds: (header read, idle).
fn timeouts(header_read_s: u64, idle_s: u64) -> impl FnOnce(&mut Config) {
    move |c: &mut Config| {
        c.server.header_read_timeout_s = header_read_s;
        c.server.idle_timeout_s = idle_s;
    }
}

const GET_HEALTHZ: &[u8] = b"GET /healthz HTTP/1.1\r\nHost: relmo\r\n\r\n";

/// Reads one response (its head and a `Content-Length` body): status and body.
async fn read_response(s: &mut TcpStream) -> (u16, String) {
    let mut buf = Vec::new();
    let mut chunk = [0u8; 4096];
    let head_end = loop {
        if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
            break i + 4;
        }
        let n = s.read(&mut chunk).await.expect("reading a response");
        assert!(n > 0, "the connection closed before a response");
        buf.extend_from_slice(&chunk[..n]);
    };
    let head = String::from_utf8_lossy(&buf[..head_end]).into_owned();
    let status: u16 = head[9..12].parse().unwrap();
    let len: usize = head
        .lines()
        .find_map(|l| {
            let (k, v) = l.split_once(':')?;
            k.eq_ignore_ascii_case("content-length")
                .then(|| v.trim().parse().unwrap())
        })
        .expect("a content-length");
    while buf.len() < head_end + len {
        let n = s.read(&mut chunk).await.unwrap();
        assert!(n > 0, "the connection closed within a body");
        buf.extend_from_slice(&chunk[..n]);
    }
    (
        status,
        String::from_utf8_lossy(&buf[head_end..head_end + len]).into_owned(),
    )
}

/// How long until the server closes `s` (end of file or reset), reading and
/// dropping whatever it sends meanwhile; `None` when it is still open after
/// `bound`.
async fn closed_within(s: &mut TcpStream, bound: Duration) -> Option<Duration> {
    let start = Instant::now();
    let mut chunk = [0u8; 4096];
    loop {
        let left = bound.checked_sub(start.elapsed())?;
        match tokio::time::timeout(left, s.read(&mut chunk)).await {
            Err(_) => return None,
            Ok(Ok(0)) | Ok(Err(_)) => return Some(start.elapsed()),
            Ok(Ok(_)) => {}
        }
    }
}

// ------------------------------------------------- 1. timeouts, connections

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_connection_that_never_finishes_its_headers_is_closed_after_the_header_timeout() {
    let server = start(timeouts(1, 60)).await;

    // Half a head, then nothing.
    let mut half = TcpStream::connect(server.addr).await.unwrap();
    half.write_all(b"GET /healthz HTTP/1.1\r\nHost: relmo\r\n")
        .await
        .unwrap();
    // Nothing at all.
    let mut silent = TcpStream::connect(server.addr).await.unwrap();
    // A head trickled one byte every 200 ms (each byte would reset a plain
    // read timeout).
    let trickle = TcpStream::connect(server.addr).await.unwrap();
    let (mut trickle_r, mut trickle_w) = trickle.into_split();
    let writer = tokio::spawn(async move {
        for b in b"GET /healthz HTTP/1.1\r\nX-Slow: "
            .iter()
            .cycle()
            .take(100)
        {
            if trickle_w.write_all(&[*b]).await.is_err() {
                return;
            }
            tokio::time::sleep(Duration::from_millis(200)).await;
        }
    });

    let bound = Duration::from_secs(10);
    let t = closed_within(&mut half, bound).await;
    assert!(t.is_some(), "half a head: still open after {bound:?}");
    let t = closed_within(&mut silent, bound).await;
    assert!(
        t.is_some(),
        "a silent connection: still open after {bound:?}"
    );
    let start = Instant::now();
    let mut chunk = [0u8; 256];
    let closed = loop {
        match tokio::time::timeout(Duration::from_secs(1), trickle_r.read(&mut chunk)).await {
            Ok(Ok(0)) | Ok(Err(_)) => break true,
            Ok(Ok(_)) => {}
            Err(_) if start.elapsed() > bound => break false,
            Err(_) => {}
        }
    };
    writer.abort();
    assert!(
        closed,
        "a trickled head: still open after {bound:?} of one byte per 200 ms"
    );

    // The server still serves.
    let mut ok = TcpStream::connect(server.addr).await.unwrap();
    ok.write_all(GET_HEALTHZ).await.unwrap();
    assert_eq!(read_response(&mut ok).await.0, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_idle_keep_alive_connection_is_closed_after_the_idle_timeout() {
    let server = start(timeouts(60, 1)).await;
    let mut s = TcpStream::connect(server.addr).await.unwrap();
    s.write_all(GET_HEALTHZ).await.unwrap();
    assert_eq!(read_response(&mut s).await.0, 200);
    let bound = Duration::from_secs(10);
    assert!(
        closed_within(&mut s, bound).await.is_some(),
        "an idle keep-alive connection is still open after {bound:?} (idle_timeout_s = 1)"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn between_requests_the_idle_timeout_applies_not_the_header_timeout() {
    // hyper's own header timer also runs between keep-alive requests: it
    // would close this connection after 1 s.
    let server = start(timeouts(1, 60)).await;
    let mut s = TcpStream::connect(server.addr).await.unwrap();
    s.write_all(GET_HEALTHZ).await.unwrap();
    assert_eq!(read_response(&mut s).await.0, 200);
    tokio::time::sleep(Duration::from_millis(2500)).await;
    s.write_all(GET_HEALTHZ).await.unwrap();
    assert_eq!(read_response(&mut s).await.0, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn at_most_max_connections_are_served_at_once() {
    let server = start(|c| {
        timeouts(60, 60)(c);
        c.server.max_connections = 1;
    })
    .await;
    let mut first = TcpStream::connect(server.addr).await.unwrap();
    first.write_all(GET_HEALTHZ).await.unwrap();
    assert_eq!(read_response(&mut first).await.0, 200);

    // The second waits in the accept queue while the first stays open …
    let mut second = TcpStream::connect(server.addr).await.unwrap();
    second.write_all(GET_HEALTHZ).await.unwrap();
    let mut chunk = [0u8; 64];
    let early = tokio::time::timeout(Duration::from_millis(1500), second.read(&mut chunk)).await;
    assert!(
        early.is_err(),
        "a second connection was served with max_connections = 1: {early:?}"
    );
    // … and is served once it closes.
    drop(first);
    let (status, _) = tokio::time::timeout(Duration::from_secs(10), read_response(&mut second))
        .await
        .expect("the waiting connection is served after the first closes");
    assert_eq!(status, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn shutdown_finishes_open_requests_and_does_not_wait_for_idle_or_half_heads() {
    let mut server = start(timeouts(60, 60)).await;
    // Idle keep-alive.
    let mut idle = TcpStream::connect(server.addr).await.unwrap();
    idle.write_all(GET_HEALTHZ).await.unwrap();
    assert_eq!(read_response(&mut idle).await.0, 200);
    // Half a head (hyper's graceful shutdown alone waits for the rest).
    let mut half = TcpStream::connect(server.addr).await.unwrap();
    half.write_all(b"GET /healthz HTTP/1.1\r\n").await.unwrap();
    // A request in flight: its head is in, half of its body is not.
    let body = br#"{"progression": ["F15=1"]}"#;
    let mut busy = TcpStream::connect(server.addr).await.unwrap();
    busy.write_all(
        format!(
            "POST /v1/queries HTTP/1.1\r\nHost: relmo\r\nContent-Type: application/json\r\nContent-Length: {}\r\n\r\n",
            body.len()
        )
        .as_bytes(),
    )
    .await
    .unwrap();
    busy.write_all(&body[..10]).await.unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;

    server.stop.take().unwrap().send(()).unwrap();
    let bound = Duration::from_secs(10);
    assert!(closed_within(&mut idle, bound).await.is_some(), "idle");
    assert!(closed_within(&mut half, bound).await.is_some(), "half");
    // The request in flight is answered.
    busy.write_all(&body[10..]).await.unwrap();
    let (status, text) = tokio::time::timeout(bound, read_response(&mut busy))
        .await
        .expect("the request in flight is answered during the drain");
    assert_eq!(status, 200, "{text}");
    let done = tokio::time::timeout(bound + relmo::http::SHUTDOWN_GRACE, &mut server.done)
        .await
        .expect("serve returns after the drain");
    done.unwrap().unwrap();
    assert!(
        TcpStream::connect(server.addr).await.is_err(),
        "the listener is closed"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_drain_is_bounded_by_the_grace_period() {
    let mut server = start(timeouts(60, 60)).await;
    // A request whose body never comes: its handler waits (request timeout 120 s).
    let mut stuck = TcpStream::connect(server.addr).await.unwrap();
    stuck
        .write_all(b"POST /v1/queries HTTP/1.1\r\nHost: relmo\r\nContent-Type: application/json\r\nContent-Length: 100\r\n\r\n{")
        .await
        .unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    server.stop.take().unwrap().send(()).unwrap();
    let bound = relmo::http::SHUTDOWN_GRACE + Duration::from_secs(10);
    let done = tokio::time::timeout(bound, &mut server.done)
        .await
        .expect("serve returns within the grace period");
    done.unwrap().unwrap();
    assert!(closed_within(&mut stuck, Duration::from_secs(5))
        .await
        .is_some());
}

// --------------------------------------------- 2. 413 from Content-Length

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_declared_length_over_the_limit_is_413_before_the_body_is_sent() {
    let server = start(|c| c.server.body_limit_mb = 1).await;
    for (path, ct) in [
        (
            "/v1/motions",
            "multipart/form-data; boundary=relmo-test-boundary-7d1f",
        ),
        ("/v1/queries", "application/json"),
    ] {
        let mut s = TcpStream::connect(server.addr).await.unwrap();
        // 2 GiB declared, not a byte of it sent.
        s.write_all(
            format!("POST {path} HTTP/1.1\r\nHost: relmo\r\nContent-Type: {ct}\r\nContent-Length: 2147483648\r\n\r\n")
                .as_bytes(),
        )
        .await
        .unwrap();
        let (status, text) = tokio::time::timeout(Duration::from_secs(10), read_response(&mut s))
            .await
            .unwrap_or_else(|_| panic!("{path}: no answer without the body"));
        assert_eq!(status, 413, "{path}: {text}");
        let v: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["code"], "payload_too_large", "{path}: {text}");
    }
}

/// A body that notes whether anything polled it.
struct WatchedBody {
    polled: Arc<AtomicBool>,
    bytes: Option<axum::body::Bytes>,
}

impl hyper::body::Body for WatchedBody {
    type Data = axum::body::Bytes;
    type Error = std::io::Error;

    fn poll_frame(
        mut self: std::pin::Pin<&mut Self>,
        _: &mut std::task::Context<'_>,
    ) -> std::task::Poll<Option<Result<hyper::body::Frame<Self::Data>, Self::Error>>> {
        self.polled.store(true, Ordering::SeqCst);
        std::task::Poll::Ready(self.bytes.take().map(|b| Ok(hyper::body::Frame::data(b))))
    }
}

fn watched_body(polled: Arc<AtomicBool>, bytes: Vec<u8>) -> Body {
    Body::new(WatchedBody {
        polled,
        bytes: Some(bytes.into()),
    })
}

#[tokio::test]
async fn the_413_reads_no_byte_of_the_body_and_chunked_bodies_keep_the_streaming_limit() {
    let app = TestApp::with(AppOptions::default(), |c| c.server.body_limit_mb = 1);
    let (ct, body) = common::multipart(&common::stick_upload());
    let polled = Arc::new(AtomicBool::new(false));
    let a = app
        .send(
            Request::post("/v1/motions")
                .header("content-type", ct)
                .header("content-length", (2u64 << 20).to_string())
                .body(watched_body(polled.clone(), body))
                .unwrap(),
        )
        .await;
    assert_eq!(a.status, StatusCode::PAYLOAD_TOO_LARGE, "{}", a.text);
    assert_eq!(a.json["code"], "payload_too_large");
    assert!(!polled.load(Ordering::SeqCst), "the body was read");

    // Chunked (no Content-Length): the streaming limit still answers 413.
    let big = vec![b' '; 2 << 20];
    let a = app.upload(&[("motion", Some("big.bvh"), big)]).await;
    assert_eq!(a.status, StatusCode::PAYLOAD_TOO_LARGE, "{}", a.text);
    assert_eq!(a.json["code"], "payload_too_large");
    // A declared length within the limit is read as usual.
    let (ct, body) = common::multipart(&common::stick_upload());
    let a = app
        .send(
            Request::post("/v1/motions")
                .header("content-type", ct)
                .header("content-length", body.len().to_string())
                .body(Body::from(body))
                .unwrap(),
        )
        .await;
    assert_eq!(a.status, StatusCode::ACCEPTED, "{}", a.text);
}

// ------------------------------------------ 3. 405 whatever the key; 4. key

#[tokio::test]
async fn a_wrong_method_is_405_whatever_the_key() {
    let app = TestApp::with(AppOptions::default(), |c| {
        c.server.api_key = "s3cret".into()
    });
    for (method, uri) in [
        ("DELETE", "/v1/features"),
        ("PUT", "/v1/queries"),
        ("PUT", "/v1/annotations"),
        ("DELETE", "/v1/classifications"),
        ("POST", "/v1/motions/m0000"),
        ("PATCH", "/v1/templates"),
        ("DELETE", "/v1/tasks"),
        ("POST", "/healthz"),
    ] {
        for key in [None, Some("wrong"), Some("s3cret")] {
            let a = app.method(method, uri, key).await;
            assert_eq!(
                (a.status, a.json["code"].as_str()),
                (StatusCode::METHOD_NOT_ALLOWED, Some("method_not_allowed")),
                "{method} {uri} key {key:?}: {}",
                a.text
            );
        }
    }
    // An unknown route is 404, not 401.
    let a = app.method("DELETE", "/v1/nowhere", None).await;
    assert_eq!(a.status, StatusCode::NOT_FOUND, "{}", a.text);
    // A write on a route that takes it still needs the key.
    let a = app.method("DELETE", "/v1/motions/m0000", None).await;
    assert_eq!(a.status, StatusCode::UNAUTHORIZED, "{}", a.text);
    let a = app
        .method("DELETE", "/v1/motions/m0000", Some("s3cret"))
        .await;
    assert_eq!(a.status, StatusCode::NOT_FOUND, "{}", a.text);
}

#[tokio::test]
async fn only_the_exact_key_opens_writes() {
    let app = TestApp::with(AppOptions::default(), |c| {
        c.server.api_key = "s3cret".into()
    });
    let try_key = |key: Vec<u8>| {
        let app = &app;
        async move {
            let req = Request::delete("/v1/motions/m0000")
                .header(
                    "x-api-key",
                    axum::http::HeaderValue::from_bytes(&key).unwrap(),
                )
                .body(Body::empty())
                .unwrap();
            app.send(req).await.status
        }
    };
    assert_eq!(try_key(b"s3cret".to_vec()).await, StatusCode::NOT_FOUND);
    for wrong in [
        &b"s3creT"[..],
        b"s3cre",
        b"s3crett",
        b"s3cret ",
        b"",
        b"S3CRET",
        b"s3cr\xe9t",
    ] {
        assert_eq!(
            try_key(wrong.to_vec()).await,
            StatusCode::UNAUTHORIZED,
            "{:?}",
            String::from_utf8_lossy(wrong)
        );
    }
}

// ------------------------------------------------------------ 5. panics

#[tokio::test]
async fn a_panic_is_a_500_json_without_its_message_and_the_server_keeps_serving() {
    let app = TestApp::with(AppOptions { faults: true }, |_| {});
    let a = app
        .send(
            Request::get("/v1/features")
                .header("x-relmo-fault", "panic")
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert_eq!(a.status, StatusCode::INTERNAL_SERVER_ERROR, "{}", a.text);
    assert_eq!(
        a.json,
        serde_json::json!({"code": "internal", "message": "internal error; see the server log", "details": null})
    );
    assert!(!a.text.contains("relmo test fault"), "{}", a.text);
    assert!(!a.text.contains('/'), "{}", a.text);
    assert_eq!(app.get("/v1/features").await.status, StatusCode::OK);
    let m = app.get("/metrics").await;
    assert!(
        m.text
            .contains("relmo_http_responses_total{class=\"5xx\"} 1"),
        "the 500 is counted: {}",
        m.text
    );

    // Without the option the header is ignored.
    let plain = TestApp::new();
    let a = plain
        .send(
            Request::get("/v1/features")
                .header("x-relmo-fault", "panic")
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert_eq!(a.status, StatusCode::OK);
}

// ------------------------------------------------ 6. no paths in answers

/// The fields of an upload form: (field, file name, bytes).
type Parts<'a> = Vec<(&'a str, Option<&'a str>, Vec<u8>)>;

/// Every string that would reveal where the server keeps its files.
fn assert_no_paths(what: &str, body: &str, forbidden: &[String]) {
    for f in forbidden {
        assert!(
            !body.contains(f.as_str()),
            "{what}: the answer shows the path {f:?}: {body}"
        );
    }
}

fn blob_file(dir: &Path, hash: &str) -> PathBuf {
    fn walk(d: &Path, hash: &str) -> Option<PathBuf> {
        for e in std::fs::read_dir(d).ok()? {
            let p = e.ok()?.path();
            if p.is_dir() {
                if let Some(f) = walk(&p, hash) {
                    return Some(f);
                }
            } else if p.file_name().and_then(|n| n.to_str()) == Some(hash) {
                return Some(p);
            }
        }
        None
    }
    walk(dir, hash).unwrap_or_else(|| panic!("no blob {hash} under {}", dir.display()))
}

#[tokio::test]
async fn no_answer_shows_a_file_system_path() {
    let app = TestApp::new();
    let data = app.dir.path().to_path_buf();
    let forbidden: Vec<String> = vec![
        data.display().to_string(),
        data.canonicalize().unwrap().display().to_string(),
        env!("CARGO_MANIFEST_DIR").to_string(),
        "/tmp".into(),
        "/work".into(),
        "/home".into(),
        "/root".into(),
    ];
    let id = app.stick().await;
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = std::fs::read(common::fixture("stick.amc")).unwrap();
    let mut answers: Vec<(String, Answer)> = Vec::new();

    // Bad uploads.
    let uploads: Vec<(&str, Parts)> = vec![
        (
            "garbage bvh",
            vec![("motion", Some("x.bvh"), b"HIERARCHY\nROOT\n{".to_vec())],
        ),
        (
            "amc without skeleton",
            vec![("motion", Some("x.amc"), amc.clone())],
        ),
        (
            "unknown skeleton id",
            vec![
                ("motion", Some("x.amc"), amc.clone()),
                ("skeleton_id", None, b"s0000000000000000".to_vec()),
            ],
        ),
        (
            "path-like skeleton id",
            vec![
                ("motion", Some("x.amc"), amc.clone()),
                ("skeleton_id", None, b"../../etc/passwd".to_vec()),
            ],
        ),
        (
            "bad joint map",
            vec![
                ("motion", Some("x.amc"), amc.clone()),
                ("skeleton", Some("s.asf"), asf.clone()),
                ("joint_map", None, b"[[[".to_vec()),
            ],
        ),
        (
            "bad fps",
            vec![
                ("motion", Some("x.amc"), amc.clone()),
                ("skeleton", Some("s.asf"), asf.clone()),
                ("fps", None, b"-3".to_vec()),
            ],
        ),
        (
            "bad skeleton",
            vec![
                ("motion", Some("x.amc"), amc.clone()),
                (
                    "skeleton",
                    Some("s.asf"),
                    b":version 1.10\n:root\n garbage".to_vec(),
                ),
            ],
        ),
        (
            "truncated amc",
            vec![
                ("motion", Some("x.amc"), amc[..amc.len() / 2].to_vec()),
                ("skeleton", Some("s.asf"), asf.clone()),
            ],
        ),
        (
            "not utf-8",
            vec![("motion", Some("x.bvh"), vec![0xff, 0xfe, 0x00, 0x80])],
        ),
        ("unknown field", vec![("motoin", Some("x.bvh"), vec![])]),
        ("no files", vec![("label", None, b"x".to_vec())]),
    ];
    for (what, parts) in uploads {
        answers.push((what.to_string(), app.upload(&parts).await));
    }
    answers.push((
        "not multipart".into(),
        app.post_json("/v1/motions", "{}").await,
    ));
    answers.push((
        "bad boundary".into(),
        app.send(
            Request::post("/v1/motions")
                .header("content-type", "multipart/form-data; boundary=zz")
                .body(Body::from("--yy\r\nnonsense"))
                .unwrap(),
        )
        .await,
    ));

    // Unknown ids and routes.
    for uri in [
        "/v1/motions/m0000".to_string(),
        "/v1/motions/..%2F..%2Fetc%2Fpasswd".into(),
        "/v1/motions/m0000/features".into(),
        "/v1/motions/m0000/trajectories".into(),
        "/v1/motions/m0000/segments".into(),
        "/v1/motions/m0000/features.png".into(),
        "/v1/tasks/t0000000099".into(),
        "/v1/tasks/nonsense".into(),
        "/v1/templates/c0000".into(),
        "/v1/nowhere".into(),
        "/ui/../../etc/passwd".into(),
        "/ui/nothing.js".into(),
    ] {
        answers.push((uri.clone(), app.get(&uri).await));
    }
    answers.push((
        "delete unknown".into(),
        app.method("DELETE", "/v1/motions/m0000", None).await,
    ));

    // Bad JSON and bad bodies.
    for (uri, body) in [
        ("/v1/queries", "{"),
        ("/v1/queries", r#"{"progression": 7}"#),
        ("/v1/queries", r#"{"progression": ["F99=1"]}"#),
        (
            "/v1/queries",
            r#"{"example": {"motion_id": "m0000", "from_s": 0, "to_s": 1}}"#,
        ),
        (
            "/v1/queries",
            r#"{"example": {"clip": "not base64!", "name": "x.bvh"}}"#,
        ),
        ("/v1/templates", "[]"),
        (
            "/v1/templates",
            r#"{"name": "x", "examples": [{"motion_id": "m0000"}]}"#,
        ),
        ("/v1/annotations", r#"{"motion_id": "m0000"}"#),
        ("/v1/classifications", r#"{"motion_id": 3}"#),
        ("/v1/templates/c0000/retrieve", "{}"),
    ] {
        answers.push((format!("POST {uri} {body}"), app.post_json(uri, body).await));
    }

    // Bad query parameters.
    for uri in [
        "/v1/motions?limit=lots".to_string(),
        "/v1/motions?offset=-1".into(),
        format!("/v1/motions/{id}/features?rate=7"),
        format!("/v1/motions/{id}/features?format=csv"),
        format!("/v1/motions/{id}/trajectories?joints=some"),
        format!("/v1/motions/{id}/trajectories?from_frame=-1"),
        format!("/v1/motions/{id}/trajectories?from_frame=99999"),
        format!("/v1/motions/{id}/trajectories?n_frames=100000000"),
    ] {
        answers.push((uri.clone(), app.get(&uri).await));
    }

    // A damaged store: the motion's file overwritten, then gone.
    let rec = app.get(&format!("/v1/motions/{id}")).await.json;
    let blob = blob_file(&data, rec["motion_blob"].as_str().unwrap());
    std::fs::write(&blob, b"garbage").unwrap();
    answers.push((
        "damaged blob".into(),
        app.get(&format!("/v1/motions/{id}/trajectories")).await,
    ));
    std::fs::remove_file(&blob).unwrap();
    answers.push((
        "missing blob".into(),
        app.get(&format!("/v1/motions/{id}/trajectories")).await,
    ));
    // A store whose blob directory cannot be written: the upload or its task fails.
    let blobs = data.join("blobs");
    assert!(
        blobs.is_dir(),
        "the store keeps its files in {}",
        blobs.display()
    );
    {
        std::fs::remove_dir_all(&blobs).unwrap();
        std::fs::write(&blobs, b"not a directory").unwrap();
        let mut parts = common::stick_upload();
        parts[0].2 = common_variant(&amc);
        let a = app.upload(&parts).await;
        if a.status == StatusCode::ACCEPTED {
            let t = app.wait_task(a.json["id"].as_str().unwrap()).await;
            let text = t.to_string();
            answers.push((
                "failed task".into(),
                Answer {
                    status: StatusCode::OK,
                    json: t,
                    text,
                },
            ));
            answers.push(("task list".into(), app.get("/v1/tasks").await));
        }
        answers.push(("upload on a broken store".into(), a));
    }

    let mut statuses = Vec::new();
    for (what, a) in &answers {
        assert_no_paths(what, &a.text, &forbidden);
        statuses.push(a.status.as_u16());
    }
    // The answers were errors (not a vacuous pass).
    assert!(
        statuses.iter().filter(|s| **s >= 400).count() >= answers.len() - 2,
        "{statuses:?}"
    );
}

/// The AMC with a comment that makes its bytes (and so its id) new.
fn common_variant(amc: &[u8]) -> Vec<u8> {
    let mut v = b"# another variant\n".to_vec();
    v.extend_from_slice(amc);
    v
}

// ------------------------------------------------- 7. trajectories paging

#[tokio::test]
async fn trajectories_come_in_pages_of_at_most_max_response_frames() {
    let app = TestApp::with(AppOptions::default(), |c| c.limits.max_response_frames = 5);
    let id = app.stick().await;
    let want = local_stick();
    let base = format!("/v1/motions/{id}/trajectories");

    // No n_frames: the first page of max_response_frames frames.
    let a = app.get(&base).await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.text);
    assert_eq!(a.json["from_frame"], 0);
    assert_eq!(a.json["n_frames"], 5);
    assert_eq!(a.json["total_frames"], 12);
    assert_eq!(a.json["next_from_frame"], 5);
    assert_eq!(a.json["fps"], 120.0);
    assert_eq!(a.json["positions"].as_array().unwrap().len(), 5);
    assert_eq!(a.json["parents"].as_array().unwrap().len(), 22);

    // Following next_from_frame gives every frame, equal to local FK.
    let mut frames = Vec::new();
    let mut next = Some(0u64);
    let mut pages = 0;
    while let Some(from) = next {
        let a = app.get(&format!("{base}?from_frame={from}")).await;
        assert_eq!(a.status, StatusCode::OK, "{}", a.text);
        assert_eq!(a.json["from_frame"], from);
        let n = a.json["positions"].as_array().unwrap().len();
        assert_eq!(a.json["n_frames"], n);
        frames.extend(a.json["positions"].as_array().unwrap().iter().cloned());
        next = a.json["next_from_frame"].as_u64();
        pages += 1;
    }
    assert_eq!(pages, 3);
    assert_eq!(frames.len(), want.n_frames());
    for (t, f) in frames.iter().enumerate() {
        for j in 0..want.n_points() {
            let q = want.get(t, j);
            for k in 0..3 {
                assert_eq!(
                    f[j][k].as_f64().unwrap() as f32,
                    q[k],
                    "frame {t} joint {j}"
                );
            }
        }
    }

    // A page in the middle, and joints=all.
    let a = app
        .get(&format!("{base}?from_frame=3&n_frames=2&joints=all"))
        .await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.text);
    assert_eq!(a.json["n_frames"], 2);
    assert_eq!(a.json["next_from_frame"], 5);
    assert_eq!(a.json["joints"].as_array().unwrap().len(), 46);
    // The last page ends at the motion's end; from_frame = total is empty.
    let a = app.get(&format!("{base}?from_frame=10&n_frames=5")).await;
    assert_eq!(
        (
            a.json["n_frames"].as_u64(),
            a.json["next_from_frame"].is_null()
        ),
        (Some(2), true)
    );
    let a = app.get(&format!("{base}?from_frame=12")).await;
    assert_eq!(a.status, StatusCode::OK, "{}", a.text);
    assert_eq!(
        (
            a.json["n_frames"].as_u64(),
            a.json["next_from_frame"].is_null()
        ),
        (Some(0), true)
    );

    // More than the cap: 422 naming the limit.
    let a = app.get(&format!("{base}?n_frames=6")).await;
    assert_eq!(a.status, StatusCode::UNPROCESSABLE_ENTITY, "{}", a.text);
    assert_eq!(a.json["code"], "limit_exceeded");
    assert_eq!(a.json["details"]["limit"], "limits.max_response_frames");
    // Bad pages.
    for q in ["from_frame=13", "n_frames=0"] {
        let a = app.get(&format!("{base}?{q}")).await;
        assert_eq!(
            (a.status, a.json["code"].as_str()),
            (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")),
            "{q}: {}",
            a.text
        );
    }
    let a = app.get(&format!("{base}?from_frame=-1")).await;
    assert_eq!(
        (a.status, a.json["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")),
        "{}",
        a.text
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn trajectories_racing_a_delete_answer_404() {
    let app = Arc::new(TestApp::with(AppOptions { faults: true }, |_| {}));
    let id = app.stick().await;
    // The read looks the motion up, then pauses before reading its file;
    // the delete lands in the pause.
    let reader = {
        let app = app.clone();
        let id = id.clone();
        tokio::spawn(async move {
            app.send(
                Request::get(format!("/v1/motions/{id}/trajectories"))
                    .header("x-relmo-fault", "pause-ms=1500")
                    .body(Body::empty())
                    .unwrap(),
            )
            .await
        })
    };
    tokio::time::sleep(Duration::from_millis(300)).await;
    let d = app
        .method("DELETE", &format!("/v1/motions/{id}"), None)
        .await;
    assert_eq!(d.status, StatusCode::NO_CONTENT, "{}", d.text);
    let a = reader.await.unwrap();
    assert_eq!(
        (a.status, a.json["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found")),
        "{}",
        a.text
    );
}
