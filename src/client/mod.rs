//! A typed, blocking client for a running relmo server's HTTP API, and the
//! bulk ingest built on it ([`ingest`]).
//!
//! The client speaks plain `http://` only: relmo servers run on the lab
//! intranet, and the client is built without TLS (and without reading system
//! proxy settings, so loopback never goes through `HTTP_PROXY`). An
//! `https://` URL is refused with [`ClientError::UnsupportedScheme`].
//!
//! The client depends on nothing of the server: responses are read into its
//! own serde structs ([`Task`], [`MotionSummary`]) or handed back as
//! `serde_json::Value` for the commands that print the server's JSON.
//! Errors carry the server's JSON `code` and `message` ([`ClientError::Api`]).

pub mod ingest;

use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// What a client call can fail with.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ClientError {
    /// The server URL is not `http://…`.
    #[error("{url}: only http:// servers are supported (the client has no TLS; relmo servers run on the lab intranet)")]
    UnsupportedScheme {
        /// The URL given.
        url: String,
    },
    /// The server URL does not parse.
    #[error("invalid server URL \"{url}\": {reason}")]
    BadUrl {
        /// The URL given.
        url: String,
        /// Why.
        reason: String,
    },
    /// The request did not get an HTTP answer (connection refused, timeout…).
    #[error("{method} {url}: {source}")]
    Transport {
        /// The method.
        method: &'static str,
        /// The full URL.
        url: String,
        /// The cause.
        #[source]
        source: reqwest::Error,
    },
    /// The server answered with an error body `{"code", "message", "details"}`.
    #[error("server answered {status} {code}: {message}")]
    Api {
        /// HTTP status.
        status: u16,
        /// The server's stable error code (e.g. `parse_error`, `not_found`).
        code: String,
        /// The server's message.
        message: String,
        /// The server's details (e.g. per-file errors), or null.
        details: Value,
    },
    /// The server is at capacity (503) and asked to retry after
    /// `retry_after_s` seconds; the client waits and retries on its own
    /// ([`Client::upload`]) and gives this up only after its patience ran out.
    #[error("{url}: the server is busy ({message}); retry after {retry_after_s} s")]
    Busy {
        /// The full URL.
        url: String,
        /// Seconds the server asked to wait.
        retry_after_s: u64,
        /// The server's message.
        message: String,
    },
    /// The server answered something this client cannot read.
    #[error("{url}: unexpected response: {reason}")]
    BadResponse {
        /// The full URL.
        url: String,
        /// What was wrong.
        reason: String,
    },
}

impl ClientError {
    /// The per-file errors of a rejected upload (`details.files`), if any.
    pub fn file_errors(&self) -> Vec<FileFailure> {
        match self {
            ClientError::Api { details, .. } => details
                .get("files")
                .and_then(|f| serde_json::from_value(f.clone()).ok())
                .unwrap_or_default(),
            _ => Vec::new(),
        }
    }
}

/// One file the server could not read or store (`{file, line, code, message}`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FileFailure {
    /// The file name as the server saw it (base name), or empty.
    #[serde(default)]
    pub file: String,
    /// The line, when the problem is tied to one (1-based).
    #[serde(default)]
    pub line: Option<usize>,
    /// Stable code of the problem.
    #[serde(default)]
    pub code: String,
    /// What is wrong.
    #[serde(default)]
    pub message: String,
}

/// Progress of a task (`{done, total, frames}`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
pub struct TaskProgress {
    /// Items finished.
    #[serde(default)]
    pub done: usize,
    /// Items in all.
    #[serde(default)]
    pub total: usize,
    /// Frames processed so far.
    #[serde(default)]
    pub frames: usize,
}

/// A server task as `GET /v1/tasks/{id}` shows it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct Task {
    /// Task id.
    pub id: String,
    /// `enqueued`, `processing`, `succeeded` or `failed`.
    pub state: String,
    /// How far it got.
    #[serde(default)]
    pub progress: TaskProgress,
    /// Motions stored by this task.
    #[serde(default)]
    pub motion_ids: Vec<String>,
    /// Uploads that were already stored, by their existing id.
    #[serde(default)]
    pub duplicates: Vec<String>,
    /// Items that failed.
    #[serde(default)]
    pub errors: Vec<FileFailure>,
}

impl Task {
    /// Whether the task has finished (succeeded or failed).
    pub fn is_finished(&self) -> bool {
        matches!(self.state.as_str(), "succeeded" | "failed")
    }
}

/// The fields of a catalogue record the client uses (`GET /v1/motions`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct MotionSummary {
    /// Motion id.
    pub id: String,
    /// Display name.
    #[serde(default)]
    pub name: String,
    /// Class label.
    #[serde(default)]
    pub label: Option<String>,
    /// `amc` or `bvh`.
    #[serde(default)]
    pub format: String,
    /// Frames at the native rate.
    #[serde(default)]
    pub n_frames: usize,
    /// SHA-256 (hex) of the motion file.
    pub motion_blob: String,
    /// The stored skeleton of an AMC motion.
    #[serde(default)]
    pub skeleton_id: Option<String>,
}

#[derive(Deserialize)]
struct MotionPage {
    results: Vec<MotionSummary>,
    total: usize,
}

/// A file to upload.
#[derive(Debug, Clone)]
pub struct UploadFile {
    /// The file name sent (the server keeps the base name; its extension tells the format).
    pub name: String,
    /// Contents.
    pub bytes: Vec<u8>,
}

/// One `POST /v1/motions` request: motion files and what they share.
#[derive(Debug, Clone, Default)]
pub struct UploadRequest {
    /// Motion files (.amc, .bvh or .c3d).
    pub motions: Vec<UploadFile>,
    /// The ASF of the AMC files.
    pub skeleton: Option<UploadFile>,
    /// Class label of every motion.
    pub label: Option<String>,
    /// Frame-rate override (AMC files carry none; the server defaults to 120 Hz).
    pub fps: Option<f64>,
    /// C3D files: a built-in marker map's name (the server's default: the
    /// one that fits the labels).
    pub marker_map: Option<String>,
}

/// A fresh multipart boundary: 256 random bits in hex, as reqwest makes
/// them (the standard library's randomly keyed hasher is the source).
fn multipart_boundary() -> String {
    use std::hash::{BuildHasher, Hasher};
    let keys = std::collections::hash_map::RandomState::new();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let word = |i: u64| {
        let mut h = keys.build_hasher();
        h.write_u64(i);
        h.write_u128(nanos);
        h.finish()
    };
    format!(
        "{:016x}-{:016x}-{:016x}-{:016x}",
        word(0),
        word(1),
        word(2),
        word(3)
    )
}

/// The `multipart/form-data` body of an upload in one buffer: the parts
/// `motion` (each file), `skeleton`, `label`, `fps`, byte for byte as
/// reqwest's `multipart::Form` writes them (its tests check this), so that
/// the request leaves as one body. (reqwest's blocking client pumps a
/// multipart form to its I/O thread in 8 KB chunks, a wake-up each: for a
/// bulk ingest that was most of the client's CPU.)
fn multipart_body(up: &UploadRequest, boundary: &str) -> Vec<u8> {
    let size: usize = up
        .motions
        .iter()
        .chain(&up.skeleton)
        .map(|f| f.bytes.len() + f.name.len() + 128)
        .sum();
    let mut out = Vec::with_capacity(size + 256);
    let mut part = |name: &str, file_name: Option<&str>, bytes: &[u8]| {
        out.extend_from_slice(b"--");
        out.extend_from_slice(boundary.as_bytes());
        out.extend_from_slice(b"\r\nContent-Disposition: form-data; name=\"");
        out.extend_from_slice(name.as_bytes());
        out.extend_from_slice(b"\"");
        if let Some(f) = file_name {
            // reqwest's escaping of a file name (RFC 7578 has none of its own)
            let legal = f
                .replace('\\', "\\\\")
                .replace('"', "\\\"")
                .replace('\r', "\\\r")
                .replace('\n', "\\\n");
            out.extend_from_slice(b"; filename=\"");
            out.extend_from_slice(legal.as_bytes());
            out.extend_from_slice(b"\"");
        }
        out.extend_from_slice(b"\r\n\r\n");
        out.extend_from_slice(bytes);
        out.extend_from_slice(b"\r\n");
    };
    for f in &up.motions {
        part("motion", Some(&f.name), &f.bytes);
    }
    if let Some(s) = &up.skeleton {
        part("skeleton", Some(&s.name), &s.bytes);
    }
    if let Some(l) = &up.label {
        part("label", None, l.as_bytes());
    }
    if let Some(fps) = up.fps {
        part("fps", None, fps.to_string().as_bytes());
    }
    if let Some(m) = &up.marker_map {
        part("marker_map", None, m.as_bytes());
    }
    out.extend_from_slice(b"--");
    out.extend_from_slice(boundary.as_bytes());
    out.extend_from_slice(b"--\r\n");
    out
}

/// A blocking client for one server.
#[derive(Debug, Clone)]
pub struct Client {
    http: reqwest::blocking::Client,
    base: String,
    api_key: Option<String>,
}

/// How long one request may take (uploads are parsed while the request waits).
const REQUEST_TIMEOUT: Duration = Duration::from_secs(600);

impl Client {
    /// A client for the server at `url` (`http://host:port`, optionally with a
    /// path prefix), sending `api_key` as `x-api-key` when given.
    pub fn new(url: &str, api_key: Option<String>) -> Result<Client, ClientError> {
        let parsed = reqwest::Url::parse(url).map_err(|e| ClientError::BadUrl {
            url: url.to_string(),
            reason: e.to_string(),
        })?;
        match parsed.scheme() {
            "http" => {}
            "https" => {
                return Err(ClientError::UnsupportedScheme {
                    url: url.to_string(),
                })
            }
            other => {
                return Err(ClientError::BadUrl {
                    url: url.to_string(),
                    reason: format!("scheme \"{other}\": expected http://"),
                })
            }
        }
        if parsed.host_str().is_none_or(str::is_empty) {
            return Err(ClientError::BadUrl {
                url: url.to_string(),
                reason: "no host".into(),
            });
        }
        let http = reqwest::blocking::Client::builder()
            .no_proxy()
            .connect_timeout(Duration::from_secs(10))
            .timeout(REQUEST_TIMEOUT)
            .user_agent(concat!("relmo-cli/", env!("CARGO_PKG_VERSION")))
            .build()
            .map_err(|e| ClientError::BadUrl {
                url: url.to_string(),
                reason: e.to_string(),
            })?;
        Ok(Client {
            http,
            base: url.trim_end_matches('/').to_string(),
            api_key: api_key.filter(|k| !k.is_empty()),
        })
    }

    /// The server's base URL (without a trailing slash).
    pub fn base_url(&self) -> &str {
        &self.base
    }

    fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    fn send(
        &self,
        method: &'static str,
        url: String,
        req: reqwest::blocking::RequestBuilder,
    ) -> Result<Value, ClientError> {
        let req = match &self.api_key {
            Some(k) => req.header("x-api-key", k),
            None => req,
        };
        let resp = req.send().map_err(|source| ClientError::Transport {
            method,
            url: url.clone(),
            source,
        })?;
        let status = resp.status();
        let retry_after = resp
            .headers()
            .get(reqwest::header::RETRY_AFTER)
            .and_then(|v| v.to_str().ok())
            .and_then(|v| v.trim().parse::<u64>().ok());
        let bytes = resp.bytes().map_err(|source| ClientError::Transport {
            method,
            url: url.clone(),
            source,
        })?;
        let body: Value = if bytes.is_empty() {
            Value::Null
        } else {
            match serde_json::from_slice(&bytes) {
                Ok(v) => v,
                Err(e) if status.is_success() => {
                    return Err(ClientError::BadResponse {
                        url,
                        reason: format!("not JSON: {e}"),
                    })
                }
                Err(_) => Value::Null,
            }
        };
        if status.is_success() {
            return Ok(body);
        }
        let text = |k: &str| body.get(k).and_then(Value::as_str).map(str::to_string);
        if let (503, Some(secs)) = (status.as_u16(), retry_after) {
            return Err(ClientError::Busy {
                url,
                retry_after_s: secs,
                message: text("message").unwrap_or_else(|| "503".into()),
            });
        }
        Err(ClientError::Api {
            status: status.as_u16(),
            code: text("code").unwrap_or_else(|| "http_error".into()),
            message: text("message").unwrap_or_else(|| {
                let t = String::from_utf8_lossy(&bytes);
                let t = t.trim();
                if t.is_empty() {
                    status.to_string()
                } else {
                    t.chars().take(300).collect()
                }
            }),
            details: body.get("details").cloned().unwrap_or(Value::Null),
        })
    }

    fn get_json(&self, path: &str) -> Result<Value, ClientError> {
        let url = self.url(path);
        self.send("GET", url.clone(), self.http.get(&url))
    }

    fn post_json(&self, path: &str, body: &Value) -> Result<Value, ClientError> {
        let url = self.url(path);
        self.send("POST", url.clone(), self.http.post(&url).json(body))
    }

    fn typed<T: serde::de::DeserializeOwned>(
        &self,
        path: &str,
        v: Value,
    ) -> Result<T, ClientError> {
        serde_json::from_value(v).map_err(|e| ClientError::BadResponse {
            url: self.url(path),
            reason: e.to_string(),
        })
    }

    /// `GET /healthz`: whether the server answers.
    pub fn health(&self) -> Result<(), ClientError> {
        self.get_json("/healthz").map(|_| ())
    }

    /// `POST /v1/motions`: uploads motion files; the server parses them while
    /// the request waits (a bad file rejects the whole request, see
    /// [`ClientError::file_errors`]) and answers with the task that stores them.
    ///
    /// A 503 with `Retry-After` (the server's queue is full) is waited out
    /// and retried, for up to [`Client::BUSY_PATIENCE`] in all.
    pub fn upload(&self, up: &UploadRequest) -> Result<Task, ClientError> {
        let start = std::time::Instant::now();
        loop {
            match self.upload_once(up) {
                Err(ClientError::Busy { retry_after_s, .. })
                    if start.elapsed() + std::time::Duration::from_secs(retry_after_s)
                        < Client::BUSY_PATIENCE =>
                {
                    std::thread::sleep(std::time::Duration::from_secs(retry_after_s.clamp(1, 60)));
                }
                other => return other,
            }
        }
    }

    /// How long [`Client::upload`] keeps retrying a busy server.
    pub const BUSY_PATIENCE: std::time::Duration = std::time::Duration::from_secs(900);

    fn upload_once(&self, up: &UploadRequest) -> Result<Task, ClientError> {
        let boundary = multipart_boundary();
        let body = multipart_body(up, &boundary);
        let url = self.url("/v1/motions");
        let req = self
            .http
            .post(&url)
            .header(
                reqwest::header::CONTENT_TYPE,
                format!("multipart/form-data; boundary={boundary}"),
            )
            .body(body);
        let v = self.send("POST", url.clone(), req)?;
        self.typed("/v1/motions", v)
    }

    /// `GET /v1/tasks/{id}`.
    pub fn task(&self, id: &str) -> Result<Task, ClientError> {
        let path = format!("/v1/tasks/{id}");
        let v = self.get_json(&path)?;
        self.typed(&path, v)
    }

    /// Polls a task until it has finished (first after 2 ms, then twice as
    /// late each time, at most every `poll`), calling `on_update` with
    /// every answer (the last one is the finished task).
    pub fn wait_task(
        &self,
        id: &str,
        poll: Duration,
        mut on_update: impl FnMut(&Task),
    ) -> Result<Task, ClientError> {
        // Small tasks end within milliseconds: the first polls come soon,
        // then twice as late each time, up to `poll`.
        let mut wait = Duration::from_millis(2).min(poll);
        loop {
            let t = self.task(id)?;
            on_update(&t);
            if t.is_finished() {
                return Ok(t);
            }
            std::thread::sleep(wait);
            wait = (wait * 2).min(poll);
        }
    }

    /// Every motion of the catalogue (all pages of `GET /v1/motions`), in id order.
    pub fn motions(&self) -> Result<Vec<MotionSummary>, ClientError> {
        const PAGE: usize = 1000;
        let mut out = Vec::new();
        loop {
            let path = format!("/v1/motions?offset={}&limit={PAGE}", out.len());
            let v = self.get_json(&path)?;
            let page: MotionPage = self.typed(&path, v)?;
            let n = page.results.len();
            out.extend(page.results);
            if n == 0 || out.len() >= page.total {
                return Ok(out);
            }
        }
    }

    /// `POST /v1/queries` with a request body as the API documents it; the hits JSON.
    pub fn query(&self, body: &Value) -> Result<Value, ClientError> {
        self.post_json("/v1/queries", body)
    }

    /// `POST /v1/annotations`: Δ curves and hits of a stored motion.
    pub fn annotate(&self, body: &Value) -> Result<Value, ClientError> {
        self.post_json("/v1/annotations", body)
    }

    /// `POST /v1/classifications`: the ranking of classes for a stored motion.
    pub fn classify(&self, body: &Value) -> Result<Value, ClientError> {
        self.post_json("/v1/classifications", body)
    }

    /// `POST /v1/templates`: learns a class template from stored example ranges.
    pub fn learn_template(&self, body: &Value) -> Result<Value, ClientError> {
        self.post_json("/v1/templates", body)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The body reqwest's multipart form streams for `up` (the client's
    /// former encoding), with its boundary.
    fn reqwest_body(up: &UploadRequest) -> (String, Vec<u8>) {
        use reqwest::blocking::multipart::{Form, Part};
        use std::io::Read;
        let mut form = Form::new();
        for f in &up.motions {
            form = form.part(
                "motion",
                Part::bytes(f.bytes.clone()).file_name(f.name.clone()),
            );
        }
        if let Some(s) = &up.skeleton {
            form = form.part(
                "skeleton",
                Part::bytes(s.bytes.clone()).file_name(s.name.clone()),
            );
        }
        if let Some(l) = &up.label {
            form = form.text("label", l.clone());
        }
        if let Some(fps) = up.fps {
            form = form.text("fps", fps.to_string());
        }
        if let Some(m) = &up.marker_map {
            form = form.text("marker_map", m.clone());
        }
        let boundary = form.boundary().to_string();
        let mut body = Vec::new();
        form.into_reader().read_to_end(&mut body).unwrap();
        (boundary, body)
    }

    #[test]
    fn multipart_bodies_are_reqwest_s_byte_for_byte() {
        let file = |name: &str, bytes: &[u8]| UploadFile {
            name: name.to_string(),
            bytes: bytes.to_vec(),
        };
        let ups = [
            UploadRequest {
                motions: vec![file("a.bvh", b"HIERARCHY\r\n--x--\r\n")],
                skeleton: None,
                label: None,
                fps: None,
                marker_map: None,
            },
            UploadRequest {
                motions: vec![
                    file("walk 01.amc", &[0, 255, 13, 10, 45, 45]),
                    file("odd \"name\"\\ with\r\nbreaks é.amc", b""),
                ],
                skeleton: Some(file("s.asf", b":version 1.10")),
                label: Some("kick \"front\" é".into()),
                fps: Some(59.94),
                marker_map: Some("hdm05".into()),
            },
        ];
        for up in &ups {
            let (boundary, want) = reqwest_body(up);
            assert_eq!(
                String::from_utf8_lossy(&multipart_body(up, &boundary)),
                String::from_utf8_lossy(&want)
            );
            assert_eq!(multipart_body(up, &boundary), want);
        }
        let (a, b) = (multipart_boundary(), multipart_boundary());
        assert_ne!(a, b);
        assert_eq!(a.len(), 67);
    }

    #[test]
    fn urls_are_checked() {
        assert!(matches!(
            Client::new("https://lab:8080", None),
            Err(ClientError::UnsupportedScheme { .. })
        ));
        assert!(matches!(
            Client::new("ftp://lab", None),
            Err(ClientError::BadUrl { .. })
        ));
        assert!(matches!(
            Client::new("not a url", None),
            Err(ClientError::BadUrl { .. })
        ));
        let c = Client::new("http://127.0.0.1:9/relmo/", Some(String::new())).unwrap();
        assert_eq!(c.base_url(), "http://127.0.0.1:9/relmo");
        assert_eq!(c.url("/v1/motions"), "http://127.0.0.1:9/relmo/v1/motions");
        assert!(c.api_key.is_none(), "an empty key is no key");
    }

    #[test]
    fn file_errors_come_from_the_details() {
        let e = ClientError::Api {
            status: 400,
            code: "parse_error".into(),
            message: "1 file(s) could not be read".into(),
            details: serde_json::json!({"files": [
                {"file": "bad.amc", "line": 7, "code": "parse_error", "message": "bad.amc:7: oops"}
            ]}),
        };
        assert_eq!(
            e.file_errors(),
            vec![FileFailure {
                file: "bad.amc".into(),
                line: Some(7),
                code: "parse_error".into(),
                message: "bad.amc:7: oops".into()
            }]
        );
        let other = ClientError::Api {
            status: 404,
            code: "not_found".into(),
            message: "x".into(),
            details: Value::Null,
        };
        assert!(other.file_errors().is_empty());
    }

    #[test]
    fn a_closed_port_is_a_transport_error() {
        // Port 9 (discard) on loopback: nothing listens in the test environment.
        let c = Client::new("http://127.0.0.1:9", None).unwrap();
        match c.health() {
            Err(ClientError::Transport { method, url, .. }) => {
                assert_eq!(method, "GET");
                assert_eq!(url, "http://127.0.0.1:9/healthz");
            }
            other => panic!("expected a transport error, got {other:?}"),
        }
    }
}
