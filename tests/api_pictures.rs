//! Pictures over HTTP, in-process through `relmo::http::app`: content types,
//! PNGs that decode with the asked width, SVGs that parse and name what they
//! show, JSON errors for unknown ids and bad parameters, and content
//! negotiation on `POST /v1/annotations` and `POST /v1/queries`, and their
//! picture operations (`POST /v1/annotations.png`, …).

mod common;

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::Value;
use tower::ServiceExt;

use relmo::config::Config;
use relmo::engine::Engine;

struct Reply {
    status: StatusCode,
    content_type: String,
    body: Vec<u8>,
}

impl Reply {
    fn json(&self) -> Value {
        serde_json::from_slice(&self.body).unwrap_or(Value::Null)
    }

    fn png_size(&self) -> (u32, u32) {
        assert_eq!(
            self.content_type,
            "image/png",
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        let reader = png::Decoder::new(self.body.as_slice())
            .read_info()
            .expect("a PNG");
        let info = reader.info();
        (info.width, info.height)
    }

    /// The PNG's number of near-black pixels.
    fn png_dark_pixels(&self) -> usize {
        let mut reader = png::Decoder::new(self.body.as_slice()).read_info().unwrap();
        let mut buf = vec![0; reader.output_buffer_size()];
        let info = reader.next_frame(&mut buf).unwrap();
        buf[..info.buffer_size()]
            .chunks(3)
            .filter(|p| p.iter().all(|&v| v < 40))
            .count()
    }

    fn svg_texts(&self) -> Vec<String> {
        assert_eq!(
            self.content_type,
            "image/svg+xml",
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        let text = String::from_utf8(self.body.clone()).unwrap();
        let doc = roxmltree::Document::parse(&text).expect("SVG is XML");
        doc.descendants()
            .filter(|n| n.has_tag_name("text"))
            .map(|n| n.text().unwrap_or("").trim().to_string())
            .collect()
    }

    fn assert_error(&self, status: StatusCode, code: &str) {
        assert_eq!(
            self.status,
            status,
            "{}",
            String::from_utf8_lossy(&self.body)
        );
        assert_eq!(self.content_type, "application/json");
        let v = self.json();
        assert_eq!(v["code"], code, "{v}");
        assert!(v["message"].as_str().is_some_and(|m| !m.is_empty()), "{v}");
    }
}

struct TestApp {
    engine: Arc<Engine>,
    _dir: tempfile::TempDir,
}

impl TestApp {
    fn spawn() -> TestApp {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = Config::defaults();
        cfg.store.data_dir = dir.path().to_path_buf();
        cfg.ingest.threads = 2;
        TestApp {
            engine: Engine::open(cfg).unwrap(),
            _dir: dir,
        }
    }

    async fn send(&self, req: Request<Body>) -> Reply {
        let res = relmo::http::app(self.engine.clone())
            .oneshot(req)
            .await
            .unwrap();
        let status = res.status();
        let content_type = res
            .headers()
            .get("content-type")
            .and_then(|v| v.to_str().ok())
            .unwrap_or("")
            .to_string();
        let body = axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap()
            .to_vec();
        Reply {
            status,
            content_type,
            body,
        }
    }

    async fn get(&self, uri: &str) -> Reply {
        self.send(Request::get(uri).body(Body::empty()).unwrap())
            .await
    }

    async fn post(&self, uri: &str, accept: Option<&str>, body: Value) -> Reply {
        let mut r = Request::post(uri).header("content-type", "application/json");
        if let Some(a) = accept {
            r = r.header("accept", a);
        }
        self.send(r.body(Body::from(body.to_string())).unwrap())
            .await
    }

    /// Uploads the stick fixture and returns its motion id.
    async fn stick(&self) -> String {
        let (ct, body) = common::multipart(&common::stick_upload());
        let r = self
            .send(
                Request::post("/v1/motions")
                    .header("content-type", ct)
                    .body(Body::from(body))
                    .unwrap(),
            )
            .await;
        assert_eq!(r.status, StatusCode::ACCEPTED);
        let task = r.json()["id"].as_str().unwrap().to_string();
        let start = Instant::now();
        loop {
            let t = self.get(&format!("/v1/tasks/{task}")).await.json();
            if t["state"] == "succeeded" {
                return t["motion_ids"][0].as_str().unwrap().to_string();
            }
            assert_ne!(t["state"], "failed", "{t}");
            assert!(
                start.elapsed() < Duration::from_secs(60),
                "task did not finish: {t}"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    async fn template(&self, motion_id: &str) -> String {
        let r = self
            .post(
                "/v1/templates",
                None,
                serde_json::json!({"name": "stick class", "examples": [{"motion_id": motion_id}]}),
            )
            .await;
        assert_eq!(r.status, StatusCode::CREATED);
        r.json()["id"].as_str().unwrap().to_string()
    }
}

#[tokio::test]
async fn feature_pictures_of_a_motion() {
    let app = TestApp::spawn();
    let id = app.stick().await;
    let set = relmo::features::FeatureSet::standard();

    let png = app.get(&format!("/v1/motions/{id}/features.png")).await;
    assert_eq!(png.status, StatusCode::OK);
    let (w, h) = png.png_size();
    assert_eq!(w, 1000);
    assert!(h > 500, "{h}");
    // The stick motion has features on: black cells, beyond the text.
    let st = relmo::mocap::load::standard_trajectories(
        &relmo::mocap::io::load_files(
            &common::fixture("stick.amc"),
            Some(&common::fixture("stick.asf")),
            &Default::default(),
        )
        .unwrap()
        .value,
        None,
    )
    .unwrap();
    let m = set.compute(&st);
    let on_cells: u32 = m.rows().iter().map(|r| r.count_ones()).sum();
    assert!(on_cells > 0, "the fixture has features on");
    assert!(
        png.png_dark_pixels() > 1000,
        "black cells: {}",
        png.png_dark_pixels()
    );

    let wide = app
        .get(&format!("/v1/motions/{id}/features.png?width=1400&rate=30"))
        .await;
    assert_eq!(wide.status, StatusCode::OK);
    assert_eq!(wide.png_size().0, 1400);
    assert_ne!(wide.body, png.body);

    let svg = app
        .get(&format!(
            "/v1/motions/{id}/features.svg?from_frame=2&to_frame=9"
        ))
        .await;
    assert_eq!(svg.status, StatusCode::OK);
    let texts = svg.svg_texts();
    let f1 = format!("F1 {}", set.feature(1).unwrap().name);
    assert!(texts.contains(&f1), "{texts:?}");
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("stick.amc") && t.contains("frames 2–9")),
        "{texts:?}"
    );
    let secs = app
        .get(&format!("/v1/motions/{id}/features.svg?from_s=0&to_s=0.05"))
        .await;
    assert_eq!(secs.status, StatusCode::OK);
    assert!(
        secs.svg_texts().iter().any(|t| t.contains("frames 0–5")),
        "0.05 s at 120 Hz = 6 frames"
    );

    // The same request twice gives the same bytes.
    assert_eq!(
        app.get(&format!("/v1/motions/{id}/features.png"))
            .await
            .body,
        png.body
    );
}

#[tokio::test]
async fn feature_picture_errors_are_json() {
    let app = TestApp::spawn();
    let id = app.stick().await;
    app.get("/v1/motions/m-nope/features.png")
        .await
        .assert_error(StatusCode::NOT_FOUND, "not_found");
    app.get("/v1/motions/m-nope/features.svg")
        .await
        .assert_error(StatusCode::NOT_FOUND, "not_found");
    for q in [
        "rate=7",
        "width=10",
        "width=100000",
        "from_frame=5&to_frame=2",
        "to_frame=12",
        "from_frame=1&from_s=0.1",
        "from_s=-1",
    ] {
        app.get(&format!("/v1/motions/{id}/features.png?{q}"))
            .await
            .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
    }
    for q in ["width=abc", "colour=red"] {
        app.get(&format!("/v1/motions/{id}/features.png?{q}"))
            .await
            .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
    }
    app.get(&format!("/v1/motions/{id}/features.gif"))
        .await
        .assert_error(StatusCode::NOT_FOUND, "not_found");
}

#[tokio::test]
async fn template_pictures() {
    let app = TestApp::spawn();
    let id = app.stick().await;
    let tid = app.template(&id).await;
    let png = app
        .get(&format!("/v1/templates/{tid}/image.png?width=800"))
        .await;
    assert_eq!(png.status, StatusCode::OK);
    assert_eq!(png.png_size().0, 800);
    assert!(png.png_dark_pixels() > 200);
    let svg = app.get(&format!("/v1/templates/{tid}/image.svg")).await;
    assert_eq!(svg.status, StatusCode::OK);
    let texts = svg.svg_texts();
    assert!(
        texts
            .iter()
            .any(|t| t.contains("stick class") && t.contains("3 columns")),
        "{texts:?}"
    );
    assert!(texts.iter().any(|t| t == "don't care"));
    app.get("/v1/templates/c-nope/image.png")
        .await
        .assert_error(StatusCode::NOT_FOUND, "not_found");
    app.get(&format!("/v1/templates/{tid}/image.svg?width=1"))
        .await
        .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
}

#[tokio::test]
async fn annotations_answer_pictures_when_asked() {
    let app = TestApp::spawn();
    let id = app.stick().await;
    app.template(&id).await;
    let body = serde_json::json!({"motion_id": id, "tau": 0.1});

    let json = app.post("/v1/annotations", None, body.clone()).await;
    assert_eq!(json.status, StatusCode::OK);
    assert_eq!(json.content_type, "application/json");
    let n_hits = json.json()["hits"].as_array().unwrap().len();
    assert!(n_hits >= 1);
    let also_json = app
        .post(
            "/v1/annotations",
            Some("application/json, image/png;q=0.5"),
            body.clone(),
        )
        .await;
    assert_eq!(also_json.content_type, "application/json");

    let png = app
        .post("/v1/annotations?format=png&width=900", None, body.clone())
        .await;
    assert_eq!(png.status, StatusCode::OK);
    assert_eq!(png.png_size().0, 900);
    let svg = app
        .post(
            "/v1/annotations",
            Some("image/svg+xml, application/json;q=0.9"),
            body.clone(),
        )
        .await;
    assert_eq!(svg.status, StatusCode::OK);
    let texts = svg.svg_texts();
    let legend = format!(
        "stick class ({n_hits} hit{})",
        if n_hits == 1 { "" } else { "s" }
    );
    assert!(texts.contains(&legend), "{legend} in {texts:?}");
    assert!(texts.iter().any(|t| t == "τ = 0.1"), "{texts:?}");
    // ?format beats Accept.
    let forced = app
        .post(
            "/v1/annotations?format=json",
            Some("image/png"),
            body.clone(),
        )
        .await;
    assert_eq!(forced.content_type, "application/json");

    app.post("/v1/annotations?format=gif", None, body.clone())
        .await
        .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
    app.post(
        "/v1/annotations?format=png",
        None,
        serde_json::json!({"motion_id": "m-nope"}),
    )
    .await
    .assert_error(StatusCode::NOT_FOUND, "not_found");
    app.post("/v1/annotations?format=png&width=5", None, body)
        .await
        .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
}

#[tokio::test]
async fn queries_answer_a_hits_timeline_when_asked() {
    let app = TestApp::spawn();
    let id = app.stick().await;
    let body = serde_json::json!({"example": {"motion_id": id}, "mode": "fuzzy"});
    let json = app.post("/v1/queries", None, body.clone()).await;
    assert_eq!(
        json.status,
        StatusCode::OK,
        "{}",
        String::from_utf8_lossy(&json.body)
    );
    let n = json.json()["hits"].as_array().unwrap().len();
    assert!(n >= 1, "the example finds itself");

    let svg = app.post("/v1/queries?format=svg", None, body.clone()).await;
    assert_eq!(svg.status, StatusCode::OK);
    let texts = svg.svg_texts();
    assert!(texts.iter().any(|t| t == "stick.amc"), "{texts:?}");
    assert!(texts.iter().any(|t| t == "#1"), "{texts:?}");
    let png = app
        .post("/v1/queries", Some("image/png"), body.clone())
        .await;
    assert_eq!(png.status, StatusCode::OK);
    assert_eq!(png.png_size().0, 1000);
    app.post("/v1/queries?format=bmp", None, body)
        .await
        .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
}

/// The picture operations of the spec (`POST /v1/annotations.png|.svg`,
/// `POST /v1/queries.png|.svg`): the same picture as the negotiated answer,
/// with the body of the JSON route, and JSON errors.
#[tokio::test]
async fn annotation_and_query_pictures_have_operations_of_their_own() {
    let app = TestApp::spawn();
    let id = app.stick().await;
    app.template(&id).await;
    let ann = serde_json::json!({"motion_id": id, "tau": 0.1});
    let query = serde_json::json!({"example": {"motion_id": id}, "mode": "fuzzy"});
    for (route, body) in [("/v1/annotations", &ann), ("/v1/queries", &query)] {
        let png = app
            .post(&format!("{route}.png?width=700"), None, body.clone())
            .await;
        assert_eq!(png.status, StatusCode::OK, "{route}.png");
        assert_eq!(png.content_type, "image/png");
        assert_eq!(png.png_size().0, 700);
        let negotiated = app
            .post(&format!("{route}?format=png&width=700"), None, body.clone())
            .await;
        assert_eq!(
            png.body, negotiated.body,
            "{route}.png = {route}?format=png"
        );
        let svg = app.post(&format!("{route}.svg"), None, body.clone()).await;
        assert_eq!(svg.status, StatusCode::OK, "{route}.svg");
        assert_eq!(svg.content_type, "image/svg+xml");
        assert!(!svg.svg_texts().is_empty());
        // Errors stay JSON.
        app.post(&format!("{route}.png?width=5"), None, body.clone())
            .await
            .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
        app.post(&format!("{route}.svg?format=png"), None, body.clone())
            .await
            .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
    }
    app.post(
        "/v1/annotations.svg",
        None,
        serde_json::json!({"motion_id": "m-nope"}),
    )
    .await
    .assert_error(StatusCode::NOT_FOUND, "not_found");
    app.post(
        "/v1/queries.png",
        None,
        serde_json::json!({"mode": "fuzzy"}),
    )
    .await
    .assert_error(StatusCode::UNPROCESSABLE_ENTITY, "invalid_field");
}
