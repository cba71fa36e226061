//! Issue 5, item 8 (real data): MTs learnt on two HDM05 actors classify the
//! third actor's clips, annotate a long stream of concatenated clips of
//! different classes with the right classes at the right places, and a
//! template learnt from one real clip finds that clip with cost 0.
//!
//! The floors below sit under the figures measured when the tests were
//! written (printed with `--nocapture`), so a regression fails them; they
//! are not tuned per clip.

mod common;

use std::path::Path;

use relmo::features::{FeatureMatrix, FeatureSet};
use relmo::templates::annotate::annotate;
use relmo::templates::eval::{evaluate_classification_with, fold_matchers, Clip, EvalOptions};
use relmo::templates::{learn_template, HitParams, LearnOptions, Matcher};

fn hdm05_clips(data: &Path) -> Vec<Clip> {
    let rows: Vec<common::Row> = common::motions(data)
        .into_iter()
        .filter(|r| r.rel.starts_with("hdm05/") && !r.label.is_empty())
        .collect();
    rows.iter()
        .map(|r| {
            let file = r.path.file_name().unwrap().to_str().unwrap();
            let actor = file.split('_').nth(1).unwrap().to_string();
            let traj =
                relmo::mocap::io::load_standard(&r.path, r.skeleton.as_deref(), None).unwrap();
            Clip {
                name: file.to_string(),
                label: r.label.clone(),
                group: actor,
                features: FeatureSet::standard().compute(&traj).decimate_to(30.0),
            }
        })
        .collect()
}

#[test]
fn held_out_actors_are_classified_mostly_right() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let clips = hdm05_clips(&data);
    assert_eq!(clips.len(), 66);
    let folds = std::sync::Mutex::new(Vec::new());
    let (mt, nn) = evaluate_classification_with(&clips, &EvalOptions::default(), &|done, total| {
        folds.lock().unwrap().push((done, total))
    })
    .unwrap();
    // one progress report per actor, counting the test clips done
    assert_eq!(
        folds.into_inner().unwrap(),
        vec![(22, 66), (44, 66), (66, 66)]
    );
    eprintln!(
        "leave-one-actor-out: MT {}/{}, 1-NN DTW {}/{}",
        mt.correct, mt.total, nn.correct, nn.total
    );
    for p in mt.predictions.iter().filter(|p| p.1 != p.2) {
        eprintln!("  MT wrong: {} → {}", p.0, p.2);
    }
    // Measured: 64/66 (MT) and 63/66 (1-NN).
    assert!(mt.accuracy() >= 0.9, "MT accuracy {}", mt.accuracy());
    assert!(nn.accuracy() >= 0.85, "1-NN accuracy {}", nn.accuracy());
}

#[test]
fn a_template_of_one_real_clip_finds_it_with_zero_cost() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let clips = hdm05_clips(&data);
    let target = &clips[20];
    let (t, _) = learn_template(
        "one",
        std::slice::from_ref(&target.features),
        &LearnOptions::default(),
    )
    .unwrap();
    let m = Matcher::new(&t.quantize(0.1));
    let mut doc: Vec<u64> = clips[3].features.rows().to_vec();
    let start = doc.len();
    doc.extend_from_slice(target.features.rows());
    let end = doc.len() - 1;
    doc.extend_from_slice(clips[40].features.rows());
    let c = m.curve(&doc);
    assert_eq!(c.values[end], 0.0, "Δ at the clip's last frame");
    assert_eq!(c.starts[end] as usize, start);
}

#[test]
fn a_long_stream_is_annotated_with_the_right_classes_at_the_right_places() {
    let Some(data) = common::data_dir() else {
        return;
    };
    let clips = hdm05_clips(&data);
    let mut classes: Vec<String> = clips.iter().map(|c| c.label.clone()).collect();
    classes.sort();
    classes.dedup();
    let (mut right, mut total, mut wrong_extra) = (0, 0, 0);
    for actor in ["bd", "bk", "dg"] {
        let matchers: Vec<Matcher> =
            fold_matchers(&clips, actor, &classes, &EvalOptions::default()).unwrap();
        // The stream: the actor's first clip of every class, classes in a
        // shuffled but fixed order, one after the other.
        let order = [3usize, 8, 0, 5, 10, 1, 7, 2, 9, 4, 6];
        let mut stream: Vec<u64> = Vec::new();
        let mut truth: Vec<(String, usize, usize)> = Vec::new();
        for &k in &order {
            let c = clips
                .iter()
                .find(|c| c.group == actor && c.label == classes[k])
                .unwrap();
            let s = stream.len();
            stream.extend_from_slice(c.features.rows());
            truth.push((c.label.clone(), s, stream.len() - 1));
        }
        let fm = FeatureMatrix::from_rows(
            30.0,
            stream,
            FeatureSet::standard().mask(),
            FeatureSet::standard().mirror_permutation(),
        );
        let ann = annotate(&matchers, fm.rows(), 30.0, &HitParams::with_tau(0.1));
        // A clip is found when a segment of its class has its middle inside
        // the clip; a segment whose middle lies in a clip of another class
        // is a false label.
        for (label, s, e) in &truth {
            total += 1;
            let ok = ann.segments.iter().any(|h| {
                let mid = (h.start_frame + h.end_frame) / 2;
                &h.label == label && (*s..=*e).contains(&mid)
            });
            if ok {
                right += 1;
            } else {
                let any = ann
                    .hits
                    .iter()
                    .filter(|h| &h.label == label)
                    .map(|h| format!("{}..{} {:.3}", h.start_frame, h.end_frame, h.cost))
                    .collect::<Vec<_>>();
                eprintln!("{actor}: {label} at {s}..{e} not found; its hits: {any:?}");
            }
        }
        for h in &ann.segments {
            let mid = (h.start_frame + h.end_frame) / 2;
            let t = truth
                .iter()
                .find(|(_, s, e)| (*s..=*e).contains(&mid))
                .unwrap();
            if t.0 != h.label {
                wrong_extra += 1;
                eprintln!(
                    "{actor}: {} at {}..{} (cost {:.3}) inside {}",
                    h.label, h.start_frame, h.end_frame, h.cost, t.0
                );
            }
        }
    }
    eprintln!("stream annotation: {right}/{total} clips found, {wrong_extra} false segments");
    assert!(right as f64 >= 0.85 * total as f64, "{right}/{total} found");
    assert!(
        wrong_extra as f64 <= 0.2 * total as f64,
        "{wrong_extra} false segments"
    );
}

/// Keyframe pre-selection (§7.6) on the real clips: a template made from
/// one clip finds that clip with cost 0 among all 66 (its own keyframes
/// match it exactly), computing only part of the DP cells; and every cost it
/// reports is at least the full DP's Δ at that frame (its DP sees only the
/// frames of its windows, a restriction of the full one).
#[test]
fn keyframe_retrieval_finds_a_clip_from_its_own_template_and_never_undercuts_the_full_dp() {
    use relmo::index::MotionIndex;
    use relmo::templates::keyframes::{retrieve_keyframes, KeyframeParams};
    use relmo::templates::MotionTemplate;
    let Some(data) = common::data_dir() else {
        return;
    };
    let clips = hdm05_clips(&data);
    let mut index = MotionIndex::standard();
    for c in &clips {
        let rows = c.features.rows();
        index
            .add_rows_30hz(&c.name, 30.0, rows.len() as u32, 1, rows)
            .unwrap();
    }
    let searcher = index.searcher();
    let params = HitParams::with_tau(0.1);
    let kp = KeyframeParams::default();
    let (mut cells, mut total) = (0u64, 0u64);
    // one clip per class: the first of each label
    let mut seen = std::collections::BTreeSet::new();
    for (i, c) in clips.iter().enumerate() {
        if !seen.insert(c.label.clone()) {
            continue;
        }
        let t = MotionTemplate::from_feature_matrix(&c.name, &c.features).unwrap();
        let m = Matcher::new(&t.quantize(0.1));
        let (hits, stats) = retrieve_keyframes(&t, &m, &searcher, &params, &kp);
        cells += stats.cells_computed;
        total += stats.cells_total;
        let own = hits
            .iter()
            .find(|h| h.doc as usize == i && h.hit.cost == 0.0)
            .unwrap_or_else(|| panic!("{}: its own template does not find it", c.name));
        assert!(own.hit.end_frame + 1 >= c.features.n_frames() * 3 / 4);
        for h in &hits {
            let full = m.curve(clips[h.doc as usize].features.rows());
            assert!(
                h.hit.cost >= full.values[h.hit.end_frame] - 1e-12,
                "{}: a windowed cost below the full DP's",
                c.name
            );
        }
    }
    assert_eq!(seen.len(), 11);
    eprintln!("keyframes computed {cells} of {total} DP cells");
    assert!(cells < total, "the pre-selection skipped nothing");
}
