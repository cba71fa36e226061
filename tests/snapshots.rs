//! Published snapshots (issue 16, item 3): queries during an ingest see one
//! whole snapshot each, older or newer, never a mix and never a partial
//! one; a task that says it succeeded has its motions in queries; the
//! index comes back from its document records after a restart, equal to
//! the snapshot the publisher updated change by change.

mod common;

use std::collections::HashSet;
use std::sync::Arc;

use common::app::App;
use serde_json::{json, Value};

/// `n` distinct variants of the stick motion (identical frames, so each
/// one matches an example taken from any other) and the skeleton.
fn variants(ns: std::ops::Range<usize>) -> Vec<(String, Vec<u8>)> {
    ns.map(|n| (format!("v{n}.amc"), common::stick_variant(n, 60)))
        .collect()
}

async fn upload(app: &App, files: &[(String, Vec<u8>)]) -> Value {
    let skel = std::fs::read(common::fixture("stick.asf")).unwrap();
    let mut parts: Vec<(&str, Option<&str>, Vec<u8>)> = files
        .iter()
        .map(|(name, b)| ("motion", Some(name.as_str()), b.clone()))
        .collect();
    parts.push(("skeleton", Some("stick.asf"), skel));
    app.ingest(&parts).await
}

/// The motions an exact query by `example` finds, checking that every hit
/// names a motion (a snapshot mixing two states would not).
async fn found(app: &App, example: &str) -> HashSet<String> {
    let (s, r) = app
        .post_json(
            "/v1/queries",
            json!({"example": {"motion_id": example}, "mode": "exact", "limit": 1000}),
        )
        .await;
    assert_eq!(s, 200, "{r}");
    let hits = r["hits"].as_array().unwrap();
    assert_eq!(hits.len() as u64, r["n_hits"].as_u64().unwrap().min(1000));
    hits.iter()
        .map(|h| {
            assert!(
                h["name"].as_str().is_some_and(|n| n.ends_with(".amc")),
                "a hit without its motion's name: {h}"
            );
            h["motion_id"].as_str().unwrap().to_string()
        })
        .collect()
}

/// The hits of a query by a stored motion, in their order.
async fn answer(app: &App, example: &str, mode: &str) -> Value {
    let (s, r) = app
        .post_json(
            "/v1/queries",
            json!({"example": {"motion_id": example, "to_frame": 40}, "mode": mode, "limit": 1000}),
        )
        .await;
    assert_eq!(s, 200, "{r}");
    assert!(r["n_hits"].as_u64().unwrap() > 1, "{r}");
    r["hits"].clone()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn queries_during_an_ingest_see_whole_snapshots_that_only_grow() {
    let dir = tempfile::tempdir().unwrap();
    let app = Arc::new(App::open(App::config(dir.path(), |_| {})));
    let first = upload(&app, &variants(0..1)).await;
    assert_eq!(first["state"], "succeeded", "{first}");
    let example = first["motion_ids"][0].as_str().unwrap().to_string();

    let writer = {
        let (app, example) = (app.clone(), example.clone());
        tokio::spawn(async move {
            let mut stored = vec![example.clone()];
            for k in 0..8 {
                let t = upload(&app, &variants(1 + 5 * k..6 + 5 * k)).await;
                assert_eq!(t["state"], "succeeded", "{t}");
                stored.extend(
                    t["motion_ids"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|v| v.as_str().unwrap().to_string()),
                );
                // Read your writes: a finished task's motions are in queries.
                let now = found(&app, &example).await;
                assert!(
                    stored.iter().all(|id| now.contains(id)),
                    "a succeeded task's motions are missing from queries"
                );
            }
            stored
        })
    };
    let mut last: HashSet<String> = HashSet::new();
    let mut queries = 0;
    while !writer.is_finished() {
        let now = found(&app, &example).await;
        assert!(
            last.is_subset(&now),
            "a later query saw fewer motions ({} after {})",
            now.len(),
            last.len()
        );
        last = now;
        queries += 1;
    }
    let stored = writer.await.unwrap();
    assert_eq!(stored.len(), 41);
    assert!(queries > 0);
    let all = found(&app, &example).await;
    assert_eq!(all, stored.iter().cloned().collect::<HashSet<_>>());

    // Deleted: gone from the next query, from the answer on.
    let (s, _) = app.delete(&format!("/v1/motions/{}", stored[3])).await;
    assert_eq!(s, 204);
    assert!(!found(&app, &example).await.contains(&stored[3]));

    // The snapshot the publisher kept updating (deltas: added, removed)
    // answers as the one built anew from the records at open.
    let updated = app.engine.searcher();
    assert_eq!(updated.documents().len(), 40);
    let mut answers = Vec::new();
    for ex in [&stored[0], &stored[17], &stored[40]] {
        for mode in ["exact", "fuzzy", "adaptive"] {
            answers.push(answer(&app, ex, mode).await);
        }
    }

    // Restarted: the index comes back from its records, whole.
    let app = Arc::try_unwrap(app).ok().expect("the only handle");
    app.close().await;
    let app = App::open(App::config(dir.path(), |_| {}));
    assert_eq!(app.engine.searcher().documents(), updated.documents());
    let mut k = 0;
    for ex in [&stored[0], &stored[17], &stored[40]] {
        for mode in ["exact", "fuzzy", "adaptive"] {
            assert_eq!(answer(&app, ex, mode).await, answers[k], "{mode} by {ex}");
            k += 1;
        }
    }
    let back = found(&app, &example).await;
    assert_eq!(back.len(), 40);
    assert!(!back.contains(&stored[3]));
    app.close().await;
}
