//! The store's files are the source of truth: the database is rebuilt from
//! `blobs/` alone, bad items are skipped and reported, damaged blobs are
//! errors (never wrong data), a delete racing a re-upload never orphans a
//! motion, and a full queue or in-flight budget answers 503 with
//! Retry-After and keeps nothing. In-process (no binary, no corpus).

mod common;

use std::path::Path;

use axum::http::StatusCode;
use common::app::App;
use serde_json::Value;

use common::stick_variant_upload as stick;

/// The catalogue without what a rebuild may recompute: records by id.
fn catalogue(motions: &[Value]) -> Vec<Value> {
    let mut v: Vec<Value> = motions.to_vec();
    v.sort_by(|a, b| a["id"].as_str().cmp(&b["id"].as_str()));
    v
}

async fn features_of(app: &App, motions: &[Value]) -> Vec<Value> {
    let mut out = Vec::new();
    for m in catalogue(motions) {
        let id = m["id"].as_str().unwrap();
        let (s, f) = app.get(&format!("/v1/motions/{id}/features")).await;
        assert_eq!(s, StatusCode::OK, "{f}");
        out.push(f);
    }
    out
}

fn blob_path(dir: &Path, hash: &str) -> std::path::PathBuf {
    dir.join("blobs").join(&hash[..2]).join(hash)
}

#[tokio::test]
async fn reindex_rebuilds_the_whole_store_from_the_blobs_alone() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    // An AMC with its ASF, a label and a frame-rate override; a second one on
    // the stored skeleton with a display name; a template learnt from them.
    let mut first = stick(1, 40, "walk");
    first.push(("fps", None, b"60".to_vec()));
    let t = app.ingest(&first).await;
    assert_eq!(t["state"], "succeeded", "{t}");
    let m1 = app.motions().await[0].clone();
    let sid = m1["skeleton_id"].as_str().unwrap().to_string();
    let t = app
        .ingest(&[
            ("motion", Some("b.amc"), common::stick_variant(2, 30)),
            ("skeleton_id", None, sid.as_bytes().to_vec()),
            ("name", None, b"second take".to_vec()),
            ("label", None, b"jump".to_vec()),
        ])
        .await;
    assert_eq!(t["state"], "succeeded", "{t}");
    let (s, tpl) = app
        .post_json(
            "/v1/templates",
            serde_json::json!({"name": "walk", "examples": [{"motion_id": m1["id"]}]}),
        )
        .await;
    assert_eq!(s, StatusCode::CREATED, "{tpl}");
    let before = catalogue(&app.motions().await);
    let before_features = features_of(&app, &before).await;
    let (_, before_templates) = app.get("/v1/templates").await;
    app.close().await;

    std::fs::remove_dir_all(dir.path().join("db")).unwrap();
    let report = relmo::engine::rebuild(&cfg).unwrap();
    assert_eq!(
        (
            report.motions,
            report.skeletons,
            report.templates,
            report.skipped.len()
        ),
        (2, 1, 1, 0),
        "{report:?}"
    );

    let app = App::open(cfg);
    let after = catalogue(&app.motions().await);
    assert_eq!(after, before);
    assert_eq!(features_of(&app, &after).await, before_features);
    assert_eq!(app.get("/v1/templates").await.1, before_templates);
    // The index came back too: the motion finds itself.
    let (s, q) = app
        .post_json(
            "/v1/queries",
            serde_json::json!({"example": {"motion_id": m1["id"]}, "mode": "fuzzy"}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{q}");
    assert!(q["hits"]
        .as_array()
        .unwrap()
        .iter()
        .any(|h| h["motion_id"] == m1["id"]));
    app.close().await;
}

/// A C3D motion is rebuilt from its blob alone as it was stored: the
/// marker map and gap recorded in its sidecar are applied again. The same
/// bytes with another gap are another motion with other features, so a
/// rebuild that forgot the recorded gap would give it the wrong ones.
#[tokio::test]
async fn a_c3d_motion_is_rebuilt_with_its_recorded_marker_map_and_gap() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    let bytes = common::c3d_file("plug-in-gait", 150, 4, true);
    let t = app
        .ingest(&[
            ("motion", Some("a.c3d"), bytes.clone()),
            ("marker_map", None, b"plug-in-gait".to_vec()),
            ("max_gap_s", None, b"0.5".to_vec()),
            ("label", None, b"walk".to_vec()),
        ])
        .await;
    assert_eq!(t["state"], "succeeded", "{t}");
    // The same file, the map guessed and the default gap.
    let t = app
        .ingest(&[("motion", Some("a.c3d"), bytes.clone())])
        .await;
    assert_eq!(t["state"], "succeeded", "{t}");
    let before = catalogue(&app.motions().await);
    assert_eq!(before.len(), 2, "{before:?}");
    let gaps: Vec<f64> = before
        .iter()
        .map(|m| m["max_gap_s"].as_f64().unwrap())
        .collect();
    assert!(gaps.contains(&0.5) && gaps.contains(&0.1), "{gaps:?}");
    assert!(before.iter().all(|m| m["marker_map"] == "plug-in-gait"));
    let before_features = features_of(&app, &before).await;
    assert_ne!(
        before_features[0]["rows"], before_features[1]["rows"],
        "the gap changes the features"
    );
    let traj = |id: &str| format!("/v1/motions/{id}/trajectories?joints=all");
    let mut before_traj = Vec::new();
    for m in &before {
        before_traj.push(app.get(&traj(m["id"].as_str().unwrap())).await.1);
    }
    app.close().await;

    std::fs::remove_dir_all(dir.path().join("db")).unwrap();
    let report = relmo::engine::rebuild(&cfg).unwrap();
    assert_eq!((report.motions, report.skipped.len()), (2, 0), "{report:?}");
    let app = App::open(cfg);
    let after = catalogue(&app.motions().await);
    assert_eq!(after, before);
    assert_eq!(features_of(&app, &after).await, before_features);
    for (m, b) in after.iter().zip(&before_traj) {
        assert_eq!(&app.get(&traj(m["id"].as_str().unwrap())).await.1, b);
    }
    app.close().await;
}

#[tokio::test]
async fn a_rebuild_skips_bad_items_and_reports_each() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    for n in 0..4 {
        assert_eq!(app.ingest(&stick(n, 20, "x")).await["state"], "succeeded");
    }
    let motions = catalogue(&app.motions().await);
    app.close().await;
    // One blob damaged, one missing, one record unreadable.
    let b0 = motions[0]["motion_blob"].as_str().unwrap();
    std::fs::write(blob_path(dir.path(), b0), b"# not what was stored\n").unwrap();
    let b1 = motions[1]["motion_blob"].as_str().unwrap();
    std::fs::remove_file(blob_path(dir.path(), b1)).unwrap();
    std::fs::write(dir.path().join("blobs/records/zzz.json"), b"{ not json").unwrap();
    std::fs::remove_dir_all(dir.path().join("db")).unwrap();

    let report = relmo::engine::rebuild(&cfg).unwrap();
    assert_eq!(report.motions, 2, "{report:?}");
    assert_eq!(report.skipped.len(), 3, "{report:?}");
    let text = format!("{:?}", report.skipped);
    assert!(
        text.contains("damaged") && text.contains("missing") && text.contains("zzz.json"),
        "{text}"
    );
    let app = App::open(cfg);
    let ids: Vec<Value> = app
        .motions()
        .await
        .iter()
        .map(|m| m["id"].clone())
        .collect();
    assert_eq!(
        ids,
        vec![motions[2]["id"].clone(), motions[3]["id"].clone()]
    );
    app.close().await;
}

#[tokio::test]
async fn a_damaged_blob_is_a_clear_error_never_wrong_data() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |_| {}));
    assert_eq!(app.ingest(&stick(7, 20, "x")).await["state"], "succeeded");
    let m = app.motions().await[0].clone();
    let blob = m["motion_blob"].as_str().unwrap();
    let mut bytes = std::fs::read(blob_path(dir.path(), blob)).unwrap();
    // One digit changed: still a valid AMC, with other angles.
    let i = bytes
        .iter()
        .rposition(|b| b.is_ascii_digit() && *b != b'9')
        .unwrap();
    bytes[i] += 1;
    std::fs::write(blob_path(dir.path(), blob), &bytes).unwrap();
    let (s, e) = app
        .get(&format!(
            "/v1/motions/{}/trajectories",
            m["id"].as_str().unwrap()
        ))
        .await;
    assert_eq!(s, StatusCode::INTERNAL_SERVER_ERROR, "{e}");
    assert_eq!(e["code"], "damaged_store", "{e}");
    let text = e.to_string();
    assert!(!text.contains(&dir.path().display().to_string()), "{text}");
    app.close().await;
}

#[tokio::test]
async fn a_delete_racing_a_reupload_of_the_same_bytes_never_orphans_a_motion() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = std::sync::Arc::new(App::open(cfg.clone()));
    let rounds = std::env::var("RELMO_RACE_ROUNDS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(100);
    for round in 0..rounds {
        let parts = stick(round % 3, 12, "race");
        let t = app.ingest(&parts).await;
        let id = t["motion_ids"]
            .get(0)
            .or_else(|| t["duplicates"].get(0))
            .and_then(|v| v.as_str())
            .unwrap()
            .to_string();
        let (a, b) = (app.clone(), app.clone());
        let del = tokio::spawn(async move { a.delete(&format!("/v1/motions/{id}")).await.0 });
        let up = tokio::spawn(async move { b.upload(&parts).await });
        let ds = del.await.unwrap();
        assert!(
            ds == StatusCode::NO_CONTENT || ds == StatusCode::NOT_FOUND,
            "{ds}"
        );
        let (us, ut, _) = up.await.unwrap();
        assert_eq!(us, StatusCode::ACCEPTED, "{ut}");
        let done = app.wait_task(ut["id"].as_str().unwrap()).await;
        // The acknowledged re-upload was stored (or found stored): its blob
        // was never taken away by the delete.
        assert_eq!(done["state"], "succeeded", "round {round}: {done}");
        // Whatever the order, every listed motion has its file.
        for m in app.motions().await {
            let id = m["id"].as_str().unwrap();
            let (s, tr) = app.get(&format!("/v1/motions/{id}/trajectories")).await;
            assert_eq!(
                s,
                StatusCode::OK,
                "round {round}: motion {id} lost its file: {tr}"
            );
        }
    }
    let listed = catalogue(&app.motions().await);
    let app = std::sync::Arc::try_unwrap(app).ok().unwrap();
    app.close().await;
    std::fs::remove_dir_all(dir.path().join("db")).unwrap();
    let report = relmo::engine::rebuild(&cfg).unwrap();
    assert!(report.skipped.is_empty(), "{report:?}");
    assert_eq!(report.motions, listed.len());
}

#[tokio::test]
async fn a_full_queue_answers_503_with_retry_after_and_keeps_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |c| {
        c.ingest.queue_capacity = 1;
        c.ingest.workers = 1;
        c.ingest.retry_after_s = 3;
    }));
    // A task long enough to still be running when the next upload comes.
    let mut big = vec![(
        "skeleton",
        Some("stick.asf"),
        std::fs::read(common::fixture("stick.asf")).unwrap(),
    )];
    for n in 0..150 {
        big.push((
            "motion",
            Some("s.amc"),
            common::stick_variant(1000 + n, 3000),
        ));
    }
    let (s, t, _) = app.upload(&big).await;
    assert_eq!(s, StatusCode::ACCEPTED, "{t}");
    let blobs_before = count_files(&dir.path().join("blobs"));
    let (s, e, h) = app.upload(&stick(1, 12, "late")).await;
    assert_eq!(s, StatusCode::SERVICE_UNAVAILABLE, "{e}");
    assert_eq!(e["code"], "overloaded");
    assert_eq!(h.get("retry-after").unwrap(), "3");
    assert_eq!(count_files(&dir.path().join("blobs")), blobs_before);
    let done = app.wait_task(t["id"].as_str().unwrap()).await;
    assert_eq!(done["state"], "succeeded", "{done}");
    // The place is free again.
    assert_eq!(
        app.ingest(&stick(1, 12, "late")).await["state"],
        "succeeded"
    );
    app.close().await;
}

#[tokio::test]
async fn a_spent_in_flight_budget_answers_503_and_a_body_larger_than_it_413() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |c| c.ingest.max_inflight_mb = 4));
    let held = app.engine.admit(4 << 20).unwrap();
    let (s, e, h) = app.upload(&stick(1, 12, "x")).await;
    assert_eq!(s, StatusCode::SERVICE_UNAVAILABLE, "{e}");
    assert!(h.get("retry-after").is_some());
    drop(held);
    assert_eq!(app.ingest(&stick(1, 12, "x")).await["state"], "succeeded");
    let mut parts = stick(2, 12, "x");
    parts.push(("motion", Some("pad.amc"), vec![b'#'; 5 << 20]));
    let (s, e, _) = app.upload(&parts).await;
    assert_eq!(s, StatusCode::UNPROCESSABLE_ENTITY, "{e}");
    assert_eq!(e["details"]["limit"], "ingest.max_inflight_mb", "{e}");
    app.close().await;
}

#[tokio::test]
async fn a_store_of_format_1_is_migrated_with_sidecars_and_can_then_be_rebuilt() {
    // Written by the format-1 layout by hand: records only in sled.
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    assert_eq!(app.ingest(&stick(3, 20, "old")).await["state"], "succeeded");
    let before = catalogue(&app.motions().await);
    app.close().await;
    // Make it look like format 1: no sidecars, version 1.
    for e in std::fs::read_dir(dir.path().join("blobs/records")).unwrap() {
        std::fs::remove_file(e.unwrap().path()).unwrap();
    }
    relmo::store::testing::downgrade_to_format_1(dir.path());
    let app = App::open(cfg.clone());
    assert_eq!(catalogue(&app.motions().await), before);
    app.close().await;
    std::fs::remove_dir_all(dir.path().join("db")).unwrap();
    let report = relmo::engine::rebuild(&cfg).unwrap();
    assert_eq!((report.motions, report.skipped.len()), (1, 0), "{report:?}");
}

fn count_files(dir: &Path) -> usize {
    let mut n = 0;
    for e in walk(dir) {
        let hidden = e
            .file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if e.is_file() && !hidden {
            n += 1;
        }
    }
    n
}

fn walk(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut out = Vec::new();
    if let Ok(rd) = std::fs::read_dir(dir) {
        for e in rd.flatten() {
            let p = e.path();
            if p.is_dir() {
                out.extend(walk(&p));
            } else {
                out.push(p);
            }
        }
    }
    out
}

fn relmo(args: &[&std::ffi::OsStr]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_relmo"))
        .args(args)
        .output()
        .unwrap()
}

#[tokio::test]
async fn backup_and_restore_give_back_the_same_store() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    for n in 0..3 {
        assert_eq!(app.ingest(&stick(n, 20, "b")).await["state"], "succeeded");
    }
    let m0 = app.motions().await[0].clone();
    let (s, _) = app
        .post_json(
            "/v1/templates",
            serde_json::json!({"name": "b", "examples": [{"motion_id": m0["id"]}]}),
        )
        .await;
    assert_eq!(s, StatusCode::CREATED);
    let before = catalogue(&app.motions().await);
    let before_features = features_of(&app, &before).await;
    // Taken while the engine is open, as a running server's would be.
    let out = tempfile::tempdir().unwrap();
    let backup = out.path().join("b");
    let o = relmo(&[
        "backup".as_ref(),
        "--data-dir".as_ref(),
        dir.path().as_os_str(),
        backup.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    app.close().await;

    let new = out.path().join("restored");
    let o = relmo(&[
        "restore".as_ref(),
        backup.as_os_str(),
        "--data-dir".as_ref(),
        new.as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("3 motions") && text.contains("1 templates"),
        "{text}"
    );
    // Restoring over a store is refused.
    let o = relmo(&[
        "restore".as_ref(),
        backup.as_os_str(),
        "--data-dir".as_ref(),
        new.as_os_str(),
    ]);
    assert!(!o.status.success());

    let app = App::open(App::config(&new, |_| {}));
    assert_eq!(catalogue(&app.motions().await), before);
    assert_eq!(features_of(&app, &before).await, before_features);
    assert_eq!(app.get("/v1/templates").await.1["total"].as_u64(), Some(1));
    app.close().await;
}

#[tokio::test]
async fn relmo_reindex_rebuilds_a_deleted_database_and_lists_what_it_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    for n in 0..3 {
        assert_eq!(app.ingest(&stick(n, 20, "r")).await["state"], "succeeded");
    }
    let motions = catalogue(&app.motions().await);
    app.close().await;
    let b = motions[1]["motion_blob"].as_str().unwrap();
    std::fs::remove_file(blob_path(dir.path(), b)).unwrap();
    std::fs::remove_dir_all(dir.path().join("db")).unwrap();
    let o = relmo(&[
        "reindex".as_ref(),
        "--data-dir".as_ref(),
        dir.path().as_os_str(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(
        text.contains("2 motions") && text.contains("1 item(s) skipped"),
        "{text}"
    );
    assert!(
        text.contains(&format!(
            ".jsonl:1 (motion {})",
            motions[1]["id"].as_str().unwrap()
        )),
        "{text}"
    );
}

#[tokio::test]
async fn a_database_that_does_not_open_is_kept_aside_and_rebuilt_from_the_files() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    for n in 0..3 {
        assert_eq!(app.ingest(&stick(n, 20, "d")).await["state"], "succeeded");
    }
    let before = catalogue(&app.motions().await);
    app.close().await;
    // Garbage over every file of the database.
    let mut damaged = Vec::new();
    for p in walk(&dir.path().join("db")) {
        let len = std::fs::metadata(&p).unwrap().len() as usize;
        std::fs::write(&p, vec![0xa5u8; len.max(64)]).unwrap();
        damaged.push(p);
    }
    assert!(!damaged.is_empty());
    let app = App::open(cfg);
    assert_eq!(catalogue(&app.motions().await), before);
    app.close().await;
    let aside: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with("db.damaged-"))
        .collect();
    assert_eq!(aside.len(), 1, "the damaged database is kept");
}

#[tokio::test]
async fn deleting_a_template_that_cannot_exist_is_404_not_500() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |_| {}));
    let (s, e) = app.delete("/v1/templates/%2B").await;
    assert_eq!(s, StatusCode::NOT_FOUND, "{e}");
    app.close().await;
}
