//! Contained failures (issue 15, deliverable 4): panics on the CPU pool and
//! while a lock is held answer 500 and the server serves on; work whose
//! client went away or whose deadline passed stops; sizes beyond
//! `[limits]` are refused with 422 before anything is allocated.
//!
//! Fault points ([`relmo::engine::faults`]) are process-wide, so every test
//! here takes [`serial`] first.

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::{json, Value};
use tower::ServiceExt;

use relmo::config::Config;
use relmo::engine::{faults, Engine, Error};

/// One test at a time: fault points and the CPU counters are shared.
static SERIAL: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

async fn serial() -> tokio::sync::MutexGuard<'static, ()> {
    let g = SERIAL.lock().await;
    faults::disarm_all();
    g
}

/// [`serial`] for a test without a runtime.
fn serial_blocking() -> tokio::sync::MutexGuard<'static, ()> {
    let g = SERIAL.blocking_lock();
    faults::disarm_all();
    g
}

struct TestApp {
    engine: Arc<Engine>,
    _dir: tempfile::TempDir,
}

impl TestApp {
    fn spawn_with(edit: impl FnOnce(&mut Config)) -> TestApp {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = Config::defaults();
        cfg.store.data_dir = dir.path().to_path_buf();
        cfg.store.min_free_mb = 1;
        cfg.ingest.threads = 2;
        edit(&mut cfg);
        TestApp {
            engine: Engine::open(cfg).unwrap(),
            _dir: dir,
        }
    }

    fn spawn() -> TestApp {
        TestApp::spawn_with(|_| {})
    }

    async fn send(&self, req: Request<Body>) -> (StatusCode, Value) {
        let res = relmo::http::app(self.engine.clone())
            .oneshot(req)
            .await
            .unwrap();
        let status = res.status();
        let bytes = axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap();
        let v = if bytes.is_empty() {
            Value::Null
        } else {
            serde_json::from_slice(&bytes)
                .unwrap_or(Value::String(String::from_utf8_lossy(&bytes).into_owned()))
        };
        (status, v)
    }

    async fn get(&self, uri: &str) -> (StatusCode, Value) {
        self.send(Request::get(uri).body(Body::empty()).unwrap())
            .await
    }

    async fn post(&self, uri: &str, body: Value) -> (StatusCode, Value) {
        self.send(post(uri, &body)).await
    }

    async fn put(&self, uri: &str, body: Value) -> (StatusCode, Value) {
        self.send(
            Request::put(uri)
                .header("content-type", "application/json")
                .body(Body::from(body.to_string()))
                .unwrap(),
        )
        .await
    }

    async fn upload(&self, parts: &[(&str, Option<&str>, Vec<u8>)]) -> (StatusCode, Value) {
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
            let (s, t) = self.get(&format!("/v1/tasks/{id}")).await;
            assert_eq!(s, StatusCode::OK, "{}", short(&t));
            if t["state"] == "succeeded" || t["state"] == "failed" {
                return t;
            }
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "task {id} did not finish: {t}"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// Uploads an AMC (with the stick skeleton) and returns its motion id.
    async fn store_amc(&self, name: &str, amc: Vec<u8>) -> String {
        let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
        let (s, t) = self
            .upload(&[
                ("motion", Some(name), amc),
                ("skeleton", Some("stick.asf"), asf),
            ])
            .await;
        assert_eq!(s, StatusCode::ACCEPTED, "{}", short(&t));
        let t = self.wait_task(t["id"].as_str().unwrap()).await;
        assert_eq!(t["state"], "succeeded", "{}", short(&t));
        t["motion_ids"][0].as_str().unwrap().to_string()
    }

    /// Learns a template from frames `from..=to` of `motion` and returns it.
    async fn learn(&self, motion: &str, from: usize, to: usize) -> Value {
        let (s, t) = self
            .post(
                "/v1/templates",
                json!({"name": "walk", "examples": [{"motion_id": motion, "from_frame": from, "to_frame": to}]}),
            )
            .await;
        assert_eq!(s, StatusCode::CREATED, "{}", short(&t));
        t
    }

    /// Gives template `t` (as learnt) the weight `w` on every column: the
    /// matcher then has about `w` × K columns.
    async fn reweight(&self, t: &Value, w: f64) {
        let mut tpl = t["template"].clone();
        let k = tpl["weights"].as_array().unwrap().len();
        tpl["weights"] = json!(vec![w; k]);
        let id = t["id"].as_str().unwrap();
        let (s, r) = self
            .put(&format!("/v1/templates/{id}"), json!({"template": tpl}))
            .await;
        assert_eq!(s, StatusCode::OK, "{}", short(&r));
    }
}

fn post(uri: &str, body: &Value) -> Request<Body> {
    Request::post(uri)
        .header("content-type", "application/json")
        .body(Body::from(body.to_string()))
        .unwrap()
}

fn stick_parts() -> Vec<(&'static str, Option<&'static str>, Vec<u8>)> {
    common::stick_upload()
}

/// A synthetic walk of the stick figure at 30 Hz: `frames` frames, the
/// limbs swinging with a period of `period` frames (so the features repeat),
/// `tag` in a comment (distinct bytes, distinct motion).
fn walk_amc(frames: usize, period: usize, tag: &str) -> Vec<u8> {
    // The bones and their number of values, from the fixture's first frame.
    let text = std::fs::read_to_string(common::fixture("stick.amc")).unwrap();
    let mut bones: Vec<(String, usize)> = Vec::new();
    let mut in_first = false;
    for line in text.lines() {
        let t = line.trim();
        if t == "1" {
            in_first = true;
            continue;
        }
        if t == "2" {
            break;
        }
        if in_first && !t.is_empty() {
            let mut it = t.split_whitespace();
            let name = it.next().unwrap().to_string();
            bones.push((name, it.count()));
        }
    }
    assert!(bones.len() > 20, "{bones:?}");
    let mut out =
        format!("# synthetic walk {tag}\n:FULLY-SPECIFIED\n:DEGREES\n:SAMPLES-PER-SECOND 30\n");
    use std::fmt::Write;
    for f in 0..frames {
        let a = 2.0 * std::f64::consts::PI * (f % period) as f64 / period as f64;
        let (s, c) = a.sin_cos();
        let _ = writeln!(out, "{}", f + 1);
        for (name, k) in &bones {
            let v: Vec<f64> = match name.as_str() {
                "root" => vec![0.0, 17.0 + 0.3 * s, 0.0, 2.0 * s, 10.0 * c, 1.5 * s],
                "lfemur" => vec![-35.0 * s, 3.0, 5.0],
                "rfemur" => vec![35.0 * s, -3.0, -5.0],
                "ltibia" => vec![30.0 + 25.0 * c],
                "rtibia" => vec![30.0 - 25.0 * c],
                "lhumerus" => vec![40.0 * s, -10.0, 60.0],
                "rhumerus" => vec![-40.0 * s, 10.0, -60.0],
                "lradius" => vec![40.0 + 30.0 * s],
                "rradius" => vec![40.0 - 30.0 * s],
                _ => (0..*k).map(|j| 3.0 * s + j as f64).collect(),
            };
            let _ = write!(out, "{name}");
            for x in v.iter().take(*k) {
                let _ = write!(out, " {x:.4}");
            }
            out.push('\n');
        }
    }
    out.into_bytes()
}

/// Polls `f` every 20 ms until it holds or `limit` passes; returns whether
/// it held and when.
async fn wait_for(limit: Duration, mut f: impl FnMut() -> bool) -> Option<Duration> {
    let t0 = Instant::now();
    loop {
        if f() {
            return Some(t0.elapsed());
        }
        if t0.elapsed() > limit {
            return None;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

/// The CPU work of the cancellation tests: a 20-minute walk (36,000 frames at
/// 30 Hz) and a template of 40 columns × weight 6000, so that annotating
/// the walk is 8.6 · 10⁹ DP cells — about a minute on one core of the test
/// build, against a few tens of milliseconds between two checks.
async fn heavy_annotation_setup(app: &TestApp) -> (String, Value) {
    let id = app
        .store_amc("walk.amc", walk_amc(36_000, 40, "heavy"))
        .await;
    let t = app.learn(&id, 0, 39).await;
    app.reweight(&t, 6000.0).await;
    (id, t)
}

fn heavy_config(c: &mut Config) {
    // room for the reweighted template (40 × 6000 expanded columns)
    c.limits.max_example_s = 1e6;
}

/// A DTW-reranked query with about 10¹⁰ DTW cells: the first 2 minutes of
/// the walk as example, adaptive on the legs (about 800 hits of 3,600
/// frames each). Well over a minute of work.
fn heavy_query(id: &str) -> Value {
    json!({"example": {"motion_id": id, "from_frame": 0, "to_frame": 3599},
           "mode": "adaptive", "body_part": "legs", "rank": "dtw", "limit": 5})
}

/// A panic on the CPU pool answers 500 `internal` and the server serves on:
/// queries, classifications, annotations and uploads afterwards succeed.
/// (Without the fix the panic in a `pool.spawn` job aborts the process.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cpu_panic_answers_500_and_the_server_serves_on() {
    let _g = serial().await;
    let app = TestApp::spawn();
    let id = app.store_amc("walk.amc", walk_amc(600, 40, "a")).await;
    app.learn(&id, 0, 39).await;
    let panics = app.engine.metrics().cpu_task_panics();

    faults::arm_once("cpu.panic");
    let (s, e) = app
        .post("/v1/classifications", json!({"motion_id": id}))
        .await;
    assert_eq!(s, StatusCode::INTERNAL_SERVER_ERROR, "{}", short(&e));
    assert_eq!(e["code"], "internal", "{}", short(&e));
    assert!(!faults::is_armed("cpu.panic"), "the fault fired once");
    assert_eq!(app.engine.metrics().cpu_task_panics(), panics + 1);
    assert_eq!(app.engine.metrics().cpu_tasks_running(), 0);

    let (s, c) = app
        .post("/v1/classifications", json!({"motion_id": id}))
        .await;
    assert_eq!(s, StatusCode::OK, "{}", short(&c));
    assert_eq!(c["ranking"][0]["label"], "walk");
    let (s, a) = app.post("/v1/annotations", json!({"motion_id": id})).await;
    assert_eq!(s, StatusCode::OK, "{}", short(&a));
    let (s, q) = app
        .post(
            "/v1/queries",
            json!({"example": {"motion_id": id, "from_frame": 0, "to_frame": 79}, "rank": "dtw"}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{}", short(&q));
    assert!(q["n_hits"].as_u64().unwrap() > 0, "{}", short(&q));
    // uploads parse on the pool too
    app.store_amc("walk-b.amc", walk_amc(300, 30, "b")).await;

    // The same for a panic on the blocking threads (store work).
    faults::arm_once("blocking.panic");
    let (s, e) = app.get("/v1/motions").await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::INTERNAL_SERVER_ERROR, Some("internal")),
        "{}",
        short(&e)
    );
    let (s, l) = app.get("/v1/motions").await;
    assert_eq!(s, StatusCode::OK, "{}", short(&l));
    assert_eq!(l["total"], 2);
}

/// A panic while the index's writer lock is held (the publisher building
/// the query snapshot after an upload, on the CPU pool) poisons nothing:
/// the publisher tries again, the upload's task succeeds with its motion in
/// queries, and later queries, retrievals, uploads and deletes go on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_panic_while_the_index_lock_is_held_poisons_nothing() {
    let _g = serial().await;
    let app = TestApp::spawn();
    let id = app.store_amc("walk.amc", walk_amc(600, 40, "a")).await;
    let t = app.learn(&id, 0, 39).await;
    let tid = t["id"].as_str().unwrap();
    let retrieve = format!("/v1/templates/{tid}/retrieve");

    faults::arm_once("index.write_locked");
    let id2 = app.store_amc("walk-b.amc", walk_amc(300, 40, "b")).await;
    assert!(!faults::is_armed("index.write_locked"), "the fault fired");

    let query =
        json!({"example": {"motion_id": id, "from_frame": 0, "to_frame": 79}, "mode": "adaptive"});
    for _ in 0..3 {
        let (s, q) = app.post("/v1/queries", query.clone()).await;
        assert_eq!(s, StatusCode::OK, "{}", short(&q));
        let found: Vec<&str> = q["hits"]
            .as_array()
            .unwrap()
            .iter()
            .map(|h| h["motion_id"].as_str().unwrap())
            .collect();
        assert!(
            found.contains(&id.as_str()) && found.contains(&id2.as_str()),
            "{}",
            short(&q)
        );
        let (s, r) = app.post(&retrieve, json!({"preselect": "keyframes"})).await;
        assert_eq!(s, StatusCode::OK, "{}", short(&r));
    }
    app.store_amc("walk-c.amc", walk_amc(200, 40, "c")).await;
    let (s, d) = app
        .send(
            Request::delete(format!("/v1/motions/{id2}"))
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert!(s.is_success(), "{s} {d}");
}

/// A client that gives up on a long annotation (over a real socket: its
/// connection closes and the server drops the request) stops the DP within
/// seconds; the CPU pool is free again.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_goes_away_stops_its_annotation() {
    let _g = serial().await;
    let app = TestApp::spawn_with(heavy_config);
    let (id, _) = heavy_annotation_setup(&app).await;
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let router = relmo::http::app(app.engine.clone());
    tokio::spawn(async move { axum::serve(listener, router).await.unwrap() });
    let m = app.engine.metrics();
    let cancelled = m.cpu_tasks_cancelled();

    let client = reqwest::Client::new();
    let t0 = Instant::now();
    let res = client
        .post(format!("http://{addr}/v1/annotations"))
        .json(&json!({"motion_id": id}))
        .timeout(Duration::from_secs(3))
        .send()
        .await;
    assert!(res.is_err(), "the annotation answered within 3 s: {res:?}");
    assert!(
        m.cpu_tasks_running() >= 1,
        "the annotation is running when the client gives up"
    );
    let stopped = wait_for(Duration::from_secs(20), || m.cpu_tasks_running() == 0).await;
    assert!(
        stopped.is_some(),
        "the annotation still runs {:?} after its client went away",
        t0.elapsed()
    );
    assert_eq!(m.cpu_tasks_cancelled(), cancelled + 1);
    // the pool serves the next request at once
    let t1 = Instant::now();
    let (s, c) = app
        .post(
            "/v1/classifications",
            json!({"motion_id": id, "from_frame": 0, "to_frame": 39}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{}", short(&c));
    assert!(t1.elapsed() < Duration::from_secs(30));
}

/// A DTW-reranked query whose request future is dropped (what hyper and the
/// request timeout do when the client goes away) stops its re-ranking on
/// both pool threads; an upload right after is served promptly.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_dropped_dtw_reranked_query_stops_and_frees_the_pool() {
    let _g = serial().await;
    let app = Arc::new(TestApp::spawn());
    let id = app.store_amc("walk.amc", walk_amc(36_000, 40, "q")).await;
    let m = app.engine.metrics();
    let cancelled = m.cpu_tasks_cancelled();

    let request = {
        let app = app.clone();
        let body = heavy_query(&id);
        tokio::spawn(async move { app.post("/v1/queries", body).await })
    };
    let started = wait_for(Duration::from_secs(20), || m.cpu_tasks_running() >= 1).await;
    assert!(started.is_some(), "the query never reached the pool");
    tokio::time::sleep(Duration::from_millis(500)).await;
    assert!(!request.is_finished(), "the query finished within 0.5 s");
    request.abort();
    let t0 = Instant::now();
    let stopped = wait_for(Duration::from_secs(20), || m.cpu_tasks_running() == 0).await;
    assert!(
        stopped.is_some(),
        "the re-ranking still runs {:?} after its request was dropped",
        t0.elapsed()
    );
    assert_eq!(m.cpu_tasks_cancelled(), cancelled + 1);
    let t1 = Instant::now();
    app.store_amc("walk-b.amc", walk_amc(300, 30, "b")).await;
    assert!(t1.elapsed() < Duration::from_secs(30), "{:?}", t1.elapsed());
}

/// A passed deadline stops the work: through `Engine::cpu_cancellable`
/// directly (the DP notices), and through the request timeout over HTTP.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_passed_deadline_stops_the_work() {
    let _g = serial().await;
    let app = TestApp::spawn_with(|c| {
        heavy_config(c);
        c.server.request_timeout_s = 2;
    });
    let (id, _) = heavy_annotation_setup(&app).await;
    let m = app.engine.metrics();

    let e = app.engine.clone();
    let id2 = id.clone();
    let t0 = Instant::now();
    let r = app
        .engine
        .cpu_cancellable(Some(Duration::from_millis(500)), move |c| {
            e.annotate(&id2, None, Some(0.1), false, 1, c)
        })
        .await
        .unwrap();
    let took = t0.elapsed();
    assert!(matches!(r, Err(Error::Cancelled(_))), "{r:?}");
    assert!(took < Duration::from_secs(15), "stopped after {took:?}");
    assert!(
        wait_for(Duration::from_secs(5), || m.cpu_tasks_running() == 0)
            .await
            .is_some()
    );

    // Work queued behind its deadline does not start at all.
    let r = app
        .engine
        .cpu_cancellable(Some(Duration::ZERO), |_| -> Result<(), Error> {
            panic!("must not run")
        })
        .await;
    assert!(matches!(r, Err(Error::Cancelled(_))), "{r:?}");

    // Over HTTP: the 2 s request timeout answers and the work stops.
    let t0 = Instant::now();
    let (s, e) = app.post("/v1/annotations", json!({"motion_id": id})).await;
    assert!(
        s == StatusCode::REQUEST_TIMEOUT || s == StatusCode::SERVICE_UNAVAILABLE,
        "{s} {e}"
    );
    let stopped = wait_for(Duration::from_secs(20), || m.cpu_tasks_running() == 0).await;
    assert!(
        stopped.is_some(),
        "still running {:?} after the request",
        t0.elapsed()
    );
}

/// The start of a JSON body, for assertion messages.
fn short(v: &Value) -> String {
    let s = v.to_string();
    match s.char_indices().nth(300) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s,
    }
}

/// 422 `limit_exceeded` naming `key`, answered within 10 s.
#[track_caller]
fn assert_limit(r: (StatusCode, Value), key: &str, took: Duration) {
    let (s, e) = r;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{}", short(&e));
    assert_eq!(e["code"], "limit_exceeded", "{}", short(&e));
    assert_eq!(e["details"]["limit"], key, "{}", short(&e));
    assert!(took < Duration::from_secs(10), "refused after {took:?}");
}

/// Two 20-minute examples (about 12 GB of DTW tables before the fix) are
/// refused at once, naming `limits.max_example_s`.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn two_twenty_minute_examples_are_refused_before_learning() {
    let _g = serial().await;
    let app = TestApp::spawn();
    let id = app
        .store_amc("walk.amc", walk_amc(36_000, 40, "long"))
        .await;
    let t0 = Instant::now();
    let r = app
        .post(
            "/v1/templates",
            json!({"name": "long", "examples": [{"motion_id": id}, {"motion_id": id, "from_frame": 0, "to_frame": 35_999}]}),
        )
        .await;
    assert_limit(r, "limits.max_example_s", t0.elapsed());
    // within the limit, learning works
    let r = app
        .post(
            "/v1/templates",
            json!({"name": "short", "examples": [{"motion_id": id, "from_frame": 0, "to_frame": 119}, {"motion_id": id, "from_frame": 40, "to_frame": 139}]}),
        )
        .await;
    assert_eq!(r.0, StatusCode::CREATED, "{}", r.1);
}

/// More examples than `limits.max_examples_per_template` are refused.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn too_many_examples_are_refused() {
    let _g = serial().await;
    let app = TestApp::spawn_with(|c| c.limits.max_examples_per_template = 2);
    let id = app.store_amc("walk.amc", walk_amc(300, 40, "n")).await;
    let ex = |a: usize| json!({"motion_id": id, "from_frame": a, "to_frame": a + 39});
    let t0 = Instant::now();
    let r = app
        .post(
            "/v1/templates",
            json!({"name": "n", "examples": [ex(0), ex(40), ex(80)]}),
        )
        .await;
    assert_limit(r, "limits.max_examples_per_template", t0.elapsed());
    let r = app
        .post(
            "/v1/templates",
            json!({"name": "n", "examples": [ex(0), ex(40)]}),
        )
        .await;
    assert_eq!(r.0, StatusCode::CREATED, "{}", r.1);
}

/// Every request that runs a DP beyond `limits.max_dp_cells` is refused
/// before it starts: annotation, classification, full and keyframe
/// retrieval, DTW re-ranking and learning. Smaller work still runs.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn dp_cells_beyond_the_limit_are_refused() {
    let _g = serial().await;
    let app = TestApp::spawn_with(|c| c.limits.max_dp_cells = 20_000);
    // 3000 frames, a template of 40 columns: 120,000 cells per pass
    let id = app.store_amc("walk.amc", walk_amc(3000, 40, "c")).await;
    let t = app.learn(&id, 0, 39).await;
    let tid = t["id"].as_str().unwrap();
    let key = "limits.max_dp_cells";
    for (uri, body) in [
        ("/v1/annotations".to_string(), json!({"motion_id": id})),
        ("/v1/classifications".to_string(), json!({"motion_id": id})),
        (format!("/v1/templates/{tid}/retrieve"), json!({})),
        (
            format!("/v1/templates/{tid}/retrieve"),
            json!({"preselect": "keyframes"}),
        ),
        (
            "/v1/queries".to_string(),
            json!({"example": {"motion_id": id, "from_frame": 0, "to_frame": 399}, "mode": "adaptive", "rank": "dtw"}),
        ),
        (
            "/v1/templates".to_string(),
            json!({"name": "two", "examples": [
                {"motion_id": id, "from_frame": 0, "to_frame": 39},
                {"motion_id": id, "from_frame": 40, "to_frame": 79}]}),
        ),
    ] {
        let t0 = Instant::now();
        let r = app.post(&uri, body).await;
        assert_limit(r, key, t0.elapsed());
    }
    // within the limit: 40 columns × 400 frames
    let (s, c) = app
        .post(
            "/v1/classifications",
            json!({"motion_id": id, "from_frame": 0, "to_frame": 399}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{}", short(&c));
    // a query without re-ranking runs no DTW
    let (s, q) = app
        .post(
            "/v1/queries",
            json!({"example": {"motion_id": id, "from_frame": 0, "to_frame": 399}, "mode": "adaptive"}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{}", short(&q));
}

/// A template given as JSON is bounded: no more columns, and no more
/// columns once expanded by its weights, than an example of
/// `limits.max_example_s` can give. (Before the fix a weight of 10¹⁵ asked
/// for petabytes at the next annotation.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn template_json_beyond_the_column_limit_is_refused() {
    let _g = serial().await;
    let app = TestApp::spawn_with(|c| c.limits.max_example_s = 10.0);
    let id = app.store_amc("walk.amc", walk_amc(300, 40, "j")).await;
    let t = app.learn(&id, 0, 39).await;
    let tid = t["id"].as_str().unwrap().to_string();
    let uri = format!("/v1/templates/{tid}");
    // 10 s → at most 450 columns (1.5 × 30 Hz), 900 once expanded
    let mut heavy = t["template"].clone();
    heavy["weights"] = json!(vec![1e15; 40]);
    let t0 = Instant::now();
    let r = app.put(&uri, json!({"template": heavy})).await;
    assert_limit(r, "limits.max_example_s", t0.elapsed());
    let mut wide = t["template"].clone();
    let col = wide["matrix"][0].clone();
    wide["matrix"] = json!(vec![col; 451]);
    wide["weights"] = json!(vec![1.0; 451]);
    let t0 = Instant::now();
    let r = app.put(&uri, json!({"template": wide.clone()})).await;
    assert_limit(r, "limits.max_example_s", t0.elapsed());
    // the template is unchanged and still matches
    let (s, a) = app.post("/v1/annotations", json!({"motion_id": id})).await;
    assert_eq!(s, StatusCode::OK, "{}", short(&a));
    wide["matrix"] = json!(vec![wide["matrix"][0].clone(); 450]);
    wide["weights"] = json!(vec![2.0; 450]);
    let (s, e) = app.put(&uri, json!({"template": wide})).await;
    assert_eq!(s, StatusCode::OK, "{}", short(&e));
}

/// `RELMO_FAULTS=cpu.panic:1` makes exactly one CPU task of the binary
/// panic: that request gets 500 `internal`, the process lives on and the
/// next requests (queries, uploads) succeed.
#[test]
fn the_binary_survives_a_cpu_panic_armed_by_relmo_faults() {
    use std::io::{BufRead, BufReader};
    use std::process::{Command, Stdio};
    let _g = serial_blocking();
    let dir = tempfile::tempdir().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_relmo"))
        .args(["serve", "--addr", "127.0.0.1:0", "--data-dir"])
        .arg(dir.path())
        .env("RELMO_FAULTS", "cpu.panic:1")
        .env("RELMO__STORE__MIN_FREE_MB", "1")
        .env("RELMO__LOG__FILTER", "info")
        .env_remove("RUST_LOG")
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .expect("the relmo binary starts");
    let stderr = child.stderr.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stderr).lines().map_while(Result::ok) {
            if let Some(i) = line.find("addr=") {
                let addr: String = line[i + 5..]
                    .chars()
                    .take_while(|c| !c.is_whitespace())
                    .collect();
                let _ = tx.send(addr);
            }
        }
    });
    let addr = rx
        .recv_timeout(Duration::from_secs(60))
        .expect("the server printed its address");
    let base = format!("http://{addr}");
    let client = reqwest::blocking::Client::new();
    // A query with a clip: the clip is parsed on the CPU pool, which panics.
    let bvh = relmo::mocap::bvh::write_bvh(
        &relmo::mocap::io::load_files(
            &common::fixture("stick.amc"),
            Some(&common::fixture("stick.asf")),
            &Default::default(),
        )
        .unwrap()
        .value,
    )
    .unwrap();
    use base64::Engine as _;
    let clip = json!({"example": {"clip": {
        "file_name": "stick.bvh",
        "content_base64": base64::engine::general_purpose::STANDARD.encode(bvh.as_bytes()),
        "joint_map": std::fs::read_to_string(common::fixture("stick-bvh.jointmap.toml")).unwrap(),
    }}});
    let ask = |body: &Value| {
        let r = client
            .post(format!("{base}/v1/queries"))
            .json(body)
            .send()
            .unwrap();
        (r.status().as_u16(), r.json::<Value>().unwrap())
    };
    let (s, e) = ask(&clip);
    assert_eq!(
        (s, e["code"].as_str()),
        (500, Some("internal")),
        "{}",
        short(&e)
    );
    assert!(child.try_wait().unwrap().is_none(), "the server died");
    let (s, q) = ask(&clip);
    assert_eq!(s, 200, "{}", short(&q));
    // an upload
    let (ct, body) = common::multipart(&stick_parts());
    let r = client
        .post(format!("{base}/v1/motions"))
        .header("content-type", ct)
        .body(body)
        .send()
        .unwrap();
    assert_eq!(r.status().as_u16(), 202);
    let task: Value = r.json().unwrap();
    let t0 = Instant::now();
    loop {
        let t: Value = client
            .get(format!("{base}/v1/tasks/{}", task["id"].as_str().unwrap()))
            .send()
            .unwrap()
            .json()
            .unwrap();
        if t["state"] == "succeeded" {
            break;
        }
        assert_ne!(t["state"], "failed", "{}", short(&t));
        assert!(t0.elapsed() < Duration::from_secs(60), "{}", short(&t));
        std::thread::sleep(Duration::from_millis(50));
    }
    let (s, q) = ask(&clip);
    assert_eq!(s, 200, "{}", short(&q));
    assert!(q["n_hits"].as_u64().unwrap() >= 1, "{}", short(&q));
    assert!(child.try_wait().unwrap().is_none(), "the server died");
    let _ = child.kill();
    let _ = child.wait();
}
