//! An engine with its router, called in-process (tower `oneshot`).

use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{Request, StatusCode};
use serde_json::Value;
use tower::ServiceExt;

use relmo::config::Config;
use relmo::engine::Engine;

/// A running engine on a data directory.
pub struct App {
    pub engine: Arc<Engine>,
    pub config: Config,
}

impl App {
    /// Opens the store of `config`.
    pub fn open(config: Config) -> App {
        App {
            engine: Engine::open(config.clone()).unwrap(),
            config,
        }
    }

    /// Default configuration on `dir`, edited.
    pub fn config(dir: &std::path::Path, edit: impl FnOnce(&mut Config)) -> Config {
        let mut cfg = Config::defaults();
        cfg.store.data_dir = dir.to_path_buf();
        cfg.store.min_free_mb = 1;
        cfg.ingest.threads = 2;
        edit(&mut cfg);
        cfg
    }

    /// Sends a request; the body as JSON (or a JSON string of the text).
    pub async fn send(&self, req: Request<Body>) -> (StatusCode, Value, axum::http::HeaderMap) {
        let res = relmo::http::app(self.engine.clone())
            .oneshot(req)
            .await
            .unwrap();
        let status = res.status();
        let headers = res.headers().clone();
        let bytes = axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap();
        let v = if bytes.is_empty() {
            Value::Null
        } else {
            serde_json::from_slice(&bytes)
                .unwrap_or(Value::String(String::from_utf8_lossy(&bytes).into_owned()))
        };
        (status, v, headers)
    }

    pub async fn get(&self, uri: &str) -> (StatusCode, Value) {
        let (s, v, _) = self
            .send(Request::get(uri).body(Body::empty()).unwrap())
            .await;
        (s, v)
    }

    pub async fn delete(&self, uri: &str) -> (StatusCode, Value) {
        let (s, v, _) = self
            .send(Request::delete(uri).body(Body::empty()).unwrap())
            .await;
        (s, v)
    }

    pub async fn upload(
        &self,
        parts: &[(&str, Option<&str>, Vec<u8>)],
    ) -> (StatusCode, Value, axum::http::HeaderMap) {
        let (ct, body) = super::multipart(parts);
        self.send(
            Request::post("/v1/motions")
                .header("content-type", ct)
                .header("content-length", body.len())
                .body(Body::from(body))
                .unwrap(),
        )
        .await
    }

    pub async fn post_json(&self, uri: &str, body: Value) -> (StatusCode, Value) {
        let (s, v, _) = self
            .send(
                Request::post(uri)
                    .header("content-type", "application/json")
                    .body(Body::from(body.to_string()))
                    .unwrap(),
            )
            .await;
        (s, v)
    }

    /// Waits until a task has finished.
    pub async fn wait_task(&self, id: &str) -> Value {
        let start = Instant::now();
        loop {
            let (s, t) = self.get(&format!("/v1/tasks/{id}")).await;
            assert_eq!(s, StatusCode::OK, "{t}");
            if t["state"] == "succeeded" || t["state"] == "failed" {
                return t;
            }
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "task {id} did not finish: {t}"
            );
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    /// Uploads and waits; returns the finished task.
    pub async fn ingest(&self, parts: &[(&str, Option<&str>, Vec<u8>)]) -> Value {
        let (s, t, _) = self.upload(parts).await;
        assert_eq!(s, StatusCode::ACCEPTED, "{t}");
        self.wait_task(t["id"].as_str().unwrap()).await
    }

    /// Every motion of the catalogue (one page of up to 1000).
    pub async fn motions(&self) -> Vec<Value> {
        let (s, p) = self.get("/v1/motions?limit=1000").await;
        assert_eq!(s, StatusCode::OK, "{p}");
        p["results"].as_array().unwrap().clone()
    }

    /// Stops the engine (drain + flush) and releases the store.
    pub async fn close(self) {
        self.engine.drain().await;
        self.engine.shutdown().unwrap();
        drop(self.engine);
        // Spawned task futures hold clones until they see the stop.
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}
