//! The browser UI as the server serves it: `/` is the page, every file it
//! references (and every module the JS imports) is served with the right
//! content type, caching headers and ETag; no asset points at another host
//! (the air-gap check); the API, docs and JSON 404 keep working beside it.
//! Also the `parents` of `GET /v1/motions/{id}/trajectories`, which the UI
//! draws the bones from.

use std::collections::{BTreeSet, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::body::Body;
use axum::http::{header, Request, StatusCode};
use serde_json::Value;
use tower::ServiceExt;

use relmo::config::Config;
use relmo::engine::Engine;

struct App {
    engine: Arc<Engine>,
    _dir: tempfile::TempDir,
}

struct Res {
    status: StatusCode,
    headers: axum::http::HeaderMap,
    body: Vec<u8>,
}

impl App {
    fn new() -> App {
        let dir = tempfile::tempdir().unwrap();
        let mut cfg = Config::defaults();
        cfg.store.data_dir = dir.path().to_path_buf();
        cfg.ingest.threads = 1;
        App {
            engine: Engine::open(cfg).unwrap(),
            _dir: dir,
        }
    }

    async fn send(&self, req: Request<Body>) -> Res {
        let res = relmo::http::app(self.engine.clone())
            .oneshot(req)
            .await
            .unwrap();
        let status = res.status();
        let headers = res.headers().clone();
        let body = axum::body::to_bytes(res.into_body(), usize::MAX)
            .await
            .unwrap()
            .to_vec();
        Res {
            status,
            headers,
            body,
        }
    }

    async fn get(&self, uri: &str) -> Res {
        self.send(Request::get(uri).body(Body::empty()).unwrap())
            .await
    }

    async fn json(&self, uri: &str) -> Value {
        let r = self.get(uri).await;
        assert_eq!(r.status, StatusCode::OK, "{uri}");
        serde_json::from_slice(&r.body).unwrap()
    }
}

fn header(r: &Res, name: header::HeaderName) -> &str {
    r.headers
        .get(&name)
        .unwrap_or_else(|| panic!("missing header {name}"))
        .to_str()
        .unwrap()
}

/// The URLs in `src="…"` / `href="…"` attributes of HTML.
fn html_refs(html: &str) -> Vec<String> {
    let mut out = Vec::new();
    for attr in ["src=\"", "href=\""] {
        let mut rest = html;
        while let Some(i) = rest.find(attr) {
            rest = &rest[i + attr.len()..];
            let end = rest.find('"').unwrap();
            out.push(rest[..end].to_string());
            rest = &rest[end..];
        }
    }
    out
}

/// The specifiers of static `import … from '…'` / `import '…'` in JS.
fn js_imports(js: &str) -> Vec<String> {
    let mut out = Vec::new();
    for line in js.lines() {
        let l = line.trim_start();
        if !l.starts_with("import ") && !l.starts_with("export ") {
            continue;
        }
        if !(l.contains(" from ") || l.starts_with("import '") || l.starts_with("import \"")) {
            continue;
        }
        let q = l.rfind(['\'', '"']).unwrap();
        let open = l[..q].rfind(['\'', '"']).unwrap();
        out.push(l[open + 1..q].to_string());
    }
    out
}

/// `spec` relative to the URL path `base` (both absolute paths on this host).
fn resolve(base: &str, spec: &str) -> String {
    if spec.starts_with('/') {
        return spec.to_string();
    }
    let mut parts: Vec<&str> = base.split('/').collect();
    parts.pop();
    for seg in spec.split('/') {
        match seg {
            "." => {}
            ".." => {
                parts.pop();
            }
            s => parts.push(s),
        }
    }
    parts.join("/")
}

/// Every `http://` or `https://` URL in a text.
fn absolute_urls(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    for scheme in ["http://", "https://"] {
        let mut rest = text;
        while let Some(i) = rest.find(scheme) {
            let tail = &rest[i..];
            let end = tail
                .find(|c: char| c.is_whitespace() || "\"'`)<>".contains(c))
                .unwrap_or(tail.len());
            out.push(tail[..end].to_string());
            rest = &tail[scheme.len()..];
        }
    }
    out
}

#[tokio::test]
async fn the_page_and_every_asset_it_needs_are_served_locally() {
    let app = App::new();
    let page = app.get("/").await;
    assert_eq!(page.status, StatusCode::OK);
    assert_eq!(
        header(&page, header::CONTENT_TYPE),
        "text/html; charset=utf-8"
    );
    let html = String::from_utf8(page.body.clone()).unwrap();
    assert!(html.starts_with("<!doctype html>"), "{}", &html[..40]);
    assert!(html.contains("<title>relmo"));

    // Walk the page's references and the JS imports, breadth first.
    let mut seen = BTreeSet::new();
    let mut queue: VecDeque<String> = html_refs(&html)
        .into_iter()
        .filter(|u| u.starts_with("/ui/"))
        .collect();
    assert!(
        queue.iter().any(|u| u.ends_with(".css")) && queue.iter().any(|u| u.ends_with(".js")),
        "the page links its stylesheet and script: {queue:?}"
    );
    while let Some(url) = queue.pop_front() {
        if !seen.insert(url.clone()) {
            continue;
        }
        let r = app.get(&url).await;
        assert_eq!(r.status, StatusCode::OK, "{url}");
        let want = if url.ends_with(".js") {
            "text/javascript; charset=utf-8"
        } else if url.ends_with(".css") {
            "text/css; charset=utf-8"
        } else {
            panic!("unexpected asset kind {url}")
        };
        assert_eq!(header(&r, header::CONTENT_TYPE), want, "{url}");
        assert_eq!(header(&r, header::CACHE_CONTROL), "no-cache", "{url}");
        assert!(!r.body.is_empty(), "{url}");
        if url.ends_with(".js") {
            let js = String::from_utf8(r.body).unwrap();
            for spec in js_imports(&js) {
                assert!(
                    spec.starts_with("./") || spec.starts_with("../") || spec.starts_with('/'),
                    "{url} imports {spec}: only local modules are allowed"
                );
                queue.push_back(resolve(&url, &spec));
            }
        }
    }
    // Every module of ui/js is reachable from the page, and the server
    // embeds exactly the files on disk.
    let on_disk: BTreeSet<String> = walk(&Path::new(env!("CARGO_MANIFEST_DIR")).join("ui"))
        .into_iter()
        .filter(|p| !p.starts_with("tests/"))
        .collect();
    let embedded: BTreeSet<String> = relmo::http::ui::asset_paths().map(String::from).collect();
    assert_eq!(embedded, on_disk, "src/http/ui.rs embeds every file of ui/");
    let mut reached: BTreeSet<String> = seen
        .iter()
        .map(|u| u.trim_start_matches("/ui/").to_string())
        .collect();
    reached.insert("index.html".into());
    assert_eq!(reached, embedded, "every embedded file is used by the page");
}

/// Files under `dir`, relative, `/`-separated.
fn walk(dir: &Path) -> Vec<String> {
    let mut out = Vec::new();
    let mut stack: Vec<PathBuf> = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p
                    .strip_prefix(dir)
                    .unwrap()
                    .to_string_lossy()
                    .replace('\\', "/");
                out.push(rel);
            }
        }
    }
    out
}

#[tokio::test]
async fn no_asset_references_another_host() {
    let app = App::new();
    let mut checked = 0;
    for path in relmo::http::ui::asset_paths() {
        let r = app.get(&format!("/ui/{path}")).await;
        assert_eq!(r.status, StatusCode::OK, "{path}");
        let text = String::from_utf8(r.body).unwrap();
        let urls = absolute_urls(&text);
        assert!(urls.is_empty(), "ui/{path} references {urls:?}");
        for bad in [
            "//cdn",
            "@import url(",
            "fonts.googleapis",
            "unpkg",
            "jsdelivr",
        ] {
            assert!(!text.contains(bad), "ui/{path} contains {bad}");
        }
        checked += 1;
    }
    assert!(checked >= 3);
    // The check itself finds what it should.
    assert_eq!(
        absolute_urls("<script src=\"https://cdn.example.org/x.js\"></script>"),
        ["https://cdn.example.org/x.js"]
    );
}

/// `/docs` (Swagger UI): its page and the script that configures it name
/// no other host, and the online validator (which sends the spec's URL to
/// validator.swagger.io whenever the page is not on localhost) is off.
/// `ui/tests/docs.test.mjs` opens it in Chromium under a lab host name.
#[tokio::test]
async fn the_api_docs_page_is_air_gapped() {
    let app = App::new();
    let page = app.get("/docs/").await;
    assert_eq!(page.status, StatusCode::OK);
    let init = app.get("/docs/swagger-initializer.js").await;
    assert_eq!(init.status, StatusCode::OK);
    for (name, r) in [("index.html", &page), ("swagger-initializer.js", &init)] {
        let text = String::from_utf8_lossy(&r.body);
        let urls = absolute_urls(&text);
        assert!(urls.is_empty(), "/docs/{name} names {urls:?}");
    }
    let init = String::from_utf8_lossy(&init.body);
    assert!(
        init.contains(r#""validatorUrl": "none""#),
        "the validator is not off:\n{init}"
    );
    assert!(init.contains(r#""url": "/openapi.json""#), "{init}");
}

#[tokio::test]
async fn etags_revalidate_and_unknown_files_are_json_404() {
    let app = App::new();
    let a = app.get("/ui/js/app.js").await;
    let etag = header(&a, header::ETAG).to_string();
    assert!(etag.starts_with("W/\"") && etag.len() == 36, "{etag}");
    let b = app.get("/ui/style.css").await;
    assert_ne!(header(&b, header::ETAG), etag, "tags differ per file");
    let again = app.get("/ui/js/app.js").await;
    assert_eq!(header(&again, header::ETAG), etag, "stable tag");

    let r = app
        .send(
            Request::get("/ui/js/app.js")
                .header(header::IF_NONE_MATCH, &etag)
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert_eq!(r.status, StatusCode::NOT_MODIFIED);
    assert!(r.body.is_empty());
    let strong = etag.trim_start_matches("W/");
    let r = app
        .send(
            Request::get("/ui/js/app.js")
                .header(header::IF_NONE_MATCH, format!("\"x\", {strong}"))
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert_eq!(r.status, StatusCode::NOT_MODIFIED, "weak comparison, lists");
    let r = app
        .send(
            Request::get("/ui/js/app.js")
                .header(header::IF_NONE_MATCH, "W/\"0000\"")
                .body(Body::empty())
                .unwrap(),
        )
        .await;
    assert_eq!(r.status, StatusCode::OK);
    assert_eq!(r.body, a.body);

    for uri in [
        "/ui/nope.js",
        "/ui/../Cargo.toml",
        "/nothing-here",
        "/v1/nothing",
    ] {
        let r = app.get(uri).await;
        assert_eq!(r.status, StatusCode::NOT_FOUND, "{uri}");
        let v: Value = serde_json::from_slice(&r.body).unwrap();
        assert_eq!(v["code"], "not_found", "{uri}");
    }
    // The rest of the server is unchanged.
    assert_eq!(app.json("/healthz").await["status"], "ok");
    assert!(app.json("/openapi.json").await["paths"]["/v1/motions"].is_object());
    let spec = app.json("/openapi.json").await;
    assert!(
        spec["paths"].get("/").is_none(),
        "the UI is outside the API spec"
    );
    let docs = app.get("/docs/").await;
    assert_eq!(docs.status, StatusCode::OK);
    assert_eq!(app.json("/v1/features").await["n_features"], 39);
}

fn fixture(name: &str) -> Vec<u8> {
    std::fs::read(
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/fixtures")
            .join(name),
    )
    .unwrap()
}

async fn upload_stick(app: &App) -> String {
    let boundary = "ui-assets-boundary";
    let mut body = Vec::new();
    for (field, file, bytes) in [
        ("motion", "stick.amc", fixture("stick.amc")),
        ("skeleton", "stick.asf", fixture("stick.asf")),
    ] {
        body.extend_from_slice(
            format!("--{boundary}\r\nContent-Disposition: form-data; name=\"{field}\"; filename=\"{file}\"\r\n\r\n").as_bytes(),
        );
        body.extend_from_slice(&bytes);
        body.extend_from_slice(b"\r\n");
    }
    body.extend_from_slice(format!("--{boundary}--\r\n").as_bytes());
    let r = app
        .send(
            Request::post("/v1/motions")
                .header(
                    "content-type",
                    format!("multipart/form-data; boundary={boundary}"),
                )
                .body(Body::from(body))
                .unwrap(),
        )
        .await;
    assert_eq!(r.status, StatusCode::ACCEPTED);
    let task: Value = serde_json::from_slice(&r.body).unwrap();
    let id = task["id"].as_str().unwrap().to_string();
    let start = Instant::now();
    loop {
        let t = app.json(&format!("/v1/tasks/{id}")).await;
        if t["state"] == "succeeded" {
            return t["motion_ids"][0].as_str().unwrap().to_string();
        }
        assert_ne!(t["state"], "failed", "{t}");
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "task did not finish"
        );
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}

fn dist(a: &Value, b: &Value) -> f64 {
    (0..3)
        .map(|k| (a[k].as_f64().unwrap() - b[k].as_f64().unwrap()).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[tokio::test]
async fn trajectories_name_the_parent_of_every_point() {
    let app = App::new();
    let id = upload_stick(&app).await;

    // Standard joints: the standard tree, by name.
    let tr = app.json(&format!("/v1/motions/{id}/trajectories")).await;
    let names: Vec<&str> = tr["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let parents = tr["parents"].as_array().unwrap();
    assert_eq!(parents.len(), names.len());
    let parent_of = |n: &str| -> Option<&str> {
        let j = names.iter().position(|x| *x == n).unwrap();
        parents[j].as_u64().map(|p| names[p as usize])
    };
    assert_eq!(parent_of("root"), None);
    for (child, parent) in [
        ("lhip", "root"),
        ("rknee", "rhip"),
        ("lankle", "lknee"),
        ("rtoes", "rankle"),
        ("belly", "root"),
        ("chest", "belly"),
        ("neck", "chest"),
        ("head", "neck"),
        ("headtop", "head"),
        ("lshoulder", "neck"),
        ("relbow", "rshoulder"),
        ("lwrist", "lelbow"),
        ("rfingers", "rwrist"),
    ] {
        assert_eq!(parent_of(child), Some(parent), "{child}");
    }
    // The limbs are rigid: thigh and shin keep their length on every frame.
    let pos = tr["positions"].as_array().unwrap();
    let ix = |n: &str| names.iter().position(|x| *x == n).unwrap();
    for (a, b) in [
        ("lknee", "lhip"),
        ("rankle", "rknee"),
        ("lelbow", "lshoulder"),
    ] {
        let l0 = dist(&pos[0][ix(a)], &pos[0][ix(b)]);
        assert!(l0 > 0.05, "{a}-{b} is a real bone");
        for f in pos {
            assert!((dist(&f[ix(a)], &f[ix(b)]) - l0).abs() < 1e-4, "{a}-{b}");
        }
    }

    // joints=all: every extra point's parent is its ASF parent, and every
    // such bone keeps its length (ASF bones are rigid).
    let all = app
        .json(&format!("/v1/motions/{id}/trajectories?joints=all"))
        .await;
    let names: Vec<&str> = all["joints"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let parents = all["parents"].as_array().unwrap();
    assert_eq!(parents.len(), names.len());
    assert!(names.len() > 22);
    let asf_parent = |n: &str| -> Option<&'static str> {
        Some(match n {
            "lfemur" => "lhipjoint",
            "ltibia" => "lfemur",
            "lfoot" => "ltibia",
            "lowerback" => "root",
            "upperback" => "lowerback",
            "thorax" => "upperback",
            "lowerneck" => "thorax",
            "upperneck" => "lowerneck",
            "head_bone" => "upperneck",
            "lclavicle_bone" => "thorax",
            "lhumerus" => "lclavicle_bone",
            "lthumb" => "lwrist",
            "rthumb" => "rwrist",
            _ => return None,
        })
    };
    let pos = all["positions"].as_array().unwrap();
    let mut checked = 0;
    for (j, n) in names.iter().enumerate().skip(22) {
        let p = parents[j].as_u64().map(|p| names[p as usize]);
        if let Some(want) = asf_parent(n) {
            assert_eq!(p, Some(want), "parent of {n}");
            checked += 1;
        }
        let p = parents[j]
            .as_u64()
            .unwrap_or_else(|| panic!("{n} has a parent")) as usize;
        let l0 = dist(&pos[0][j], &pos[0][p]);
        for f in pos {
            assert!(
                (dist(&f[j], &f[p]) - l0).abs() < 1e-4,
                "bone {n} keeps its length"
            );
        }
    }
    assert!(checked >= 10, "{names:?}");
}
