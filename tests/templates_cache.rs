//! Issue 16, item 5: templates are served from memory and whole-store
//! retrieval reads the 30 Hz rows of the index snapshot.
//!
//! Every result is compared with a reference computed the way the engine did
//! before it kept anything: the templates decoded from the store's JSON
//! records and prepared with the pure `relmo::templates` functions, and the
//! rows decimated from the store's feature matrices. Changes (learn, edit,
//! delete) are seen by the next request, also while other requests run;
//! stored templates that cannot be matched answer the errors they did.
//! In-process; the real-data test reads the shared corpus (and passes with a
//! notice without it, except under `CI=true`).

mod common;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use axum::http::StatusCode;
use common::app::App;
use relmo::cancel::Cancel;
use relmo::engine::templates::{ExampleRef, TemplateRecord};
use relmo::engine::Engine;
use relmo::features::SubIndex;
use relmo::templates::annotate::{annotate, classify};
use relmo::templates::keyframes::{retrieve_keyframes, KeyframeParams};
use relmo::templates::{extract_hits, HitParams, Matcher, MotionTemplate};
use serde_json::{json, Value};

/// A stick variant (`n` makes its bytes, hence its id, its own) of `frames`
/// frames, at `fps` when given (else the AMC default, 120 Hz).
fn stick(
    n: usize,
    frames: usize,
    fps: Option<f64>,
    label: &str,
) -> Vec<(&'static str, Option<&'static str>, Vec<u8>)> {
    let mut parts = common::stick_variant_upload(n, frames, label);
    if let Some(f) = fps {
        parts.push(("fps", None, f.to_string().into_bytes()));
    }
    parts
}

/// Ingests `parts` and returns the new motion's id.
async fn ingest_one(app: &App, parts: &[(&str, Option<&str>, Vec<u8>)]) -> String {
    let t = app.ingest(parts).await;
    assert_eq!(t["state"], "succeeded", "{t}");
    t["motion_ids"][0].as_str().unwrap().to_string()
}

/// The 30 Hz rows the engine matched before rows came from the index: the
/// stored native-rate matrix, decimated.
fn store_rows(e: &Engine, motion: &str) -> Vec<u64> {
    e.features(motion, None)
        .unwrap()
        .decimate_to(30.0)
        .rows()
        .to_vec()
}

/// The index snapshot once it has every catalogued motion (it may be
/// published a moment after a change).
fn settled_searcher(e: &Engine) -> Arc<relmo::index::Searcher> {
    let t0 = std::time::Instant::now();
    loop {
        let s = e.searcher();
        let motions = e.store().motions().unwrap();
        let names: std::collections::BTreeSet<&str> =
            s.documents().values().map(|d| d.name.as_str()).collect();
        if names.len() == motions.len() && motions.iter().all(|m| names.contains(m.id.as_str())) {
            return s;
        }
        assert!(
            t0.elapsed().as_secs() < 30,
            "the index snapshot lags the catalogue"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// Asserts that the index snapshot holds every catalogued motion's rows
/// exactly as the store's matrices decimate to, and that no defined feature
/// lies outside the sub-indices. Returns the motions checked.
fn assert_index_rows_equal_store_rows(e: &Engine, what: &str) -> usize {
    let searcher = settled_searcher(e);
    let union = SubIndex::ALL
        .map(SubIndex::standard_mask)
        .iter()
        .fold(0, |a, m| a | m);
    let docs: BTreeMap<&str, _> = searcher
        .documents()
        .iter()
        .map(|(d, info)| (info.name.as_str(), (*d, info)))
        .collect();
    let motions = e.store().motions().unwrap();
    for m in &motions {
        let fm = e.features(&m.id, None).unwrap();
        assert_eq!(
            fm.feature_mask() & !union,
            0,
            "{what}: {}: features outside the index",
            m.id
        );
        assert!(
            fm.rows().iter().all(|r| r & !fm.feature_mask() == 0),
            "{what}: {}: bits outside its feature mask",
            m.id
        );
        let want = store_rows(e, &m.id);
        let (doc, info) = docs
            .get(m.id.as_str())
            .unwrap_or_else(|| panic!("{what}: {} is not indexed", m.id));
        assert_eq!(info.n_frames as usize, m.n_frames, "{what}: {}", m.id);
        assert_eq!(info.n_frames_30 as usize, want.len(), "{what}: {}", m.id);
        let got = searcher.frame_rows(*doc, 0, info.n_frames_30 - 1);
        assert_eq!(got, want, "{what}: {} ({} Hz)", m.id, m.fps);
    }
    motions.len()
}

/// The templates as the store holds them, decoded and prepared per
/// request as the engine did before it kept them (in id order).
fn reference_templates(e: &Engine) -> Vec<(TemplateRecord, MotionTemplate, Matcher)> {
    e.store()
        .templates()
        .unwrap()
        .iter()
        .map(|b| {
            let rec: TemplateRecord = serde_json::from_slice(b).unwrap();
            let t = MotionTemplate::try_from(rec.template.clone()).unwrap();
            let m = Matcher::new(&t.quantize(rec.delta));
            (rec, t, m)
        })
        .collect()
}

/// A hit at 30 Hz frames `start..=end` as the engine answers it (JSON):
/// native frames of the motion with seconds beside them.
fn hit(
    e: &Engine,
    rec: &TemplateRecord,
    motion: &str,
    (start, end): (usize, usize),
    cost: f64,
) -> Value {
    let m = e.motion(motion).unwrap();
    let step = ((m.fps / 30.0).round() as usize).max(1);
    let native_end = ((end + 1) * step - 1).min(m.n_frames - 1);
    let native_start = (start * step).min(native_end);
    json!({
        "label": rec.name, "template_id": rec.id, "motion_id": motion,
        "start_frame": native_start, "end_frame": native_end,
        "start_s": native_start as f64 / m.fps, "end_s": (native_end + 1) as f64 / m.fps,
        "start_frame_30": start, "end_frame_30": end, "cost": cost,
    })
}

fn by_name<'a>(
    ts: &'a [(TemplateRecord, MotionTemplate, Matcher)],
    label: &str,
) -> &'a TemplateRecord {
    &ts.iter().find(|t| t.0.name == label).unwrap().0
}

/// The engine's annotation of `motion` against every template, as JSON,
/// next to the reference.
fn check_annotation(e: &Engine, motion: &str, tau: f64) -> Value {
    let got = e
        .annotate(motion, None, Some(tau), false, 1, &Cancel::never())
        .unwrap();
    let ts = reference_templates(e);
    let ms: Vec<Matcher> = ts.iter().map(|t| t.2.clone()).collect();
    let a = annotate(&ms, &store_rows(e, motion), 30.0, &HitParams::with_tau(tau));
    let curves: BTreeMap<String, Vec<Option<f64>>> = a
        .curves
        .iter()
        .map(|(n, c)| {
            let v = c.values.iter().map(|v| v.is_finite().then_some(*v));
            (n.clone(), v.collect())
        })
        .collect();
    let conv = |hs: &[relmo::templates::annotate::AnnotationHit]| -> Vec<Value> {
        hs.iter()
            .map(|h| {
                let rec = by_name(&ts, &h.label);
                hit(e, rec, motion, (h.start_frame, h.end_frame), h.cost)
            })
            .collect()
    };
    let taus: BTreeMap<&str, f64> = ts.iter().map(|t| (t.0.name.as_str(), tau)).collect();
    let want = json!({"fps": 30.0, "curves": curves, "taus": taus, "competitive": false,
                      "hits": conv(&a.hits), "segments": conv(&a.segments)});
    let got = serde_json::to_value(&got).unwrap();
    assert_eq!(got, want, "annotation of {motion}");
    got
}

/// The engine's ranking of `example` against every template, next to the
/// reference.
fn check_classification(e: &Engine, example: &ExampleRef) -> Value {
    let got = e
        .classify(example, None, None, true, &Cancel::never())
        .unwrap();
    let ts = reference_templates(e);
    let ms: Vec<Matcher> = ts.iter().map(|t| t.2.clone()).collect();
    let fm = e.features(&example.motion_id, None).unwrap();
    let from = example.from_frame.unwrap_or(0);
    let to = example.to_frame.unwrap_or(fm.n_frames() - 1);
    let rows = fm.frames(from, to).decimate_to(30.0);
    let ranking = classify(&ms, rows.rows());
    let want: Vec<Value> = ranking
        .iter()
        .map(|c| {
            let rec = by_name(&ts, &c.label);
            json!({"label": c.label, "template_id": rec.id, "cost": c.cost.is_finite().then_some(c.cost),
                   "tau": rec.template.tau(rec.delta)})
        })
        .collect();
    let tau_of = |l: &str| by_name(&ts, l).template.tau(0.1);
    let label = relmo::templates::open_set_label(
        &ranking,
        tau_of,
        Some(&relmo::templates::Competition::default()),
    )
    .map(|c| c.label.clone());
    let template_id = label.as_deref().map(|l| by_name(&ts, l).id.clone());
    let want =
        json!({"label": label, "template_id": template_id, "competitive": true, "ranking": want});
    let got = serde_json::to_value(&got).unwrap();
    assert_eq!(got, want, "classification of {example:?}");
    got["ranking"].clone()
}

/// The engine's full retrieval of template `id` over the whole store, next
/// to the reference (every motion's rows from the store).
fn check_retrieval(e: &Engine, id: &str, tau: f64, limit: usize) -> Value {
    let (used, hits, computed, total) = e.retrieve(id, Some(tau), limit, &Cancel::never()).unwrap();
    assert_eq!(used, tau);
    let ts = reference_templates(e);
    let (rec, _, m) = ts.iter().find(|t| t.0.id == id).unwrap();
    let params = HitParams::with_tau(tau);
    let mut want: Vec<(f64, String, usize, usize)> = Vec::new();
    let mut cells = 0u64;
    for mo in e.store().motions().unwrap() {
        let rows = store_rows(e, &mo.id);
        cells += (rows.len() * m.len()) as u64;
        for h in extract_hits(&m.curve(&rows), &params) {
            want.push((h.cost, mo.id.clone(), h.start_frame, h.end_frame));
        }
    }
    want.sort_by(|a, b| {
        a.0.total_cmp(&b.0)
            .then_with(|| a.1.cmp(&b.1))
            .then(a.2.cmp(&b.2))
    });
    want.truncate(limit);
    let want: Vec<Value> = want
        .iter()
        .map(|(c, mo, s, t)| hit(e, rec, mo, (*s, *t), *c))
        .collect();
    let got = serde_json::to_value(&hits).unwrap();
    assert_eq!(got, json!(want), "retrieval of {id}");
    assert_eq!((computed, total), (cells, cells), "cells of {id}");
    got
}

/// The engine's keyframe retrieval of template `id`, next to the library's
/// on the engine's index snapshot (the same one: taken again until it did
/// not change meanwhile).
fn check_keyframe_retrieval(e: &Engine, id: &str, tau: f64, limit: usize) -> Value {
    let (searcher, (_, hits, computed, total)) = loop {
        let before = e.searcher();
        let r = e
            .retrieve_keyframes(id, Some(tau), limit, &Cancel::never())
            .unwrap();
        if Arc::ptr_eq(&before, &e.searcher()) {
            break (before, r);
        }
    };
    let ts = reference_templates(e);
    let (rec, t, m) = ts.iter().find(|t| t.0.id == id).unwrap();
    let params = HitParams {
        max_hits: limit,
        ..HitParams::with_tau(tau)
    };
    let kp = KeyframeParams {
        delta: rec.delta,
        ..KeyframeParams::default()
    };
    let (found, stats) = retrieve_keyframes(t, m, &searcher, &params, &kp);
    let want: Vec<Value> = found
        .iter()
        .map(|h| {
            let name = &searcher.documents()[&h.doc].name;
            hit(
                e,
                rec,
                name,
                (h.hit.start_frame, h.hit.end_frame),
                h.hit.cost,
            )
        })
        .collect();
    let got = serde_json::to_value(&hits).unwrap();
    assert_eq!(got, json!(want), "keyframe retrieval of {id}");
    assert_eq!((computed, total), (stats.cells_computed, stats.cells_total));
    got
}

fn whole(motion: &str) -> ExampleRef {
    ExampleRef::whole(motion.to_string())
}

fn learn(e: &Engine, name: &str, examples: &[&str]) -> TemplateRecord {
    let ex = examples.iter().map(|m| whole(m)).collect();
    e.learn_template(name, ex, None, false, Vec::new(), &Cancel::never())
        .unwrap()
}

/// The index rows of fixture motions at every decimation phase (120 Hz →
/// step 4, 100 Hz → 3, 60 Hz → 2, 44 Hz → 1 with 1.5 frames a column, 30
/// and 25 Hz → 1), an odd frame count, a BVH through a joint map: equal to
/// the store's, also after a delete and when the index is read back from
/// the store.
#[tokio::test]
async fn index_rows_equal_the_decimated_stored_features_on_fixtures() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    let mut ids = Vec::new();
    for (n, (frames, fps)) in [
        (41, None),
        (37, Some(100.0)),
        (29, Some(60.0)),
        (23, Some(44.0)),
        (17, Some(30.0)),
        (13, Some(25.0)),
        (1, None),
    ]
    .into_iter()
    .enumerate()
    {
        ids.push(ingest_one(&app, &stick(n, frames, fps, "x")).await);
    }
    let m = relmo::mocap::io::load_files(
        &common::fixture("stick.amc"),
        Some(&common::fixture("stick.asf")),
        &Default::default(),
    )
    .unwrap()
    .value;
    let bvh = relmo::mocap::bvh::write_bvh(&m).unwrap().into_bytes();
    let map = std::fs::read(common::fixture("stick-bvh.jointmap.toml")).unwrap();
    ids.push(
        ingest_one(
            &app,
            &[("motion", Some("stick.bvh"), bvh), ("joint_map", None, map)],
        )
        .await,
    );
    assert_eq!(
        assert_index_rows_equal_store_rows(&app.engine, "fixtures"),
        8
    );
    app.delete(&format!("/v1/motions/{}", ids[2])).await;
    assert_eq!(
        assert_index_rows_equal_store_rows(&app.engine, "after a delete"),
        7
    );
    app.close().await;
    let app = App::open(cfg);
    assert_eq!(
        assert_index_rows_equal_store_rows(&app.engine, "reopened"),
        7
    );
    app.close().await;
}

/// Learning, editing and deleting are seen by the next request, and every
/// answer equals the reference computed from the store after each change:
/// a cache that missed a change fails here.
#[tokio::test]
async fn changes_are_seen_by_the_next_request() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |_| {}));
    let e = app.engine.clone();
    let a = ingest_one(&app, &stick(1, 60, None, "a")).await;
    let b = ingest_one(&app, &stick(2, 90, Some(60.0), "b")).await;
    let c = ingest_one(&app, &stick(3, 33, Some(30.0), "c")).await;
    let check_all = |what: &str| {
        for m in [&a, &b, &c] {
            check_annotation(&e, m, 0.1);
            check_classification(&e, &whole(m));
        }
        for t in e.templates().unwrap() {
            check_retrieval(&e, &t.id, 0.2, 50);
            check_keyframe_retrieval(&e, &t.id, 0.2, 50);
        }
        let listed: Vec<Value> = e
            .templates()
            .unwrap()
            .iter()
            .map(|t| serde_json::to_value(t).unwrap())
            .collect();
        let stored: Vec<Value> = reference_templates(&e)
            .iter()
            .map(|t| serde_json::to_value(&t.0).unwrap())
            .collect();
        assert_eq!(listed, stored, "{what}: the listed templates");
    };

    let t1 = learn(&e, "one", &[&a]);
    check_all("one learnt");
    let names = |v: &Value| -> Vec<String> {
        v.as_array()
            .unwrap()
            .iter()
            .map(|r| r["label"].as_str().unwrap().to_string())
            .collect()
    };
    assert_eq!(names(&check_classification(&e, &whole(&a))), ["one"]);
    let t2 = learn(&e, "two", &[&b, &c]);
    check_all("two learnt");
    assert_eq!(
        check_classification(&e, &whole(&b))
            .as_array()
            .unwrap()
            .len(),
        2
    );

    // A rename and a new δ: the next ranking has the new name and the cost
    // of the new quantisation.
    let (s, r, _) = app
        .send(
            axum::http::Request::put(format!("/v1/templates/{}", t1.id))
                .header("content-type", "application/json")
                .body(axum::body::Body::from(r#"{"name":"uno","delta":0.3}"#))
                .unwrap(),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{r}");
    let ranking = check_classification(&e, &whole(&a));
    assert!(names(&ranking).contains(&"uno".to_string()), "{ranking}");
    assert!(!names(&ranking).contains(&"one".to_string()), "{ranking}");
    assert_eq!(e.template(&t1.id).unwrap().delta, 0.3);
    check_all("one edited");

    // A new matrix (the other template's): matched at once.
    let edited = e
        .update_template(&t1.id, None, None, Some(t2.template.clone()))
        .unwrap();
    assert_eq!(edited.template.matrix, t2.template.matrix);
    check_all("one's matrix replaced");

    // Deleted: no later request matches, lists or finds it.
    e.delete_template(&t2.id).unwrap();
    check_all("two deleted");
    let ann = check_annotation(&e, &b, 0.1);
    assert_eq!(
        ann["curves"]
            .as_object()
            .unwrap()
            .keys()
            .collect::<Vec<_>>(),
        ["uno"]
    );
    for (s, v) in [
        app.get(&format!("/v1/templates/{}", t2.id)).await,
        app.post_json(&format!("/v1/templates/{}/retrieve", t2.id), json!({}))
            .await,
        app.post_json(
            "/v1/classifications",
            json!({"motion_id": a, "template_ids": [t2.id]}),
        )
        .await,
        app.delete(&format!("/v1/templates/{}", t2.id)).await,
    ] {
        assert_eq!(s, StatusCode::NOT_FOUND, "{v}");
    }
    e.delete_template(&t1.id).unwrap();
    let (s, v) = app
        .post_json("/v1/annotations", json!({"motion_id": a}))
        .await;
    assert_eq!(s, StatusCode::OK, "no templates left: {v}");
    assert_eq!(
        (v["hits"].clone(), v["curves"].clone()),
        (json!([]), json!({})),
        "{v}"
    );
    assert_eq!(app.get("/v1/templates").await.1["results"], json!([]));

    // A new motion is retrieved at once (from the index snapshot, or the
    // store while the snapshot does not have it yet).
    let t3 = learn(&e, "three", &[&c]);
    let d = ingest_one(&app, &stick(4, 45, Some(30.0), "d")).await;
    let r = check_retrieval(&e, &t3.id, 0.2, 50);
    assert!(
        r.as_array()
            .unwrap()
            .iter()
            .any(|h| h["motion_id"] == d.as_str()),
        "{r}"
    );
    app.delete(&format!("/v1/motions/{d}")).await;
    let r = check_retrieval(&e, &t3.id, 0.2, 50);
    assert!(
        !r.as_array()
            .unwrap()
            .iter()
            .any(|h| h["motion_id"] == d.as_str()),
        "{r}"
    );
    check_all("a motion added and deleted");

    // A fresh start reads the same.
    let before = check_classification(&e, &whole(&a));
    drop(e);
    let cfg = app.config.clone();
    app.close().await;
    let app = App::open(cfg);
    assert_eq!(check_classification(&app.engine, &whole(&a)), before);
    app.close().await;
}

/// Deletes and learns racing annotations: a request that starts after a
/// delete returned never matches the deleted template, and one that starts
/// after a learn returned always matches the new one.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn requests_racing_changes_see_every_change_that_returned() {
    let dir = tempfile::tempdir().unwrap();
    let app = App::open(App::config(dir.path(), |_| {}));
    let e = app.engine.clone();
    let m = ingest_one(&app, &stick(1, 48, None, "a")).await;
    let n = 12;
    let initial: Vec<String> = (0..n)
        .map(|i| learn(&e, &format!("t{i}"), &[&m]).id)
        .collect();
    // changes[k]: the template ids after the k-th change returned
    let deleted = Arc::new(AtomicUsize::new(0));
    let learnt = Arc::new(parking_lot::Mutex::new(Vec::<String>::new()));
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    let readers: Vec<_> = (0..3)
        .map(|_| {
            let (e, m, deleted, learnt, stop, initial) = (
                e.clone(),
                m.clone(),
                deleted.clone(),
                learnt.clone(),
                stop.clone(),
                initial.clone(),
            );
            std::thread::spawn(move || {
                let mut runs = 0;
                while !stop.load(Ordering::SeqCst) {
                    let gone = deleted.load(Ordering::SeqCst);
                    let born = learnt.lock().clone();
                    let a = e
                        .annotate(&m, None, Some(0.1), false, 1, &Cancel::never())
                        .unwrap();
                    let seen: std::collections::BTreeSet<&str> =
                        a.curves.keys().map(|k| k.as_str()).collect();
                    for (i, id) in initial[..gone].iter().enumerate() {
                        assert!(
                            !seen.contains(format!("t{i}").as_str()),
                            "template {id} served after its delete returned"
                        );
                    }
                    for name in &born {
                        assert!(
                            seen.contains(name.as_str()),
                            "{name} not served after its learn returned"
                        );
                    }
                    runs += 1;
                }
                runs
            })
        })
        .collect();
    for (i, id) in initial.iter().enumerate() {
        std::thread::sleep(std::time::Duration::from_millis(3));
        e.delete_template(id).unwrap();
        deleted.store(i + 1, Ordering::SeqCst);
        let name = format!("new{i}");
        learn(&e, &name, &[&m]);
        learnt.lock().push(name);
    }
    std::thread::sleep(std::time::Duration::from_millis(20));
    stop.store(true, Ordering::SeqCst);
    let runs: usize = readers.into_iter().map(|r| r.join().unwrap()).sum();
    assert!(runs > 0);
    let left: Vec<String> = e.templates().unwrap().into_iter().map(|t| t.name).collect();
    assert_eq!(left.len(), n);
    assert!(left.iter().all(|t| t.starts_with("new")), "{left:?}");
    drop(e);
    app.close().await;
}

/// Stored templates that cannot be matched answer as they did when every
/// request decoded them: one beyond a lowered `limits.max_example_s` is 422
/// `limit_exceeded` (and still listed), a record that does not decode is a
/// 500 for the requests that read it until it is deleted.
#[tokio::test]
async fn stored_templates_that_cannot_be_matched_answer_the_same_errors() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    let m = ingest_one(&app, &stick(1, 120, None, "a")).await;
    let t = learn(&app.engine, "long", &[&m]);
    assert_eq!(t.template.matrix.len(), 30);
    app.close().await;

    // 30 columns; 0.5 s allows 23
    let small = App::config(dir.path(), |c| c.limits.max_example_s = 0.5);
    let app = App::open(small);
    let (s, v) = app
        .post_json("/v1/classifications", json!({"motion_id": m}))
        .await;
    assert_eq!(
        (s, v["details"]["limit"].as_str()),
        (
            StatusCode::UNPROCESSABLE_ENTITY,
            Some("limits.max_example_s")
        ),
        "{v}"
    );
    assert!(v["message"].as_str().unwrap().contains(&t.id), "{v}");
    assert_eq!(
        app.get(&format!("/v1/templates/{}", t.id)).await.0,
        StatusCode::OK
    );
    assert_eq!(app.get("/v1/templates").await.0, StatusCode::OK);
    // a record that does not decode, written behind the engine's back
    app.engine
        .store()
        .put_template("cbroken", &json!({"id": "cbroken", "name": 7}))
        .unwrap();
    app.close().await;

    let app = App::open(cfg);
    assert_eq!(
        app.get("/v1/templates").await.0,
        StatusCode::INTERNAL_SERVER_ERROR
    );
    assert_eq!(
        app.get("/v1/templates/cbroken").await.0,
        StatusCode::INTERNAL_SERVER_ERROR
    );
    assert_eq!(
        app.get(&format!("/v1/templates/{}", t.id)).await.0,
        StatusCode::OK
    );
    let (s, v) = app
        .post_json("/v1/classifications", json!({"motion_id": m}))
        .await;
    assert_eq!(s, StatusCode::INTERNAL_SERVER_ERROR, "{v}");
    let (s, v) = app
        .post_json(
            "/v1/classifications",
            json!({"motion_id": m, "template_ids": [t.id]}),
        )
        .await;
    assert_eq!(s, StatusCode::OK, "{v}");
    assert_eq!(
        app.get("/v1/templates/cmissing").await.0,
        StatusCode::NOT_FOUND
    );
    assert_eq!(
        app.delete("/v1/templates/cbroken").await.0,
        StatusCode::NO_CONTENT
    );
    assert_eq!(app.get("/v1/templates").await.0, StatusCode::OK);
    check_classification(&app.engine, &whole(&m));
    app.close().await;
}

/// The answers of the real-data test, each checked against the reference:
/// annotation and classification of `clips` (whole, and a range starting
/// between two 30 Hz frames), full and keyframe retrieval of every third
/// template of `ids` (full retrievals find something).
fn real_answers(e: &Engine, clips: &[String], ids: &[String]) -> Vec<Value> {
    let mut out = Vec::new();
    for m in clips {
        out.push(check_annotation(e, m, 0.1));
        out.push(check_classification(e, &whole(m)));
        let n = e.motion(m).unwrap().n_frames;
        let range = ExampleRef::frames(m.clone(), Some(n / 3 + 1), Some(n - 2));
        out.push(check_classification(e, &range));
    }
    for id in ids.iter().step_by(3) {
        let r = check_retrieval(e, id, 0.15, 100);
        assert!(
            !r.as_array().unwrap().is_empty(),
            "template {id} finds nothing"
        );
        out.push(r);
        out.push(check_keyframe_retrieval(e, id, 0.15, 100));
    }
    out
}

/// The shared corpus: the index rows of every motion are the store's,
/// bit for bit; annotation, classification (whole motions and ranges that
/// start between two 30 Hz frames) and retrieval (full and keyframes) with
/// templates of the 11 HDM05 classes equal the reference, and a fresh
/// engine on the same store answers the same.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_data_results_equal_the_store_path() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let cfg = App::config(dir.path(), |_| {});
    let app = App::open(cfg.clone());
    let e = app.engine.clone();
    let rows = common::motions(&data);
    // by (label, actor) for HDM05; every motion by file
    let mut hdm: BTreeMap<(String, String), Vec<String>> = BTreeMap::new();
    let mut all = Vec::new();
    for r in &rows {
        let file = r.path.file_name().unwrap().to_str().unwrap().to_string();
        let mut parts = vec![(
            "motion",
            Some(file.as_str()),
            std::fs::read(&r.path).unwrap(),
        )];
        if let Some(s) = &r.skeleton {
            parts.push(("skeleton", Some("s.asf"), std::fs::read(s).unwrap()));
        }
        if r.format == "amc" {
            parts.push(("fps", None, r.fps.to_string().into_bytes()));
        }
        let id = ingest_one(&app, &parts).await;
        if r.rel.starts_with("hdm05/") && !r.label.is_empty() {
            let actor = file.split('_').nth(1).unwrap().to_string();
            hdm.entry((r.label.clone(), actor))
                .or_default()
                .push(id.clone());
        }
        all.push(id);
    }
    assert_eq!(
        assert_index_rows_equal_store_rows(&e, "shared corpus"),
        rows.len()
    );

    let mut classes: Vec<String> = hdm.keys().map(|k| k.0.clone()).collect();
    classes.dedup();
    assert_eq!(classes.len(), 11);
    let e2 = e.clone();
    let hdm2 = hdm.clone();
    let templates: Vec<TemplateRecord> = e
        .cpu(move || {
            classes
                .iter()
                .map(|c| {
                    let ex: Vec<&str> = ["bd", "bk"]
                        .iter()
                        .map(|a| hdm2[&(c.clone(), a.to_string())][0].as_str())
                        .collect();
                    learn(&e2, c, &ex)
                })
                .collect()
        })
        .await
        .unwrap();

    let clips: Vec<String> = hdm
        .iter()
        .filter(|((_, a), _)| a == "dg")
        .map(|(_, v)| v[0].clone())
        .chain(all.iter().step_by(9).cloned())
        .collect();
    let ids: Vec<String> = templates.iter().map(|t| t.id.clone()).collect();
    let answers = {
        let (e2, clips, ids) = (e.clone(), clips.clone(), ids.clone());
        e.cpu(move || real_answers(&e2, &clips, &ids))
            .await
            .unwrap()
    };

    // a fresh engine (templates decoded from the store at open, index read
    // back) answers the same
    drop(e);
    app.close().await;
    let app = App::open(cfg);
    let e = app.engine.clone();
    assert_eq!(e.store().motions().unwrap().len(), rows.len());
    let again = {
        let e2 = e.clone();
        e.cpu(move || real_answers(&e2, &clips, &ids))
            .await
            .unwrap()
    };
    assert_eq!(again, answers, "a fresh engine answers otherwise");
    drop(e);
    app.close().await;
}
