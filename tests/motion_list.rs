//! `GET /v1/motions` at archive scale: text search (`q`), the orders
//! (`sort`, `order`), the summed duration and the catalogue's labels,
//! checked against a plain filter and sort of the whole catalogue.

mod common;

use axum::http::StatusCode;
use serde_json::Value;

use common::app::App;

/// (name, label, frames) of the motions the tests store.
const MOTIONS: &[(&str, Option<&str>, usize)] = &[
    ("Zeta hop", Some("hop"), 30),
    ("alpha", Some("Walk"), 12),
    ("beta walk", None, 45),
    ("Hop twice", Some("hop"), 7),
    ("gamma", Some("jump"), 45),
    ("delta", None, 20),
    ("epsilon jump", Some("Walk"), 3),
];

async fn stored(app: &App) -> Vec<Value> {
    for (i, (name, label, frames)) in MOTIONS.iter().enumerate() {
        let mut parts = common::stick_variant_upload(i, *frames, label.unwrap_or(""));
        if label.is_none() {
            parts.retain(|p| p.0 != "label");
        }
        parts.push(("name", None, name.as_bytes().to_vec()));
        let t = app.ingest(&parts).await;
        assert_eq!(t["state"], "succeeded", "{t}");
    }
    let all = app.motions().await;
    assert_eq!(all.len(), MOTIONS.len());
    all
}

fn ids(v: &[Value]) -> Vec<String> {
    v.iter()
        .map(|m| m["id"].as_str().unwrap().to_string())
        .collect()
}

/// Every page of `query` (`&`-joined parameters), `limit` at a time.
async fn pages(app: &App, query: &str, limit: usize) -> (Vec<Value>, Value) {
    let mut out = Vec::new();
    let mut first = Value::Null;
    loop {
        let uri = format!("/v1/motions?{query}&offset={}&limit={limit}", out.len());
        let (s, p) = app.get(&uri).await;
        assert_eq!(s, StatusCode::OK, "{uri}: {p}");
        let r = p["results"].as_array().unwrap();
        out.extend(r.iter().cloned());
        if first.is_null() {
            first = p.clone();
        }
        if r.is_empty() || out.len() >= p["total"].as_u64().unwrap() as usize {
            return (out, first);
        }
    }
}

fn text(m: &Value, k: &str) -> Option<String> {
    m[k].as_str().map(str::to_lowercase)
}

/// The oracle: filter and sort the id-ordered catalogue as documented.
fn expected(all: &[Value], q: Option<&str>, sort: &str, desc: bool) -> Vec<String> {
    let q = q.map(str::to_lowercase);
    let mut kept: Vec<Value> = all
        .iter()
        .filter(|m| {
            q.as_ref().is_none_or(|q| {
                text(m, "name").unwrap().contains(q.as_str())
                    || text(m, "label").is_some_and(|l| l.contains(q.as_str()))
            })
        })
        .cloned()
        .collect();
    kept.sort_by(|a, b| a["id"].as_str().cmp(&b["id"].as_str()));
    let flip = |o: std::cmp::Ordering| if desc { o.reverse() } else { o };
    // A plain insertion sort: stable, so equal keys keep the id order.
    let mut out: Vec<Value> = Vec::new();
    for m in kept {
        let before = |x: &Value| -> bool {
            let o = match sort {
                "id" => flip(x["id"].as_str().cmp(&m["id"].as_str())),
                "name" => flip(text(x, "name").cmp(&text(&m, "name"))),
                "label" => match (text(x, "label"), text(&m, "label")) {
                    (Some(a), Some(b)) => flip(a.cmp(&b)),
                    (Some(_), None) => std::cmp::Ordering::Less,
                    (None, Some(_)) => std::cmp::Ordering::Greater,
                    (None, None) => std::cmp::Ordering::Equal,
                },
                "duration" => flip(
                    x["duration_s"]
                        .as_f64()
                        .unwrap()
                        .total_cmp(&m["duration_s"].as_f64().unwrap()),
                ),
                "created" => flip(x["created_at"].as_u64().cmp(&m["created_at"].as_u64())),
                _ => unreachable!(),
            };
            o != std::cmp::Ordering::Greater
        };
        let at = out.iter().take_while(|x| before(x)).count();
        out.insert(at, m);
    }
    ids(&out)
}

#[tokio::test]
async fn search_sort_and_totals_agree_with_a_plain_filter_and_sort() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |_| {}));
    let all = stored(&app).await;

    for q in [
        None,
        Some("hop"),
        Some("HOP"),
        Some("walk"),
        Some("a"),
        Some("nothing"),
    ] {
        for sort in ["id", "name", "label", "duration", "created"] {
            for desc in [false, true] {
                let mut query = format!("sort={sort}&order={}", if desc { "desc" } else { "asc" });
                if let Some(q) = q {
                    query.push_str(&format!("&q={q}"));
                }
                let want = expected(&all, q, sort, desc);
                // paged two at a time: the pages join into the whole order
                let (got, first) = pages(&app, &query, 2).await;
                assert_eq!(ids(&got), want, "{query}");
                assert_eq!(first["total"], want.len(), "{query}");
                let dur: f64 = all
                    .iter()
                    .filter(|m| want.iter().any(|id| m["id"] == id.as_str()))
                    .map(|m| m["duration_s"].as_f64().unwrap())
                    .sum();
                let got_dur = first["total_duration_s"].as_f64().unwrap();
                assert!((got_dur - dur).abs() < 1e-9, "{query}: {got_dur} vs {dur}");
            }
        }
    }
    // "hop" finds names and labels alike, in any case.
    let hop = expected(&all, Some("hop"), "name", false);
    let names: Vec<&str> = hop
        .iter()
        .map(|id| {
            all.iter().find(|m| m["id"] == id.as_str()).unwrap()["name"]
                .as_str()
                .unwrap()
        })
        .collect();
    assert_eq!(names, ["Hop twice", "Zeta hop"]);
    // Unlabelled motions come last, ascending and descending.
    for order in ["asc", "desc"] {
        let (got, _) = pages(&app, &format!("sort=label&order={order}"), 50).await;
        let labels: Vec<Option<&str>> = got.iter().map(|m| m["label"].as_str()).collect();
        assert_eq!(&labels[5..], [None, None], "{order}");
    }
    // Default: id order; `q` with the label filter; the labels of the whole
    // catalogue whatever the filter.
    let (got, first) = pages(&app, "", 50).await;
    assert_eq!(ids(&got), expected(&all, None, "id", false));
    let (got, first_f) = pages(&app, "label=Walk&q=JUMP", 50).await;
    assert_eq!(got.len(), 1);
    assert_eq!(got[0]["name"], "epsilon jump");
    for p in [&first, &first_f] {
        assert_eq!(
            p["labels"],
            serde_json::json!([
                {"label": "Walk", "n_motions": 2},
                {"label": "hop", "n_motions": 2},
                {"label": "jump", "n_motions": 1},
            ])
        );
    }
    // An empty or blank `q` filters nothing.
    assert_eq!(pages(&app, "q=", 50).await.0.len(), MOTIONS.len());
    assert_eq!(pages(&app, "q=%20%20", 50).await.0.len(), MOTIONS.len());
    app.close().await;
}

#[tokio::test]
async fn bad_sort_order_or_search_text_is_422() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |_| {}));
    let long = "x".repeat(1025);
    for uri in [
        "/v1/motions?sort=size".to_string(),
        "/v1/motions?sort=".to_string(),
        "/v1/motions?order=up".to_string(),
        "/v1/motions?sort=name&order=DESC".to_string(),
        format!("/v1/motions?q={long}"),
        // counted before trimming, as the schema's maxLength counts
        format!("/v1/motions?q=%20{}", "x".repeat(1024)),
    ] {
        let (s, v) = app.get(&uri).await;
        assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{uri}: {v}");
        assert_eq!(v["code"], "invalid_field", "{uri}");
    }
    let (s, v) = app
        .get(&format!("/v1/motions?q={}", "%C3%A9".repeat(1024))) // 1024 characters, 2048 bytes
        .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(v["total"], 0);
    assert_eq!(v["total_duration_s"], 0.0);
    assert_eq!(v["labels"], serde_json::json!([]));
    app.close().await;
}
