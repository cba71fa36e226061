//! Black-box tests of the HTTP API: in-process through `http::app` (tower
//! `oneshot`), one on a real socket (127.0.0.1:0), and the server binary
//! killed and restarted.

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::Value;
use tower::ServiceExt;

use relmo::config::Config;
use relmo::engine::Engine;

struct TestApp {
    engine: Arc<Engine>,
    _dir: tempfile::TempDir,
}

impl TestApp {
    fn spawn_with(edit: impl FnOnce(&mut Config)) -> TestApp {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = Config::defaults();
        cfg.store.data_dir = dir.path().to_path_buf();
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
        let (status, _, v) = self.send_with_headers(req).await;
        (status, v)
    }

    /// [`TestApp::send`] with the answer's headers.
    async fn send_with_headers(
        &self,
        req: Request<Body>,
    ) -> (StatusCode, axum::http::HeaderMap, Value) {
        let res = relmo::http::app(self.engine.clone())
            .oneshot(req)
            .await
            .unwrap();
        let (status, headers) = (res.status(), res.headers().clone());
        let bytes = axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap();
        let v = if bytes.is_empty() {
            Value::Null
        } else {
            serde_json::from_slice(&bytes)
                .unwrap_or(Value::String(String::from_utf8_lossy(&bytes).into_owned()))
        };
        (status, headers, v)
    }

    async fn patch(&self, uri: &str, body: &str) -> (StatusCode, Value) {
        self.send(json_request("PATCH", uri, body)).await
    }

    async fn get(&self, uri: &str) -> (StatusCode, Value) {
        self.send(Request::get(uri).body(Body::empty()).unwrap())
            .await
    }

    async fn delete(&self, uri: &str) -> (StatusCode, Value) {
        self.send(Request::delete(uri).body(Body::empty()).unwrap())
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
            assert_eq!(s, StatusCode::OK, "{t}");
            if t["state"] == "succeeded" || t["state"] == "failed" {
                return t;
            }
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "task {id} did not finish: {t}"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn n_motions(&self) -> u64 {
        self.get("/v1/motions").await.1["total"].as_u64().unwrap()
    }
}

/// A request with a JSON body.
fn json_request(method: &str, uri: &str, body: &str) -> Request<Body> {
    Request::builder()
        .method(method)
        .uri(uri)
        .header("content-type", "application/json")
        .body(Body::from(body.to_string()))
        .unwrap()
}

fn stick_parts() -> Vec<(&'static str, Option<&'static str>, Vec<u8>)> {
    let mut parts = common::stick_upload();
    parts.push(("label", None, b"synthetic".to_vec()));
    parts
}

fn local_stick() -> relmo::mocap::Motion {
    relmo::mocap::io::load_files(
        &common::fixture("stick.amc"),
        Some(&common::fixture("stick.asf")),
        &Default::default(),
    )
    .unwrap()
    .value
}

#[tokio::test]
async fn upload_list_read_and_delete_a_motion() {
    let app = TestApp::spawn();
    let (s, task) = app.upload(&stick_parts()).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{task}");
    let task = app.wait_task(task["id"].as_str().unwrap()).await;
    assert_eq!(task["state"], "succeeded", "{task}");
    assert_eq!(task["progress"]["frames"], 12);
    let id = task["motion_ids"][0].as_str().unwrap().to_string();

    let (s, page) = app.get("/v1/motions?label=synthetic").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(page["total"], 1);
    assert_eq!(page["results"][0]["name"], "stick.amc");
    assert_eq!(page["results"][0]["n_frames"], 12);
    assert_eq!(page["results"][0]["fps"], 120.0);
    assert_eq!(app.get("/v1/motions?label=other").await.1["total"], 0);

    // Features equal a local computation of the same file.
    let st = relmo::mocap::load::standard_trajectories(&local_stick(), None).unwrap();
    let want = relmo::features::FeatureSet::standard().compute(&st);
    let (s, f) = app.get(&format!("/v1/motions/{id}/features")).await;
    assert_eq!(s, StatusCode::OK, "{f}");
    let rows: Vec<u64> = f["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_u64().unwrap())
        .collect();
    assert_eq!(rows, want.rows());
    assert_eq!(f["features"].as_array().unwrap().len(), 39);
    let (_, f30) = app
        .get(&format!("/v1/motions/{id}/features?rate=30&format=matrix"))
        .await;
    assert_eq!(f30["n_frames"], 3);
    assert_eq!(f30["matrix"][1].as_array().unwrap().len(), 39);
    let bit = |t: usize, k: usize| ((want.rows()[t] >> k) & 1) as u64;
    for k in 0..39 {
        assert_eq!(f30["matrix"][1][k].as_u64().unwrap(), bit(4, k));
    }

    // Trajectories equal local forward kinematics.
    let (s, tr) = app.get(&format!("/v1/motions/{id}/trajectories")).await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(tr["joints"].as_array().unwrap().len(), 22);
    let p = &tr["positions"][5][3];
    let q = st.as_trajectories().get(5, 3);
    for k in 0..3 {
        assert_eq!(p[k].as_f64().unwrap() as f32, q[k]);
    }
    let (_, all) = app
        .get(&format!("/v1/motions/{id}/trajectories?joints=all"))
        .await;
    assert_eq!(all["joints"].as_array().unwrap().len(), 46);

    let (s, _) = app.delete(&format!("/v1/motions/{id}")).await;
    assert_eq!(s, StatusCode::NO_CONTENT);
    let (s, e) = app.get(&format!("/v1/motions/{id}")).await;
    assert_eq!(s, StatusCode::NOT_FOUND);
    assert_eq!(e["code"], "not_found");
    assert_eq!(app.n_motions().await, 0);
}

#[tokio::test]
async fn identical_uploads_are_stored_once_and_many_files_work() {
    let app = TestApp::spawn();
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].clone();
    let (_, t2) = app.upload(&stick_parts()).await;
    let t2 = app.wait_task(t2["id"].as_str().unwrap()).await;
    assert_eq!(t2["state"], "succeeded");
    assert_eq!(t2["duplicates"][0], id);
    assert_eq!(t2["motion_ids"].as_array().unwrap().len(), 0);
    // Several motions in one request: the AMC with an extra frame-rate, and a BVH written from it.
    let m = local_stick();
    let bvh = relmo::mocap::bvh::write_bvh(&m).unwrap().into_bytes();
    let amc = std::fs::read(common::fixture("stick.amc")).unwrap();
    let trimmed = String::from_utf8(amc.clone()).unwrap();
    let cut = trimmed.rfind("\n12\n").unwrap();
    let parts = vec![
        (
            "motion",
            Some("a.amc"),
            trimmed.as_bytes()[..cut + 1].to_vec(),
        ),
        ("motion", Some("b.bvh"), bvh),
        (
            "skeleton",
            Some("stick.asf"),
            std::fs::read(common::fixture("stick.asf")).unwrap(),
        ),
        (
            "joint_map",
            None,
            std::fs::read(common::fixture("stick-bvh.jointmap.toml")).unwrap(),
        ),
    ];
    let (s, t3) = app.upload(&parts).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{t3}");
    let t3 = app.wait_task(t3["id"].as_str().unwrap()).await;
    assert_eq!(t3["motion_ids"].as_array().unwrap().len(), 2, "{t3}");
    assert_eq!(app.n_motions().await, 3);
}

#[tokio::test]
async fn bad_uploads_get_the_right_4xx_and_store_nothing() {
    let app = TestApp::spawn_with(|c| c.server.body_limit_mb = 1);
    let asf = std::fs::read(common::fixture("stick.asf")).unwrap();
    let amc = String::from_utf8(std::fs::read(common::fixture("stick.amc")).unwrap()).unwrap();

    // Garbage.
    let (s, e) = app
        .upload(&[(
            "motion",
            Some("x.bvh"),
            b"HIERARCHY\nROOT a\n{\n OFFSET 0 zero 0\n".to_vec(),
        )])
        .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{e}");
    assert_eq!(e["code"], "parse_error");
    assert_eq!(e["details"]["files"][0]["line"], 4);
    assert_eq!(e["details"]["files"][0]["file"], "x.bvh");

    // AMC without its skeleton.
    let (s, e) = app
        .upload(&[("motion", Some("stick.amc"), amc.clone().into_bytes())])
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::BAD_REQUEST, Some("missing_skeleton")),
        "{e}"
    );

    // A frame missing a bone (not the last): rejected with its line.
    let broken = amc.replacen("ltibia 50\r\n", "", 1);
    let (s, e) = app
        .upload(&[
            ("motion", Some("b.amc"), broken.into_bytes()),
            ("skeleton", Some("s.asf"), asf.clone()),
        ])
        .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{e}");
    assert!(
        e["details"]["files"][0]["message"]
            .as_str()
            .unwrap()
            .contains("ltibia"),
        "{e}"
    );

    // One bad file among good ones fails the whole request.
    let (s, _) = app
        .upload(&[
            ("motion", Some("good.amc"), amc.clone().into_bytes()),
            ("motion", Some("bad.amc"), b"1\nroot 0 0\n".to_vec()),
            ("skeleton", Some("s.asf"), asf.clone()),
        ])
        .await;
    assert_eq!(s, StatusCode::BAD_REQUEST);

    // Not multipart.
    let (s, e) = app
        .send(
            Request::post("/v1/motions")
                .header("content-type", "application/json")
                .body(Body::from("{}"))
                .unwrap(),
        )
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (
            StatusCode::UNSUPPORTED_MEDIA_TYPE,
            Some("unsupported_media_type")
        )
    );

    // Larger than the body limit (1 MiB here).
    let big = vec![b' '; 2 << 20];
    let (s, e) = app.upload(&[("motion", Some("big.bvh"), big)]).await;
    assert_eq!(s, StatusCode::PAYLOAD_TOO_LARGE, "{e}");
    assert_eq!(e["code"], "payload_too_large");

    // No motion part: a 422 from the code table (was a 500).
    let (s, e) = app.upload(&[("label", None, b"walk".to_vec())]).await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")),
        "{e}"
    );
    // Unknown field, invalid value.
    let (s, e) = app.upload(&[("motoin", Some("x.bvh"), vec![])]).await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field"))
    );
    let (s, e) = app
        .upload(&[
            ("motion", Some("stick.amc"), amc.into_bytes()),
            ("skeleton", Some("s.asf"), asf),
            ("fps", None, b"fast".to_vec()),
        ])
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field"))
    );

    assert_eq!(app.n_motions().await, 0);
    assert_eq!(
        app.get("/v1/tasks").await.1["total"],
        0,
        "no task was started"
    );
}

#[tokio::test]
async fn errors_are_json_everywhere() {
    let app = TestApp::spawn();
    let (s, e) = app.get("/v1/nowhere").await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found"))
    );
    let (s, e) = app
        .send(Request::put("/v1/motions").body(Body::empty()).unwrap())
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::METHOD_NOT_ALLOWED, Some("method_not_allowed"))
    );
    // a query parameter's value, like a JSON field's, is a 422
    let (s, e) = app.get("/v1/motions?limit=lots").await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field"))
    );
    let (s, e) = app.get("/v1/tasks/t0000000099").await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found"))
    );
    let (s, f) = app.get("/v1/features").await;
    assert_eq!(s, StatusCode::OK);
    assert_eq!(f["n_features"], 39);
    assert_eq!(f["features"][16]["id"], 17);
    assert_eq!(f["features"][16]["sub_index"], "lower");
    let (s, h) = app.get("/readyz").await;
    assert_eq!((s, h["status"].as_str()), (StatusCode::OK, Some("ready")));
}

#[tokio::test]
async fn writes_need_the_api_key_when_one_is_configured() {
    let app = TestApp::spawn_with(|c| c.server.api_key = "s3cret".into());
    let (s, e) = app.upload(&stick_parts()).await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNAUTHORIZED, Some("unauthorized"))
    );
    let (ct, body) = common::multipart(&stick_parts());
    let (s, _) = app
        .send(
            Request::post("/v1/motions")
                .header("content-type", ct)
                .header("x-api-key", "s3cret")
                .body(Body::from(body))
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::ACCEPTED);
    assert_eq!(
        app.get("/v1/motions").await.0,
        StatusCode::OK,
        "reads stay open"
    );
    // queries are POSTs that only read: no key needed (an explicit
    // progression, so the answer does not depend on the upload's task)
    let (s, q) = app
        .send(
            Request::post("/v1/queries")
                .header("content-type", "application/json")
                .body(Body::from(r#"{"progression": ["F15=1"]}"#))
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{q}");
    // and so are their pictures
    for uri in ["/v1/queries.png", "/v1/queries.svg"] {
        let (s, q) = app
            .send(
                Request::post(uri)
                    .header("content-type", "application/json")
                    .body(Body::from(r#"{"progression": ["F15=1"]}"#))
                    .unwrap(),
            )
            .await;
        assert_eq!(s, StatusCode::OK, "{uri}: {q}");
    }
    // learning a template writes: refused without the key
    let (s, e) = app
        .send(
            Request::post("/v1/templates")
                .header("content-type", "application/json")
                .body(Body::from(r#"{"name": "x", "examples": []}"#))
                .unwrap(),
        )
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNAUTHORIZED, Some("unauthorized"))
    );
}

#[tokio::test]
async fn motions_survive_reopening_the_store() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = Config::defaults();
    cfg.store.data_dir = dir.path().to_path_buf();
    let id = {
        let app = TestApp {
            engine: Engine::open(cfg.clone()).unwrap(),
            _dir: tempfile::tempdir().unwrap(),
        };
        let (_, t) = app.upload(&stick_parts()).await;
        let t = app.wait_task(t["id"].as_str().unwrap()).await;
        app.engine.shutdown().unwrap();
        t["motion_ids"][0].as_str().unwrap().to_string()
    };
    let app = TestApp {
        engine: Engine::open(cfg).unwrap(),
        _dir: dir,
    };
    let (s, m) = app.get(&format!("/v1/motions/{id}")).await;
    assert_eq!(s, StatusCode::OK, "{m}");
    assert_eq!(m["n_frames"], 12);
}

/// A real socket: the shared corpus uploaded over HTTP, features checked against golden files.
#[tokio::test]
async fn real_files_over_a_real_socket() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let app = TestApp::spawn();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let router = relmo::http::app(app.engine.clone());
    tokio::spawn(async move { axum::serve(listener, router).await.unwrap() });
    let client = reqwest::Client::new();
    let base = format!("http://{addr}");

    let squat = data.join("hdm05/squat1Reps");
    let mut form = reqwest::multipart::Form::new()
        .part(
            "skeleton",
            reqwest::multipart::Part::bytes(std::fs::read(data.join("hdm05/HDM_bd.asf")).unwrap())
                .file_name("HDM_bd.asf"),
        )
        .text("label", "squat1Reps");
    let mut names = Vec::new();
    for e in std::fs::read_dir(&squat).unwrap() {
        let p = e.unwrap().path();
        let n = p.file_name().unwrap().to_string_lossy().to_string();
        if n.starts_with("HDM_bd_") {
            form = form.part(
                "motion",
                reqwest::multipart::Part::bytes(std::fs::read(&p).unwrap()).file_name(n.clone()),
            );
            names.push(n);
        }
    }
    let res = client
        .post(format!("{base}/v1/motions"))
        .multipart(form)
        .send()
        .await
        .unwrap();
    assert_eq!(res.status().as_u16(), 202);
    let task: Value = res.json().await.unwrap();
    let task = app.wait_task(task["id"].as_str().unwrap()).await;
    assert_eq!(
        task["motion_ids"].as_array().unwrap().len(),
        names.len(),
        "{task}"
    );
    let bvh = data.join("bvh/bandai-namco-1/dataset-1_walk_normal_001.bvh");
    let form = reqwest::multipart::Form::new().part(
        "motion",
        reqwest::multipart::Part::bytes(std::fs::read(&bvh).unwrap())
            .file_name("dataset-1_walk_normal_001.bvh"),
    );
    let task: Value = client
        .post(format!("{base}/v1/motions"))
        .multipart(form)
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let task = app.wait_task(task["id"].as_str().unwrap()).await;
    let bvh_id = task["motion_ids"][0].as_str().unwrap().to_string();

    // The BVH features equal the golden file, over the wire (gzip negotiated by reqwest off; plain JSON).
    let f: Value = client
        .get(format!("{base}/v1/motions/{bvh_id}/features?format=matrix"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    let golden = std::fs::read_to_string(
        common::golden_dir(&data)
            .join("features/bvh/bandai-namco-1/dataset-1_walk_normal_001.bvh.csv"),
    )
    .unwrap();
    let want: Vec<Vec<u64>> = golden
        .lines()
        .skip(1)
        .map(|l| l.split(',').skip(1).map(|v| v.parse().unwrap()).collect())
        .collect();
    let got: Vec<Vec<u64>> = f["matrix"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_u64().unwrap())
                .collect()
        })
        .collect();
    assert_eq!(got, want);
    let page: Value = client
        .get(format!("{base}/v1/motions?limit=2"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert_eq!(page["total"].as_u64().unwrap() as usize, names.len() + 1);
    assert_eq!(page["results"].as_array().unwrap().len(), 2);
    let metrics = client
        .get(format!("{base}/metrics"))
        .send()
        .await
        .unwrap()
        .text()
        .await
        .unwrap();
    assert!(
        metrics.contains(&format!("relmo_motions {}", names.len() + 1)),
        "{metrics}"
    );
    let docs = client.get(format!("{base}/docs/")).send().await.unwrap();
    assert_eq!(docs.status().as_u16(), 200);
    let spec: Value = client
        .get(format!("{base}/openapi.json"))
        .send()
        .await
        .unwrap()
        .json()
        .await
        .unwrap();
    assert!(spec["paths"]["/v1/motions"]["post"].is_object());
}

/// Queries over HTTP find the example itself, agree with a brute-force scan of
/// the stored segments, and answer bad queries with 4xx.
#[tokio::test]
async fn queries_by_example_and_by_progression() {
    let app = TestApp::spawn();
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].as_str().unwrap().to_string();
    let post = |body: Value| {
        Request::post("/v1/queries")
            .header("content-type", "application/json")
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    // The whole motion as its own example: found, covering all its frames.
    let (s, r) = app
        .send(post(
            serde_json::json!({"example": {"motion_id": id}, "mode": "adaptive"}),
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert!(
        r["hits"]
            .as_array()
            .unwrap()
            .iter()
            .any(|h| h["motion_id"] == id.as_str() && h["start_frame"] == 0),
        "{r}"
    );
    assert!(r["took_us"].is_u64());
    // An explicit progression: each hit really has the asked bits at its start.
    let (_, seg) = app.get(&format!("/v1/motions/{id}/segments")).await;
    assert_eq!(seg["sub_indices"].as_array().unwrap().len(), 3);
    let (_, f) = app.get(&format!("/v1/motions/{id}/features?rate=30")).await;
    let row0 = f["rows"][0].as_u64().unwrap();
    let want = if row0 >> 16 & 1 == 1 { 1 } else { 0 };
    let (s, r) = app
        .send(post(
            serde_json::json!({"progression": [format!("F17={want}")], "mode": "fuzzy"}),
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert!(r["n_hits"].as_u64().unwrap() >= 1, "{r}");
    let rows: Vec<u64> = f["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    for h in r["hits"].as_array().unwrap() {
        let t30 = h["start_frame"].as_u64().unwrap() as usize / 4;
        assert_eq!(rows[t30] >> 16 & 1, want, "{h}");
    }
    // Bad queries.
    for (body, code) in [
        (serde_json::json!({"mode": "adaptive"}), "invalid_field"),
        (
            serde_json::json!({"example": {"motion_id": id}, "mode": "sideways"}),
            "invalid_field",
        ),
        (
            serde_json::json!({"example": {"motion_id": id}, "features": [99]}),
            "invalid_field",
        ),
        (
            serde_json::json!({"example": {"motion_id": id, "from_frame": 50, "to_frame": 10}}),
            "invalid_field",
        ),
        (
            serde_json::json!({"example": {"motion_id": id}, "mode": "adaptive", "mismatches": 1}),
            "invalid_field",
        ),
        (
            serde_json::json!({"example": {"motion_id": id}, "colour": "blue"}),
            "invalid_field",
        ),
    ] {
        let (s, e) = app.send(post(body.clone())).await;
        assert!(s.is_client_error(), "{body}: {s} {e}");
        assert_eq!(e["code"], code, "{body}: {e}");
    }
    let (s, e) = app
        .send(post(
            serde_json::json!({"example": {"motion_id": "m-nope"}}),
        ))
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found"))
    );
    let (s, e) = app
        .send(
            Request::post("/v1/queries")
                .header("content-type", "application/json")
                .body(Body::from("{not json"))
                .unwrap(),
        )
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::BAD_REQUEST, Some("invalid_json"))
    );
    // Deleting the motion removes it from the index.
    app.delete(&format!("/v1/motions/{id}")).await;
    let (_, r) = app
        .send(post(
            serde_json::json!({"progression": [format!("F17={want}")], "mode": "fuzzy"}),
        ))
        .await;
    assert_eq!(r["n_hits"], 0, "{r}");
}

/// Templates over HTTP: learn from one clip, find it with cost 0, classify,
/// annotate, edit, retrieve, delete.
#[tokio::test]
async fn templates_learn_annotate_classify_retrieve() {
    let app = TestApp::spawn();
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].as_str().unwrap().to_string();
    let post = |uri: &str, body: Value| {
        Request::post(uri)
            .header("content-type", "application/json")
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    let (s, tpl) = app
        .send(post(
            "/v1/templates",
            serde_json::json!({"name": "stick", "examples": [{"motion_id": id}]}),
        ))
        .await;
    assert_eq!(s, StatusCode::CREATED, "{tpl}");
    let tid = tpl["id"].as_str().unwrap().to_string();
    assert_eq!(tpl["template"]["fps"], 30.0);
    // Uncalibrated (one example, no negatives): its own τ is the fixed 0.1.
    assert_eq!(tpl["tau"], 0.1, "{tpl}");
    assert!(tpl["calibration_reason"].is_string(), "{tpl}");
    // no negatives: not calibrated, and the answer says why
    assert_eq!(tpl["template"]["calibration"], Value::Null, "{tpl}");
    assert!(
        tpl["calibration_reason"]
            .as_str()
            .unwrap()
            .contains("no negatives"),
        "{tpl}"
    );
    assert_eq!(
        tpl["template"]["matrix"].as_array().unwrap().len(),
        3,
        "12 frames at 120 Hz = 3 columns"
    );

    let (s, c) = app
        .send(post(
            "/v1/classifications",
            serde_json::json!({"motion_id": id}),
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{c}");
    assert_eq!(c["ranking"][0]["label"], "stick");
    assert_eq!(
        c["ranking"][0]["cost"], 0.0,
        "a template learnt from one clip matches it exactly"
    );
    assert_eq!(c["label"], "stick", "{c}");
    assert_eq!(c["ranking"][0]["tau"], 0.1, "uncalibrated: the fixed τ");
    // open set: the last frames alone do not reach a zero threshold
    let (s, c) = app
        .send(post(
            "/v1/classifications",
            serde_json::json!({"motion_id": id, "from_frame": 6, "tau": 0.0}),
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{c}");
    assert!(c["ranking"][0]["cost"].as_f64().unwrap() > 0.0, "{c}");
    assert_eq!(c["label"], Value::Null, "{c}");
    assert_eq!(c["ranking"].as_array().unwrap().len(), 1, "{c}");

    let (s, a) = app
        .send(post(
            "/v1/annotations",
            serde_json::json!({"motion_id": id, "tau": 0.1}),
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{a}");
    assert_eq!(a["curves"]["stick"].as_array().unwrap().len(), 3);
    // The curves' rate is named as theirs, never a bare `fps` that a client
    // could take for the motion's.
    assert_eq!(a["curve_fps"], 30.0, "{a}");
    assert!(a.get("fps").is_none(), "{a}");
    assert!(
        a["hits"]
            .as_array()
            .unwrap()
            .iter()
            .any(|h| h["cost"] == 0.0 && h["start_frame"] == 0),
        "{a}"
    );
    // frames at the motion's native 120 Hz, seconds beside them, the 30 Hz
    // frames of the curves too
    for h in a["hits"].as_array().unwrap() {
        let (s30, e30) = (
            h["start_frame_30"].as_u64().unwrap(),
            h["end_frame_30"].as_u64().unwrap(),
        );
        let (s, e) = (
            h["start_frame"].as_u64().unwrap(),
            h["end_frame"].as_u64().unwrap(),
        );
        assert_eq!(s, 4 * s30, "{h}");
        assert_eq!(e, (4 * e30 + 3).min(11), "{h}");
        assert_eq!(h["start_s"].as_f64().unwrap(), s as f64 / 120.0, "{h}");
        assert_eq!(h["end_s"].as_f64().unwrap(), (e + 1) as f64 / 120.0, "{h}");
    }
    assert_eq!(a["taus"]["stick"], 0.1, "{a}");
    assert_eq!(a["competitive"], true, "{a}");

    let (s, r) = app
        .send(post(
            &format!("/v1/templates/{tid}/retrieve"),
            serde_json::json!({"tau": 0.05}),
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert_eq!(r["hits"][0]["motion_id"], id.as_str());
    assert_eq!(r["cells_computed"], r["cells_total"]);
    // keyframe pre-selection (§7.6) finds the same best hit, never with
    // more work than the full DP; an unknown strategy is refused
    let (s, k) = app
        .send(post(
            &format!("/v1/templates/{tid}/retrieve"),
            serde_json::json!({"tau": 0.05, "preselect": "keyframes"}),
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{k}");
    assert_eq!(k["hits"][0], r["hits"][0], "{k}");
    assert!(k["cells_computed"].as_u64().unwrap() <= k["cells_total"].as_u64().unwrap());
    assert_eq!(k["cells_total"], r["cells_total"]);
    let (s, e) = app
        .send(post(
            &format!("/v1/templates/{tid}/retrieve"),
            serde_json::json!({"preselect": "guess"}),
        ))
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")),
        "{e}"
    );

    // Edit: a bad matrix is refused, a rename is kept.
    let bad = serde_json::json!({"template": {"name": "x", "features": [1], "fps": 30.0, "matrix": [[2.0]], "weights": [1.0]}});
    let (s, e) = app
        .send(
            Request::put(format!("/v1/templates/{tid}"))
                .header("content-type", "application/json")
                .body(Body::from(bad.to_string()))
                .unwrap(),
        )
        .await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")),
        "{e}"
    );
    let (s, e) = app
        .send(
            Request::put(format!("/v1/templates/{tid}"))
                .header("content-type", "application/json")
                .body(Body::from(r#"{"name":"renamed","delta":0.2}"#))
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{e}");
    assert_eq!(
        app.get(&format!("/v1/templates/{tid}")).await.1["name"],
        "renamed"
    );
    let (s, e) = app.send(post("/v1/templates", serde_json::json!({"name": "x", "examples": [{"motion_id": id, "from_frame": 9, "to_frame": 3}]}))).await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field"))
    );
    assert_eq!(
        app.delete(&format!("/v1/templates/{tid}")).await.0,
        StatusCode::NO_CONTENT
    );
    let (s, e) = app
        .send(post(
            "/v1/classifications",
            serde_json::json!({"motion_id": id}),
        ))
        .await;
    // no templates left: no class matches (an answer, not an error that
    // depends on the store's state)
    assert_eq!(s, StatusCode::OK, "{e}");
    assert_eq!(e["label"], Value::Null, "{e}");
    assert_eq!(e["ranking"], serde_json::json!([]), "{e}");
}

/// Real HDM05 clips: templates learnt from two actors classify the third
/// actor's clips mostly right (the library's leave-one-actor-out evaluation
/// gets 64/66 over 11 classes; here 4 classes, 8 test clips, a floor of 7).
#[tokio::test]
async fn real_templates_classify_a_held_out_actor() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let app = TestApp::spawn();
    let classes = [
        "squat1Reps",
        "kickLFront1Reps",
        "rotateArmsBothBackward1Reps",
        "lieDownFloor",
    ];
    let mut ids: std::collections::BTreeMap<(String, String), Vec<String>> = Default::default();
    for actor in ["bd", "bk", "dg"] {
        let asf = std::fs::read(data.join(format!("hdm05/HDM_{actor}.asf"))).unwrap();
        for class in classes {
            let mut parts = vec![
                ("skeleton", Some("s.asf"), asf.clone()),
                ("label", None, class.as_bytes().to_vec()),
            ];
            let mut names = Vec::new();
            for e in std::fs::read_dir(data.join("hdm05").join(class)).unwrap() {
                let p = e.unwrap().path();
                let n = p.file_name().unwrap().to_string_lossy().to_string();
                if n.starts_with(&format!("HDM_{actor}_")) {
                    names.push(n);
                    parts.push(("motion", None, std::fs::read(&p).unwrap()));
                }
            }
            // Multipart file names: give each motion its name.
            let named: Vec<(&str, Option<&str>, Vec<u8>)> = parts
                .iter()
                .scan(0usize, |k, (f, n, b)| {
                    let name = if *f == "motion" {
                        *k += 1;
                        Some(names[*k - 1].as_str())
                    } else {
                        *n
                    };
                    Some((*f, name, b.clone()))
                })
                .collect();
            let (s, t) = app.upload(&named).await;
            assert_eq!(s, StatusCode::ACCEPTED, "{t}");
            let t = app.wait_task(t["id"].as_str().unwrap()).await;
            let v = t["motion_ids"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_str().unwrap().to_string())
                .collect();
            ids.insert((actor.to_string(), class.to_string()), v);
        }
    }
    let post = |uri: &str, body: Value| {
        Request::post(uri)
            .header("content-type", "application/json")
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    for class in classes {
        let examples: Vec<Value> = ["bd", "bk"]
            .iter()
            .flat_map(|a| {
                ids[&(a.to_string(), class.to_string())]
                    .iter()
                    .map(|m| serde_json::json!({"motion_id": m}))
            })
            .collect();
        let (s, t) = app
            .send(post(
                "/v1/templates",
                serde_json::json!({"name": class, "examples": examples}),
            ))
            .await;
        assert_eq!(s, StatusCode::CREATED, "{t}");
    }
    let mut right = 0;
    let mut total = 0;
    for class in classes {
        for m in &ids[&("dg".to_string(), class.to_string())] {
            let (_, c) = app
                .send(post(
                    "/v1/classifications",
                    serde_json::json!({"motion_id": m}),
                ))
                .await;
            total += 1;
            if c["ranking"][0]["label"] == class {
                right += 1;
            }
        }
    }
    assert_eq!(total, 8);
    assert!(
        right >= 7,
        "only {right} of {total} held-out clips classified right"
    );
}

/// `reindex` recomputes every feature matrix from the stored files: a
/// corrupted matrix comes back equal to the original.
#[tokio::test]
async fn reindex_rebuilds_derived_data_from_the_files() {
    let app = TestApp::spawn();
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].as_str().unwrap().to_string();
    let before = app.get(&format!("/v1/motions/{id}/features")).await.1;
    let good = app.engine.store().features(&id).unwrap().unwrap();
    let mut f = good.clone();
    f.rows.iter_mut().for_each(|r| *r = 0);
    app.engine.store().put_features(&id, &f).unwrap();
    assert_ne!(app.engine.store().features(&id).unwrap().unwrap(), good);
    let e = app.engine.clone();
    let r = tokio::task::spawn_blocking(move || e.reindex())
        .await
        .unwrap()
        .unwrap();
    assert_eq!((r.motions, r.frames), (1, 12));
    assert_eq!(app.engine.store().features(&id).unwrap().unwrap(), good);
    assert_eq!(
        app.get(&format!("/v1/motions/{id}/features")).await.1,
        before
    );
}

/// Queries keep answering, correctly, while uploads are being ingested.
#[tokio::test]
async fn concurrent_queries_during_ingest() {
    let app = Arc::new(TestApp::spawn());
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].as_str().unwrap().to_string();
    // Eight BVH copies of the stick motion at units 0.01·2^k m: distinct
    // uploads whose features are bit-identical (power-of-two scaling is exact,
    // and the features are scale-free), ingested while 40 queries run.
    let uploader = {
        let app = app.clone();
        tokio::spawn(async move { distinct_sticks(&app, 8).await.1 })
    };
    let mut queriers = Vec::new();
    for _ in 0..4 {
        let app = app.clone();
        let id = id.clone();
        queriers.push(tokio::spawn(async move {
            for _ in 0..10 {
                let body = serde_json::json!({"example": {"motion_id": id}, "mode": "adaptive"})
                    .to_string();
                let (s, r) = app
                    .send(
                        Request::post("/v1/queries")
                            .header("content-type", "application/json")
                            .body(Body::from(body))
                            .unwrap(),
                    )
                    .await;
                assert_eq!(s, StatusCode::OK, "{r}");
                assert!(
                    r["hits"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|h| h["motion_id"] == id.as_str()),
                    "{r}"
                );
            }
        }));
    }
    let copies = uploader.await.unwrap();
    for q in queriers {
        q.await.unwrap();
    }
    assert_eq!(app.n_motions().await, 9);
    // After the ingest, the first copy as example finds all eight copies.
    let body =
        serde_json::json!({"example": {"motion_id": copies[0]}, "mode": "adaptive", "limit": 100})
            .to_string();
    let (_, r) = app
        .send(
            Request::post("/v1/queries")
                .header("content-type", "application/json")
                .body(Body::from(body))
                .unwrap(),
        )
        .await;
    let found: std::collections::BTreeSet<&str> = r["hits"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| h["motion_id"].as_str().unwrap())
        .collect();
    for c in &copies {
        assert!(found.contains(c.as_str()), "copy {c} not found: {r}");
    }
}

/// What the schema refuses, the server refuses, each with its own message
/// (issue 17): unknown fields inside `examples[]`, frames and seconds for
/// one bound, negative times, reversed and too-long ranges, τ < 0, a curve
/// step of 0, a limit of 0, a value outside an enum. And seconds are taken
/// where frames are.
#[tokio::test]
async fn requests_the_schema_refuses_are_refused_with_their_reason() {
    let app = TestApp::spawn();
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].as_str().unwrap().to_string();
    let post = |uri: &str, body: Value| {
        Request::post(uri)
            .header("content-type", "application/json")
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    let refused = |(s, e): (StatusCode, Value), says: &str| {
        assert_eq!(
            (s, e["code"].as_str()),
            (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")),
            "{e}"
        );
        let m = e["message"].as_str().unwrap();
        assert!(m.contains(says), "{says:?} not in {m:?}");
    };
    use serde_json::json;
    // a misspelt field inside an example is not dropped, and so on
    for (uri, body, says) in [
        (
            "/v1/templates".to_string(),
            json!({"name": "s", "examples": [{"motion_id": id, "form_s": 0.01}]}),
            "form_s",
        ),
        (
            "/v1/templates".to_string(),
            json!({"name": "s", "examples": [{"motion_id": id, "from_frame": 1, "from_s": 0.01}]}),
            "not both",
        ),
        (
            "/v1/classifications".to_string(),
            json!({"motion_id": id, "from_frame": 8, "to_frame": 3}),
            "reversed",
        ),
        (
            "/v1/classifications".to_string(),
            json!({"motion_id": id, "to_frame": 12}),
            "beyond",
        ),
        (
            "/v1/classifications".to_string(),
            json!({"motion_id": id, "bogus": 1}),
            "bogus",
        ),
        (
            "/v1/queries".to_string(),
            json!({"example": {"motion_id": id, "from_s": -0.5}}),
            "not a time",
        ),
    ] {
        refused(app.send(post(&uri, body)).await, says);
    }
    // seconds select the frames they cover: 12 frames at 120 Hz, the
    // template of frames 0..=5 is 2 columns at 30 Hz
    let (s, tpl) = app
        .send(post(
            "/v1/templates",
            json!({"name": "half", "examples": [{"motion_id": id, "to_s": 0.05}]}),
        ))
        .await;
    assert_eq!(s, StatusCode::CREATED, "{tpl}");
    assert_eq!(tpl["examples"][0]["to_s"], 0.05, "{tpl}");
    assert_eq!(
        tpl["template"]["matrix"].as_array().unwrap().len(),
        2,
        "{tpl}"
    );
    let retrieve = format!("/v1/templates/{}/retrieve", tpl["id"].as_str().unwrap());
    for (uri, body, says) in [
        (
            "/v1/annotations".to_string(),
            json!({"motion_id": id, "tau": -1.0}),
            "tau -1",
        ),
        (
            "/v1/annotations".to_string(),
            json!({"motion_id": id, "curve_step": 0}),
            "curve_step 0",
        ),
        (
            "/v1/annotations.png".to_string(),
            json!({"motion_id": id, "tau": -1.0}),
            "tau -1",
        ),
        (retrieve.clone(), json!({"limit": 0}), "limit 0"),
        (
            retrieve.clone(),
            json!({"preselect": "keyframe"}),
            "keyframe",
        ),
        (
            "/v1/templates".to_string(),
            json!({"name": "s", "examples": [{"motion_id": id}], "negatives": "all"}),
            "all",
        ),
    ] {
        refused(app.send(post(&uri, body)).await, says);
    }
}

/// `GET /v1/features` is structured data (no Rust debug text), and it says
/// what `config/features/table1.toml` says, read here as plain TOML: each
/// feature's test, thresholds, unit, joints by role and window.
#[tokio::test]
async fn the_feature_set_is_structured_as_its_file_says() {
    let app = TestApp::spawn();
    let (s, f) = app.get("/v1/features").await;
    assert_eq!(s, StatusCode::OK);
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/config/features/table1.toml"
    ))
    .unwrap();
    let file: toml::Value = toml::from_str(&text).unwrap();
    let defs = file["feature"].as_array().unwrap();
    assert_eq!(defs.len(), 39);
    let body = f.to_string();
    for debug in ["Gt(", "Within(", "Body {", "Plane {"] {
        assert!(!body.contains(debug), "{debug} in {body}");
    }
    let num = |v: &toml::Value| v.as_float().or(v.as_integer().map(|i| i as f64)).unwrap();
    for d in defs {
        let id = d["id"].as_integer().unwrap();
        let v = f["features"]
            .as_array()
            .unwrap()
            .iter()
            .find(|v| v["id"] == id)
            .unwrap_or_else(|| panic!("F{id} missing"));
        assert_eq!(v["unit"], d["unit"].as_str().unwrap(), "F{id}");
        assert_eq!(v["kind"], d["kind"].as_str().unwrap(), "F{id}");
        let op = match d["test"].as_str().unwrap() {
            ">" => "gt",
            ">=" => "ge",
            "<" => "lt",
            "<=" => "le",
            "in" => "within",
            t => panic!("F{id}: test {t}"),
        };
        for key in ["on", "stay"] {
            let test = &v[key];
            assert_eq!(test["op"], op, "F{id} {key}");
            match d[key].as_array() {
                Some(range) => {
                    assert_eq!(test["low"].as_f64().unwrap(), num(&range[0]), "F{id}");
                    assert_eq!(test["high"].as_f64().unwrap(), num(&range[1]), "F{id}");
                    assert_eq!(test["threshold"], Value::Null);
                }
                None => assert_eq!(test["threshold"].as_f64().unwrap(), num(&d[key]), "F{id}"),
            }
        }
        let q = &v["quantity"];
        for role in [
            "plane", "point", "origin", "joints", "normal", "segment", "joint",
        ] {
            let Some(want) = d.get(role) else { continue };
            let want: Vec<&str> = match want.as_array() {
                Some(a) => a.iter().map(|j| j.as_str().unwrap()).collect(),
                None => vec![want.as_str().unwrap()],
            };
            let got: Vec<&str> = q["joints"][role]
                .as_array()
                .unwrap_or_else(|| panic!("F{id}: no {role} in {q}"))
                .iter()
                .map(|j| j.as_str().unwrap())
                .collect();
            assert_eq!(got, want, "F{id} {role}");
        }
        match d.get("window_ms") {
            Some(w) => assert_eq!(q["window_ms"].as_f64().unwrap(), num(w), "F{id}"),
            None => assert_eq!(q["window_ms"], Value::Null, "F{id}"),
        }
    }
}

/// `n` distinct uploads of the stick motion (BVH copies at units
/// 0.01·2^k m, with bit-identical features), one after the other, each its
/// own task: their task ids and motion ids, in upload order.
async fn distinct_sticks(app: &TestApp, n: i32) -> (Vec<String>, Vec<String>) {
    let bvh = relmo::mocap::bvh::write_bvh(&local_stick())
        .unwrap()
        .into_bytes();
    let map = std::fs::read(common::fixture("stick-bvh.jointmap.toml")).unwrap();
    let (mut tasks, mut motions) = (Vec::new(), Vec::new());
    for k in 0..n {
        let parts = vec![
            ("motion", Some("stick.bvh"), bvh.clone()),
            ("joint_map", None, map.clone()),
            (
                "unit",
                None,
                format!("{}", 0.01 * f64::powi(2.0, k)).into_bytes(),
            ),
        ];
        let (s, t) = app.upload(&parts).await;
        assert_eq!(s, StatusCode::ACCEPTED, "{t}");
        let t = app.wait_task(t["id"].as_str().unwrap()).await;
        assert_eq!(t["state"], "succeeded", "{t}");
        tasks.push(t["id"].as_str().unwrap().to_string());
        motions.push(t["motion_ids"][0].as_str().unwrap().to_string());
    }
    (tasks, motions)
}

fn ids_of(page: &Value) -> Vec<String> {
    page["results"]
        .as_array()
        .unwrap_or_else(|| panic!("not a page: {page}"))
        .iter()
        .map(|r| r["id"].as_str().unwrap().to_string())
        .collect()
}

/// Every list answers `{results, offset, limit, total}`, honours `offset`
/// and `limit` (default 50, 1 to 1000, else 422 `invalid_field`), in its
/// documented order.
#[tokio::test]
async fn every_list_answers_one_paged_shape() {
    let app = TestApp::spawn();
    let (tasks, motions) = distinct_sticks(&app, 3).await;
    let (_, t) = app.upload(&stick_parts()).await;
    let amc = app.wait_task(t["id"].as_str().unwrap()).await;
    let amc_id = amc["motion_ids"][0].as_str().unwrap().to_string();
    let tasks: Vec<String> = tasks
        .into_iter()
        .chain([amc["id"].as_str().unwrap().to_string()])
        .collect();
    // three templates: two named "a" (different examples), one "b", learnt b, a, a
    let mut learnt = Vec::new();
    for (name, to) in [("b", None), ("a", Some(7)), ("a", None)] {
        let body =
            serde_json::json!({"name": name, "examples": [{"motion_id": amc_id, "to_frame": to}]});
        let (s, t) = app
            .send(json_request("POST", "/v1/templates", &body.to_string()))
            .await;
        assert_eq!(s, StatusCode::CREATED, "{t}");
        learnt.push((name, t["id"].as_str().unwrap().to_string()));
    }

    // Tasks: newest first, offset honoured.
    let newest_first: Vec<String> = tasks.iter().rev().cloned().collect();
    let (s, all) = app.get("/v1/tasks").await;
    assert_eq!(s, StatusCode::OK, "{all}");
    assert_eq!(
        (
            all["offset"].as_u64(),
            all["limit"].as_u64(),
            all["total"].as_u64()
        ),
        (Some(0), Some(50), Some(4))
    );
    assert_eq!(ids_of(&all), newest_first);
    let (_, p) = app.get("/v1/tasks?offset=1&limit=2").await;
    assert_eq!(ids_of(&p), newest_first[1..3]);
    assert_eq!(
        (
            p["offset"].as_u64(),
            p["limit"].as_u64(),
            p["total"].as_u64()
        ),
        (Some(1), Some(2), Some(4))
    );
    let (_, p) = app.get("/v1/tasks?offset=3&limit=2").await;
    assert_eq!(ids_of(&p), newest_first[3..]);
    assert_eq!(
        ids_of(&app.get("/v1/tasks?offset=9").await.1),
        Vec::<String>::new()
    );

    // Motions: id order.
    let mut by_id: Vec<String> = motions.iter().cloned().chain([amc_id.clone()]).collect();
    by_id.sort();
    let (_, p) = app.get("/v1/motions?offset=1&limit=2").await;
    assert_eq!(ids_of(&p), by_id[1..3]);
    assert_eq!(
        (p["limit"].as_u64(), p["total"].as_u64()),
        (Some(2), Some(4))
    );

    // Templates: by name, then id.
    let mut by_name: Vec<(&str, String)> = learnt.clone();
    by_name.sort();
    let by_name: Vec<String> = by_name.into_iter().map(|(_, id)| id).collect();
    let (_, all) = app.get("/v1/templates").await;
    assert_eq!(ids_of(&all), by_name);
    assert_eq!(
        (
            all["offset"].as_u64(),
            all["limit"].as_u64(),
            all["total"].as_u64()
        ),
        (Some(0), Some(50), Some(3))
    );
    let (_, p) = app.get("/v1/templates?offset=1&limit=1").await;
    assert_eq!(ids_of(&p), by_name[1..2]);
    assert_eq!(p["total"], 3);

    // Skeletons: the one ASF.
    let (_, p) = app.get("/v1/skeletons?limit=1000").await;
    assert_eq!(
        (p["limit"].as_u64(), p["total"].as_u64()),
        (Some(1000), Some(1)),
        "{p}"
    );

    // Bounds: 1 to 1000, on every list.
    for list in ["/v1/motions", "/v1/tasks", "/v1/templates", "/v1/skeletons"] {
        for bad in ["0", "1001"] {
            let (s, e) = app.get(&format!("{list}?limit={bad}")).await;
            assert_eq!(
                (s, e["code"].as_str()),
                (StatusCode::UNPROCESSABLE_ENTITY, Some("invalid_field")),
                "{list}?limit={bad}: {e}"
            );
        }
        let (s, p) = app.get(&format!("{list}?limit=1")).await;
        assert_eq!(s, StatusCode::OK, "{list}: {p}");
        assert_eq!(p["results"].as_array().unwrap().len(), 1, "{list}: {p}");
    }
}

/// 201 and 202 answers say where the new resource is.
#[tokio::test]
async fn created_and_accepted_answers_have_a_location() {
    let app = TestApp::spawn();
    let (ct, body) = common::multipart(&stick_parts());
    let (s, h, task) = app
        .send_with_headers(
            Request::post("/v1/motions")
                .header("content-type", ct)
                .body(Body::from(body))
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::ACCEPTED, "{task}");
    let at = h
        .get("location")
        .expect("a Location header")
        .to_str()
        .unwrap();
    assert_eq!(at, format!("/v1/tasks/{}", task["id"].as_str().unwrap()));
    let task = app.wait_task(task["id"].as_str().unwrap()).await;
    assert_eq!(app.get(at).await.1["id"], task["id"]);
    let id = task["motion_ids"][0].as_str().unwrap();

    let body = serde_json::json!({"name": "stick", "examples": [{"motion_id": id}]});
    let (s, h, tpl) = app
        .send_with_headers(json_request("POST", "/v1/templates", &body.to_string()))
        .await;
    assert_eq!(s, StatusCode::CREATED, "{tpl}");
    let at = h
        .get("location")
        .expect("a Location header")
        .to_str()
        .unwrap();
    assert_eq!(at, format!("/v1/templates/{}", tpl["id"].as_str().unwrap()));
    let (s, got) = app.get(at).await;
    assert_eq!((s, &got), (StatusCode::OK, &tpl));
}

/// The stored ASF skeletons, listed and one by one, with what a user
/// needs to upload AMC files against them.
#[tokio::test]
async fn stored_skeletons_are_listed_and_read() {
    let app = TestApp::spawn();
    let (s, p) = app.get("/v1/skeletons").await;
    assert_eq!((s, p["total"].as_u64()), (StatusCode::OK, Some(0)), "{p}");
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let m = app
        .get(&format!(
            "/v1/motions/{}",
            t["motion_ids"][0].as_str().unwrap()
        ))
        .await
        .1;
    let sid = m["skeleton_id"]
        .as_str()
        .expect("an AMC motion has a skeleton");
    let (_, p) = app.get("/v1/skeletons").await;
    assert_eq!(p["total"], 1, "{p}");
    let sk = &p["results"][0];
    assert_eq!(sk["id"], sid);
    assert_eq!(sk["name"], m["skeleton_name"]);
    assert_eq!(sk["format"], "asf");
    assert_eq!(sk["file_name"], "stick.asf");
    assert_eq!(sk["n_motions"], 1);
    assert_eq!(sk["n_standard_joints"], 22);
    assert_eq!(sk["missing_standard_joints"], serde_json::json!([]));
    let local = relmo::mocap::io::load_files(
        &common::fixture("stick.amc"),
        Some(&common::fixture("stick.asf")),
        &Default::default(),
    )
    .unwrap()
    .value;
    assert_eq!(sk["n_joints"], local.skeleton().joints.len());
    assert!(sk["created_at"].as_u64().unwrap() > 0);
    assert!(sk.get("blob").is_none(), "no storage details: {sk}");
    let (s, one) = app.get(&format!("/v1/skeletons/{sid}")).await;
    assert_eq!((s, &one), (StatusCode::OK, sk));
    let (s, e) = app.get("/v1/skeletons/nope").await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found"))
    );
    // Its motion deleted, the skeleton stays, used by none.
    app.delete(&format!("/v1/motions/{}", m["id"].as_str().unwrap()))
        .await;
    assert_eq!(
        app.get(&format!("/v1/skeletons/{sid}")).await.1["n_motions"],
        0
    );
}

/// The segments of a motion at the native rate, with the 30 Hz frames
/// (`*_30`) and seconds beside: contiguous, covering the motion, each code
/// the 30 Hz feature vector of its frames.
#[tokio::test]
async fn segments_give_native_and_30_hz_frames() {
    let app = TestApp::spawn();
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].as_str().unwrap();
    let (s, seg) = app.get(&format!("/v1/motions/{id}/segments")).await;
    assert_eq!(s, StatusCode::OK, "{seg}");
    // 12 frames at 120 Hz: decimation step 4, 3 frames at 30 Hz.
    assert_eq!(
        (seg["fps"].as_f64(), seg["n_frames"].as_u64()),
        (Some(120.0), Some(12))
    );
    assert_eq!(
        (seg["fps_30"].as_f64(), seg["n_frames_30"].as_u64()),
        (Some(30.0), Some(3))
    );
    let f30 = app
        .get(&format!("/v1/motions/{id}/features?rate=30"))
        .await
        .1;
    let rows: Vec<u64> = f30["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r.as_u64().unwrap())
        .collect();
    assert_eq!(rows.len(), 3);
    for sub in seg["sub_indices"].as_array().unwrap() {
        let features: Vec<u64> = sub["features"]
            .as_array()
            .unwrap()
            .iter()
            .map(|f| f.as_u64().unwrap())
            .collect();
        let (mut next, mut next_30) = (0u64, 0u64);
        for g in sub["segments"].as_array().unwrap() {
            let n = |k: &str| g[k].as_u64().unwrap_or_else(|| panic!("{k} in {g}"));
            assert_eq!(
                (n("start_frame"), n("start_frame_30")),
                (next, next_30),
                "{g}"
            );
            assert_eq!(n("start_frame"), 4 * n("start_frame_30"), "{g}");
            assert_eq!(n("end_frame"), (4 * n("end_frame_30") + 3).min(11), "{g}");
            assert_eq!(
                g["start_s"].as_f64().unwrap(),
                n("start_frame") as f64 / 120.0
            );
            assert_eq!(
                g["end_s"].as_f64().unwrap(),
                (n("end_frame") + 1) as f64 / 120.0
            );
            for t in n("start_frame_30")..=n("end_frame_30") {
                let code = features.iter().enumerate().fold(0u64, |c, (i, f)| {
                    c | ((rows[t as usize] >> (f - 1)) & 1) << i
                });
                assert_eq!(n("code"), code, "30 Hz frame {t} of {g}");
            }
            (next, next_30) = (n("end_frame") + 1, n("end_frame_30") + 1);
        }
        assert_eq!((next, next_30), (12, 3), "{sub}");
    }
}

/// `PATCH /v1/motions/{id}` renames and relabels durably: label filters and
/// query hits see it at once, a restart and a rebuild from the stored files
/// keep it; bad bodies are refused.
#[tokio::test]
async fn a_patched_label_and_name_survive_restart_and_rebuild() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = Config::defaults();
    cfg.store.data_dir = dir.path().to_path_buf();
    let open = |cfg: &Config| TestApp {
        engine: Engine::open(cfg.clone()).unwrap(),
        _dir: tempfile::tempdir().unwrap(),
    };
    let app = open(&cfg);
    let (_, t) = app.upload(&stick_parts()).await;
    let t = app.wait_task(t["id"].as_str().unwrap()).await;
    let id = t["motion_ids"][0].as_str().unwrap().to_string();
    let uri = format!("/v1/motions/{id}");
    let (s, m) = app
        .patch(&uri, r#"{"label": " jump ", "name": "first jump"}"#)
        .await;
    assert_eq!(s, StatusCode::OK, "{m}");
    assert_eq!(
        (m["label"].as_str(), m["name"].as_str()),
        (Some("jump"), Some("first jump"))
    );
    assert_eq!(app.get(&uri).await.1, m);
    assert_eq!(
        ids_of(&app.get("/v1/motions?label=jump").await.1),
        std::slice::from_ref(&id)
    );
    assert_eq!(app.get("/v1/motions?label=synthetic").await.1["total"], 0);
    // Query hits carry the new name.
    let q = serde_json::json!({"example": {"motion_id": id}, "mode": "fuzzy"});
    let (s, r) = app
        .send(json_request("POST", "/v1/queries", &q.to_string()))
        .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    assert_eq!(r["hits"][0]["name"], "first jump", "{r}");
    // Refused, changing nothing.
    for (body, status, code) in [
        (
            r#"{"name": ""}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_field",
        ),
        (
            r#"{"name": "   "}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_field",
        ),
        (
            r#"{"name": null}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_field",
        ),
        (
            r#"{"label": ""}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_field",
        ),
        (
            r#"{"lable": "x"}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_field",
        ),
        (
            r#"{"label": 3}"#,
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_field",
        ),
    ] {
        let (s, e) = app.patch(&uri, body).await;
        assert_eq!((s, e["code"].as_str()), (status, Some(code)), "{body}: {e}");
    }
    let long = format!(r#"{{"name": "{}"}}"#, "n".repeat(1025));
    assert_eq!(
        app.patch(&uri, &long).await.0,
        StatusCode::UNPROCESSABLE_ENTITY
    );
    let (s, e) = app.patch("/v1/motions/m-none", r#"{"name": "x"}"#).await;
    assert_eq!(
        (s, e["code"].as_str()),
        (StatusCode::NOT_FOUND, Some("not_found"))
    );
    assert_eq!(app.get(&uri).await.1, m, "a refused patch changes nothing");
    // `{}` changes nothing; `null` removes the label.
    assert_eq!(app.patch(&uri, "{}").await.1, m);
    let (_, m) = app.patch(&uri, r#"{"label": null}"#).await;
    assert_eq!(
        (m["label"].clone(), m["name"].as_str()),
        (Value::Null, Some("first jump"))
    );
    let (s, m) = app.patch(&uri, r#"{"label": "hop"}"#).await;
    assert_eq!(s, StatusCode::OK, "{m}");

    // A restart keeps it.
    app.engine.shutdown().unwrap();
    drop(app);
    let app = open(&cfg);
    assert_eq!(app.get(&uri).await.1, m);
    assert_eq!(
        ids_of(&app.get("/v1/motions?label=hop").await.1),
        std::slice::from_ref(&id)
    );
    app.engine.shutdown().unwrap();
    drop(app);

    // A rebuild from the stored files alone keeps it.
    let report = relmo::engine::rebuild(&cfg).unwrap();
    assert_eq!((report.motions, report.skipped.len()), (1, 0), "{report:?}");
    let app = open(&cfg);
    let (s, after) = app.get(&uri).await;
    assert_eq!(s, StatusCode::OK, "{after}");
    assert_eq!(
        (after["label"].as_str(), after["name"].as_str()),
        (Some("hop"), Some("first jump"))
    );
    assert_eq!(
        ids_of(&app.get("/v1/motions?label=hop").await.1),
        std::slice::from_ref(&id)
    );
    // Patched again after the rebuild, deleted: gone from the files too.
    assert_eq!(
        app.patch(&uri, r#"{"name": "again"}"#).await.0,
        StatusCode::OK
    );
    assert_eq!(app.delete(&uri).await.0, StatusCode::NO_CONTENT);
    app.engine.shutdown().unwrap();
    drop(app);
    let report = relmo::engine::rebuild(&cfg).unwrap();
    assert_eq!(report.motions, 0, "{report:?}");
}

// ---------- C3D uploads (issue 19, item 4) ----------

/// Files under `blobs/` (every upload, record and task file).
fn blob_files(dir: &std::path::Path) -> Vec<std::path::PathBuf> {
    fn walk(d: &std::path::Path, out: &mut Vec<std::path::PathBuf>) {
        for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else {
                out.push(p);
            }
        }
    }
    let mut out = Vec::new();
    walk(&dir.join("blobs"), &mut out);
    out.sort();
    out
}

/// The library's own reading of a C3D file: its joints (default map guess
/// and gap) and their features.
fn c3d_expected(bytes: &[u8]) -> (relmo::mocap::MarkerJoints, Vec<u64>) {
    use relmo::mocap::load::{load_c3d, C3dOptions, LoadOptions, Source};
    let j = load_c3d(
        Source {
            name: "x.c3d",
            bytes,
        },
        &LoadOptions::default(),
        &C3dOptions::default(),
    )
    .unwrap()
    .value;
    let rows = relmo::features::FeatureSet::standard()
        .compute_marker_joints(&j)
        .rows()
        .to_vec();
    (j, rows)
}

#[tokio::test]
async fn a_c3d_upload_is_stored_with_its_guessed_marker_map_and_gives_joints_and_markers() {
    let dir = tempfile::tempdir().unwrap();
    let app = common::app::App::open(common::app::App::config(dir.path(), |_| {}));
    let bytes = common::c3d_file("plug-in-gait", 120, 1, true);
    let t = app
        .ingest(&[
            ("motion", Some("walk.c3d"), bytes.clone()),
            ("label", None, b"walk".to_vec()),
        ])
        .await;
    assert_eq!(t["state"], "succeeded", "{t}");
    let m = app.motions().await[0].clone();
    assert_eq!(m["format"], "c3d", "{m}");
    assert_eq!(m["marker_map"], "plug-in-gait", "{m}");
    assert_eq!(m["max_gap_s"], 0.1, "{m}");
    assert_eq!(m["n_frames"], 120, "{m}");
    assert_eq!(m["fps"], 100.0, "{m}");
    let id = m["id"].as_str().unwrap();

    let (want, want_rows) = c3d_expected(&bytes);
    let (s, f) = app.get(&format!("/v1/motions/{id}/features")).await;
    assert_eq!(s, StatusCode::OK, "{f}");
    assert_eq!(f["rows"], serde_json::json!(want_rows));

    // The 22 joints by default; with joints=all the markers after them.
    let (s, tr) = app.get(&format!("/v1/motions/{id}/trajectories")).await;
    assert_eq!(s, StatusCode::OK, "{tr}");
    assert_eq!(tr["joints"].as_array().unwrap().len(), 22);
    let p = &tr["positions"][30][12]; // head, frame 30
    let w = want.trajectories.get(30, relmo::mocap::StandardJoint::Head);
    for a in 0..3 {
        assert_eq!(p[a].as_f64().unwrap() as f32, w[a], "{p}");
    }
    let unknown: Vec<[u64; 2]> = tr["unknown"]
        .as_array()
        .unwrap()
        .iter()
        .map(|u| [u[0].as_u64().unwrap(), u[1].as_u64().unwrap()])
        .collect();
    let want_unknown: Vec<[u64; 2]> = (0..120)
        .flat_map(|t| (0..22).map(move |j| (t, j)))
        .filter(|&(t, j)| !want.known[t * 22 + j])
        .map(|(t, j)| [t as u64, j as u64])
        .collect();
    assert!(!want_unknown.is_empty());
    assert_eq!(unknown, want_unknown);

    let (s, all) = app
        .get(&format!(
            "/v1/motions/{id}/trajectories?joints=all&from_frame=40&n_frames=20"
        ))
        .await;
    assert_eq!(s, StatusCode::OK, "{all}");
    let names: Vec<&str> = all["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    let markers = relmo::mocap::MarkerMap::by_name("plug-in-gait")
        .unwrap()
        .markers()
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>();
    assert_eq!(names.len(), 22 + markers.len());
    assert_eq!(
        &names[22..],
        markers.iter().map(String::as_str).collect::<Vec<_>>()
    );
    assert!(all["parents"][22].is_null());
    assert_eq!(all["n_frames"], 20);
    // The first three markers are missing at frames 10..50 (0.4 s, not
    // filled): listed as unknown on this page, frames 40..50.
    let unknown = all["unknown"].as_array().unwrap();
    for t in 40..50u64 {
        for k in 0..3u64 {
            assert!(
                unknown.contains(&serde_json::json!([t, 22 + k])),
                "[{t}, {}] in {all}",
                22 + k
            );
        }
    }
    assert!(!unknown.contains(&serde_json::json!([50, 22])));
    // A marker in metres, y up: the file's z (mm) is the answer's y.
    let k = 5usize;
    let z_mm = 700.0 + k as f64 * 25.0 + 150.0 * (2.1 * 0.45 + 0.3 * k as f64).sin();
    let y = all["positions"][5][22 + k][1].as_f64().unwrap();
    assert!((y - z_mm / 1000.0).abs() < 1e-5, "{y} vs {}", z_mm / 1000.0);
    app.close().await;
}

#[tokio::test]
async fn a_c3d_upload_no_marker_map_fits_is_400_missing_markers_and_keeps_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let app = common::app::App::open(common::app::App::config(dir.path(), |_| {}));
    let before = blob_files(dir.path());
    // Plug-in Gait markers: the hdm05 map lacks some of them.
    let pig = common::c3d_file("plug-in-gait", 30, 2, false);
    let hdm = relmo::mocap::MarkerMap::by_name("hdm05").unwrap();
    let missing = hdm.missing(&relmo::mocap::c3d::parse_c3d(&pig, "x.c3d").unwrap().value);
    assert!(!missing.is_empty());
    let (s, e, _) = app
        .upload(&[
            ("motion", Some("pig.c3d"), pig.clone()),
            ("marker_map", None, b"hdm05".to_vec()),
        ])
        .await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{e}");
    assert_eq!(e["code"], "missing_markers", "{e}");
    let msg = e["message"].as_str().unwrap();
    assert!(msg.contains("hdm05 lacks"), "{msg}");
    assert!(msg.contains(&missing[0]), "{msg}");
    assert_eq!(e["details"]["files"][0]["file"], "pig.c3d", "{e}");

    // No map given and none fits: each built-in map and what it lacks.
    let mut m = relmo::mocap::c3d::MarkerMotion::new(
        100.0,
        vec!["L_IAS".into(), "R_IAS".into(), "CV7".into()],
        "mm",
        10,
    );
    for t in 0..10 {
        for k in 0..3 {
            m.set(t, k, Some([t as f32, k as f32, 1000.0]));
        }
    }
    let odd = relmo::mocap::c3d::write::write_c3d(&m, &Default::default());
    let (s, e, _) = app.upload(&[("motion", Some("odd.c3d"), odd)]).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{e}");
    assert_eq!(e["code"], "missing_markers", "{e}");
    let msg = e["message"].as_str().unwrap();
    for name in relmo::mocap::MarkerMap::builtin_names() {
        assert!(msg.contains(&format!("{name} lacks")), "{msg}");
    }
    assert!(msg.contains("LASI"), "{msg}");

    // A marker map that is not a built-in one: 422, naming those there are.
    let (s, e, _) = app
        .upload(&[
            ("motion", Some("pig.c3d"), pig.clone()),
            ("marker_map", None, b"vicon-full".to_vec()),
        ])
        .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["code"], "invalid_field", "{e}");
    assert!(
        e["message"]
            .as_str()
            .unwrap()
            .contains("plug-in-gait, hdm05"),
        "{e}"
    );
    let (s, e, _) = app
        .upload(&[
            ("motion", Some("pig.c3d"), pig),
            ("max_gap_s", None, b"-1".to_vec()),
        ])
        .await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{e}");

    // A file that is not C3D past its header: 400 with its byte offset.
    let mut broken = common::c3d_file("plug-in-gait", 30, 3, false);
    broken.truncate(700);
    let (s, e, _) = app.upload(&[("motion", Some("cut.c3d"), broken)]).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{e}");
    assert!(e["message"].as_str().unwrap().contains("byte"), "{e}");

    assert!(app.motions().await.is_empty());
    assert_eq!(blob_files(dir.path()), before, "the store is as it was");
    app.close().await;
}

/// The shared corpus' Qualisys file (55 markers of another set): no
/// built-in map fits it, so it is refused with what each map lacks.
#[tokio::test]
async fn the_corpus_qualisys_c3d_is_refused_with_what_each_map_lacks() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let bytes = std::fs::read(data.join("c3d/Qualisys.c3d")).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let app = common::app::App::open(common::app::App::config(dir.path(), |_| {}));
    let before = blob_files(dir.path());
    let (s, e, _) = app.upload(&[("motion", Some("Qualisys.c3d"), bytes)]).await;
    assert_eq!(s, StatusCode::BAD_REQUEST, "{e}");
    assert_eq!(e["code"], "missing_markers", "{e}");
    let msg = e["message"].as_str().unwrap();
    assert!(
        msg.contains("plug-in-gait lacks") && msg.contains("hdm05 lacks"),
        "{msg}"
    );
    assert!(app.motions().await.is_empty());
    assert_eq!(blob_files(dir.path()), before);
    app.close().await;
}

/// Snapshots of the JSON error bodies (issue 20, item 7): the status, the
/// code, the message and the details of one request per kind of refusal,
/// against `tests/snapshots/error_bodies.json`. A changed body fails the
/// test and rewrites the file, to be reviewed and committed: messages are
/// part of the contract (they speak HTTP terms, name the field, never a
/// file system path).
#[tokio::test]
async fn error_bodies_match_their_snapshots() {
    let dir = tempfile::tempdir().unwrap();
    let app = common::app::App::open(common::app::App::config(dir.path(), |_| {}));
    let task = app.ingest(&common::stick_upload()).await;
    let id = task["motion_ids"][0].as_str().unwrap().to_string();
    let json = |uri: &str, body: &str| {
        Request::post(uri)
            .header("content-type", "application/json")
            .body(Body::from(body.to_string()))
            .unwrap()
    };
    let amc = std::fs::read(common::fixture("stick.amc")).unwrap();
    let mut broken = amc.clone();
    broken.extend_from_slice(b"13\nroot 1 2\n");
    let cases: Vec<(&str, Request<Body>)> = vec![
        (
            "unknown motion",
            Request::get("/v1/motions/m0000000000000000")
                .body(Body::empty())
                .unwrap(),
        ),
        (
            "unknown route",
            Request::get("/v1/nothing").body(Body::empty()).unwrap(),
        ),
        (
            "wrong method",
            Request::delete("/v1/features").body(Body::empty()).unwrap(),
        ),
        (
            "limit 0",
            Request::get("/v1/motions?limit=0")
                .body(Body::empty())
                .unwrap(),
        ),
        (
            "unknown sort",
            Request::get("/v1/motions?sort=size")
                .body(Body::empty())
                .unwrap(),
        ),
        ("not JSON", json("/v1/queries", "{\"example\":")),
        (
            "unknown field",
            json(
                "/v1/queries",
                &format!(r#"{{"example": {{"motion_id": "{id}"}}, "colour": 1}}"#),
            ),
        ),
        (
            "frames and seconds",
            json(
                "/v1/queries",
                &format!(
                    r#"{{"example": {{"motion_id": "{id}", "from_frame": 0, "from_s": 0.0}}}}"#
                ),
            ),
        ),
        (
            "reversed range",
            json(
                "/v1/queries",
                &format!(
                    r#"{{"example": {{"motion_id": "{id}", "from_frame": 5, "to_frame": 2}}}}"#
                ),
            ),
        ),
        (
            "range outside",
            json(
                "/v1/queries",
                &format!(r#"{{"example": {{"motion_id": "{id}", "to_frame": 500}}}}"#),
            ),
        ),
        (
            "adaptive with mismatches",
            json(
                "/v1/queries",
                &format!(
                    r#"{{"example": {{"motion_id": "{id}"}}, "mode": "adaptive", "mismatches": 1}}"#
                ),
            ),
        ),
        (
            "annotate with no templates (an answer, not an error)",
            json("/v1/annotations", &format!(r#"{{"motion_id": "{id}"}}"#)),
        ),
        (
            "no examples",
            json("/v1/templates", r#"{"name": "walk", "examples": []}"#),
        ),
        (
            "negative tau",
            json(
                "/v1/classifications",
                &format!(r#"{{"motion_id": "{id}", "tau": -1}}"#),
            ),
        ),
        ("JSON upload", json("/v1/motions", "{}")),
    ];
    let mut cases = cases;
    // a JSON array where an object is expected (serde alone would read a
    // struct of optional fields from `[]`: an empty PATCH answering 200)
    cases.push((
        "array body",
        Request::patch(format!("/v1/motions/{id}"))
            .header("content-type", "application/json")
            .body(Body::from("[]"))
            .unwrap(),
    ));
    let mut got = serde_json::Map::new();
    for (name, req) in cases {
        let (status, body, _) = app.send(req).await;
        got.insert(
            name.to_string(),
            serde_json::json!({"status": status.as_u16(), "body": body}),
        );
    }
    // the multipart refusals: a file that does not parse, an AMC without its skeleton
    for (name, parts) in [
        (
            "parse error",
            vec![
                ("motion", Some("walk.amc"), broken),
                (
                    "skeleton",
                    Some("stick.asf"),
                    std::fs::read(common::fixture("stick.asf")).unwrap(),
                ),
            ],
        ),
        ("missing skeleton", vec![("motion", Some("walk.amc"), amc)]),
    ] {
        let (status, body, _) = app.upload(&parts).await;
        got.insert(
            name.to_string(),
            serde_json::json!({"status": status.as_u16(), "body": body}),
        );
    }
    app.close().await;
    let text = serde_json::to_string_pretty(&Value::Object(got)).unwrap() + "\n";
    let path =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/snapshots/error_bodies.json");
    let want = std::fs::read_to_string(&path).unwrap_or_default();
    if want != text {
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, &text).unwrap();
        panic!("tests/snapshots/error_bodies.json differed and has been rewritten; review and commit it");
    }
}
