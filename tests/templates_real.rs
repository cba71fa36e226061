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

/// The stream of `actor`'s first clip of every class, classes in a
/// shuffled but fixed order, one after the other; and per clip its label
/// and frames in the stream.
type Truth = Vec<(String, usize, usize)>;
fn stream_of(clips: &[Clip], classes: &[String], actor: &str) -> (Vec<u64>, Truth) {
    let order = [3usize, 8, 0, 5, 10, 1, 7, 2, 9, 4, 6];
    let mut stream: Vec<u64> = Vec::new();
    let mut truth = Vec::new();
    for &k in &order {
        let c = clips
            .iter()
            .find(|c| c.group == actor && c.label == classes[k])
            .unwrap();
        let s = stream.len();
        stream.extend_from_slice(c.features.rows());
        truth.push((c.label.clone(), s, stream.len() - 1));
    }
    (stream, truth)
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
        let (stream, truth) = stream_of(&clips, &classes, actor);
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

/// The shared HDM05 clips and their classes (`None` without the data).
fn shared_clips() -> Option<(Vec<Clip>, Vec<String>)> {
    let clips = hdm05_clips(&common::data_dir()?);
    let classes = classes_of(&clips);
    Some((clips, classes))
}

fn classes_of(clips: &[Clip]) -> Vec<String> {
    let mut classes: Vec<String> = clips.iter().map(|c| c.label.clone()).collect();
    classes.sort();
    classes.dedup();
    classes
}

/// Issue 18: calibration is deterministic, and a fold's templates and
/// thresholds never see the held-out actor's clips: replacing those clips
/// by other data changes nothing; inside each calibration the folds'
/// training and scored clips come from different actors.
#[test]
fn calibration_is_deterministic_and_never_sees_the_held_out_actor() {
    use relmo::templates::calibrate::{fold_scores, ClassExamples};
    use relmo::templates::eval::fold_models;
    let Some((clips, classes)) = shared_clips() else {
        return;
    };
    let opts = EvalOptions::default();
    let key = |ms: &[relmo::templates::eval::CalibratedModel]| {
        ms.iter()
            .map(|m| {
                (
                    m.matcher.name().to_string(),
                    m.tau.to_bits(),
                    m.calibration.clone(),
                )
            })
            .collect::<Vec<_>>()
    };
    let a = fold_models(&clips, Some("bd"), &classes, &opts).unwrap();
    let b = fold_models(&clips, Some("bd"), &classes, &opts).unwrap();
    assert_eq!(key(&a), key(&b), "deterministic");
    assert!(
        a.iter().all(|m| m.calibration.is_ok()),
        "every class calibrated"
    );
    // bd's clips replaced by another actor's clip of another class
    let mut changed = clips.clone();
    let other = clips
        .iter()
        .find(|c| c.group == "dg")
        .unwrap()
        .features
        .clone();
    for c in changed.iter_mut().filter(|c| c.group == "bd") {
        c.features = other.clone();
    }
    let c = fold_models(&changed, Some("bd"), &classes, &opts).unwrap();
    assert_eq!(key(&a), key(&c), "the held-out actor's clips were seen");
    // the inner folds: positives only from actors the fold did not learn from
    for class in &classes {
        let own: Vec<&Clip> = clips
            .iter()
            .filter(|x| &x.label == class && x.group != "bd")
            .collect();
        let feats: Vec<FeatureMatrix> = own.iter().map(|x| x.features.clone()).collect();
        let groups: Vec<&str> = own.iter().map(|x| x.group.as_str()).collect();
        let examples = ClassExamples {
            name: class,
            clips: &feats,
            groups: &groups,
        };
        let s = fold_scores(&examples, &[], &opts.learn, 0.1).unwrap();
        assert_eq!(s.folds.len(), 2, "{class}: bk and dg held out in turn");
        for f in &s.folds {
            assert!(f.test.iter().all(|&i| groups[i] == f.held_out));
            assert!(f.train.iter().all(|&i| groups[i] != f.held_out));
            assert!(!f.train.is_empty() && !f.test.is_empty());
        }
        assert_eq!(s.positives.len(), own.len());
    }
}

/// Issue 18: open set. Templates of ten classes, calibrated on all three
/// actors with the other classes as negatives, answer "none of these" for
/// the clips of the eleventh, each class left out in turn.
#[test]
fn clips_of_an_unseen_class_are_answered_none() {
    use relmo::templates::eval::fold_models;
    use relmo::templates::{classify, open_set_label, Competition};
    let Some((clips, classes)) = shared_clips() else {
        return;
    };
    let (mut none, mut total) = (0, 0);
    for unseen in &classes {
        let known: Vec<Clip> = clips
            .iter()
            .filter(|c| &c.label != unseen)
            .cloned()
            .collect();
        let models =
            fold_models(&known, None, &classes_of(&known), &EvalOptions::default()).unwrap();
        let ms: Vec<Matcher> = models.iter().map(|m| m.matcher.clone()).collect();
        let tau_of = |l: &str| models.iter().find(|m| m.matcher.name() == l).unwrap().tau;
        for c in clips.iter().filter(|c| &c.label == unseen) {
            total += 1;
            let ranking = classify(&ms, c.features.rows());
            match open_set_label(&ranking, tau_of, Some(&Competition::default())) {
                None => none += 1,
                Some(s) => eprintln!(
                    "{} (unseen {unseen}) → {} at {:.4}",
                    c.name, s.label, s.cost
                ),
            }
        }
    }
    // Measured: 55/66.
    eprintln!("unseen-class clips answered none: {none}/{total}");
    assert!(none as f64 >= 0.75 * total as f64, "{none}/{total}");
}

/// Issue 18: competitive annotation. A stream of one clip of every class,
/// annotated with templates and thresholds calibrated without its actor:
/// hits lie at a clip of their own class (at least half of their frames;
/// checked on the frame ranges), far more often than without competition,
/// and most clips are found.
#[test]
fn competitive_annotation_puts_each_class_only_at_its_own_place() {
    use relmo::cancel::Cancel;
    use relmo::templates::annotate::annotate_classes;
    use relmo::templates::eval::fold_models;
    use relmo::templates::Competition;
    let Some((clips, classes)) = shared_clips() else {
        return;
    };
    let (mut found, mut total, mut misplaced, mut misplaced_plain) = (0, 0, 0, 0);
    for actor in ["bd", "bk", "dg"] {
        let models = fold_models(&clips, Some(actor), &classes, &EvalOptions::default()).unwrap();
        let ms: Vec<Matcher> = models.iter().map(|m| m.matcher.clone()).collect();
        let taus: Vec<f64> = models.iter().map(|m| m.tau).collect();
        let (stream, truth) = stream_of(&clips, &classes, actor);
        let comp = Competition::default();
        let run = |competition: Option<&Competition>| {
            annotate_classes(
                &ms,
                &taus,
                &stream,
                30.0,
                &HitParams::default(),
                competition,
                &Cancel::never(),
            )
            .unwrap()
        };
        let (with, plain) = (run(Some(&comp)), run(None));
        assert_eq!(with.curves, plain.curves, "the Δ curves do not change");
        let at_home = |h: &relmo::templates::annotate::AnnotationHit| {
            truth.iter().any(|(l, s, e)| {
                let shared = (h.end_frame.min(*e) + 1).saturating_sub(h.start_frame.max(*s));
                l == &h.label && 2 * shared > h.end_frame - h.start_frame
            })
        };
        for h in with.hits.iter().filter(|h| !at_home(h)) {
            misplaced += 1;
            eprintln!(
                "{actor}: {} at {}..{} ({:.4}) not at its clip",
                h.label, h.start_frame, h.end_frame, h.cost
            );
        }
        misplaced_plain += plain.hits.iter().filter(|h| !at_home(h)).count();
        for (l, s, e) in &truth {
            total += 1;
            if with
                .hits
                .iter()
                .any(|h| &h.label == l && at_home(h) && h.start_frame <= *e && h.end_frame >= *s)
            {
                found += 1;
            } else {
                eprintln!("{actor}: {l} at {s}..{e} not found");
            }
        }
    }
    eprintln!("competitive: {found}/{total} clips found, {misplaced} hits misplaced (without competition: {misplaced_plain})");
    // Measured: 33/33 found; 4 hits misplaced with competition, 48 without.
    // The remaining ones have no competitor below them (no other class
    // matches those frames better), which competition cannot remove.
    assert!(
        misplaced * 10 <= misplaced_plain,
        "competition removed too few misplaced hits: {misplaced} of {misplaced_plain}"
    );
    assert!(
        misplaced <= 6,
        "{misplaced} hits away from their class's clip"
    );
    assert!(found as f64 >= 0.85 * total as f64, "{found}/{total}");
}
