//! Evaluation of MT classification and retrieval by leave-one-group-out
//! cross-validation (issue 5, item 7; protocol of algorithms.md §7.7 and
//! correction 15), with a 1-nearest-neighbour classic-DTW baseline.
//!
//! The groups are the HDM05 actors: for each actor, the class MTs are
//! learnt from the other actors' clips and tested on that actor's clips.
//!
//! * Classification: a clip gets the class whose quantised MT has the lowest
//!   min Δ_C over the clip; the baseline gives it the class of the training
//!   clip with the smallest [`dtw_distance`].
//! * Retrieval: per fold, every class MT is matched against all test clips
//!   of the fold (each clip a document); a hit with cost ≤ τ is relevant when
//!   its clip has the MT's class. Per class, counts are summed over the folds:
//!   precision = relevant hits / hits (0 when there are no hits), recall =
//!   relevant clips with at least one hit / relevant clips.
//!
//! Principal items: [`Clip`], [`evaluate_classification`], [`evaluate_retrieval`].

use rayon::prelude::*;

use super::annotate::{classify, open_set_label, retrieve, Competition, RetrievalHit};
use super::calibrate::{calibrate, Calibration, ClassExamples, NotCalibrated, DEFAULT_TAU};
use super::learn::{dtw_distance, learn_template, LearnOptions};
use super::matching::{HitParams, Matcher};
use super::TemplateError;
use crate::features::FeatureMatrix;

/// One labelled clip: its 30 Hz features, class and group (actor).
#[derive(Debug, Clone)]
pub struct Clip {
    /// A name for reports (the file path).
    pub name: String,
    /// Class label.
    pub label: String,
    /// Cross-validation group (the actor).
    pub group: String,
    /// The 30 Hz boolean feature matrix.
    pub features: FeatureMatrix,
}

/// (clip name, true label, predicted label).
pub type Prediction = (String, String, String);

/// Classification results of one method.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassificationResult {
    /// Class names, sorted.
    pub classes: Vec<String>,
    /// `confusion[t][p]`: clips of class t classified as p.
    pub confusion: Vec<Vec<usize>>,
    /// Correctly classified clips.
    pub correct: usize,
    /// Test clips.
    pub total: usize,
    /// Per test clip: (name, true label, predicted label).
    pub predictions: Vec<(String, String, String)>,
}

impl ClassificationResult {
    /// correct / total.
    pub fn accuracy(&self) -> f64 {
        if self.total == 0 {
            0.0
        } else {
            self.correct as f64 / self.total as f64
        }
    }
}

/// Retrieval counts of one class at one τ (summed over folds).
#[derive(Debug, Clone, PartialEq)]
pub struct ClassRetrieval {
    /// The class.
    pub class: String,
    /// Hits with cost ≤ τ.
    pub hits: usize,
    /// Of them, hits in a clip of the class.
    pub relevant_hits: usize,
    /// Test clips of the class.
    pub relevant_clips: usize,
    /// Test clips of the class with at least one hit.
    pub found_clips: usize,
}

impl ClassRetrieval {
    /// Adds the hits with cost ≤ `tau` of one fold's retrieval over `test`.
    fn count(&mut self, test: &[&Clip], hits: &[RetrievalHit], tau: f64) {
        let mut found = vec![false; test.len()];
        for h in hits.iter().filter(|h| h.hit.cost <= tau) {
            self.hits += 1;
            if test[h.doc].label == self.class {
                self.relevant_hits += 1;
                found[h.doc] = true;
            }
        }
        self.relevant_clips += test.iter().filter(|c| c.label == self.class).count();
        self.found_clips += found.iter().filter(|&&f| f).count();
    }

    fn empty(class: &str) -> ClassRetrieval {
        ClassRetrieval {
            class: class.to_string(),
            hits: 0,
            relevant_hits: 0,
            relevant_clips: 0,
            found_clips: 0,
        }
    }

    /// relevant_hits / hits (0 without hits).
    pub fn precision(&self) -> f64 {
        if self.hits == 0 {
            0.0
        } else {
            self.relevant_hits as f64 / self.hits as f64
        }
    }

    /// found_clips / relevant_clips (0 without relevant clips).
    pub fn recall(&self) -> f64 {
        if self.relevant_clips == 0 {
            0.0
        } else {
            self.found_clips as f64 / self.relevant_clips as f64
        }
    }
}

/// Retrieval results at one τ.
#[derive(Debug, Clone, PartialEq)]
pub struct RetrievalResult {
    /// The threshold.
    pub tau: f64,
    /// Per class, sorted by name.
    pub classes: Vec<ClassRetrieval>,
}

impl RetrievalResult {
    /// Mean precision over classes.
    pub fn macro_precision(&self) -> f64 {
        mean(self.classes.iter().map(ClassRetrieval::precision))
    }

    /// Mean recall over classes.
    pub fn macro_recall(&self) -> f64 {
        mean(self.classes.iter().map(ClassRetrieval::recall))
    }
}

fn mean(it: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = it.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        0.0
    } else {
        s / n as f64
    }
}

/// Options of the evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct EvalOptions {
    /// Learning parameters.
    pub learn: LearnOptions,
    /// Quantisation δ.
    pub delta: f64,
}

impl Default for EvalOptions {
    fn default() -> EvalOptions {
        EvalOptions {
            learn: LearnOptions::default(),
            delta: super::DEFAULT_DELTA,
        }
    }
}

fn sorted_unique(it: impl Iterator<Item = String>) -> Vec<String> {
    let mut v: Vec<String> = it.collect();
    v.sort();
    v.dedup();
    v
}

/// The class matchers learnt from the clips outside `group` (classes with
/// no training clip are skipped).
pub fn fold_matchers(
    clips: &[Clip],
    group: &str,
    classes: &[String],
    opts: &EvalOptions,
) -> Result<Vec<Matcher>, TemplateError> {
    classes
        .par_iter()
        .filter_map(|c| {
            let train: Vec<FeatureMatrix> = clips
                .iter()
                .filter(|x| x.group != group && &x.label == c)
                .map(|x| x.features.clone())
                .collect();
            (!train.is_empty()).then(|| {
                learn_template(c, &train, &opts.learn)
                    .map(|(t, _)| Matcher::new(&t.quantize(opts.delta)))
            })
        })
        .collect()
}

/// Leave-one-group-out classification with MTs and with the 1-NN baseline:
/// returns (MT result, 1-NN result).
pub fn evaluate_classification(
    clips: &[Clip],
    opts: &EvalOptions,
) -> Result<(ClassificationResult, ClassificationResult), TemplateError> {
    evaluate_classification_with(clips, opts, &|_, _| {})
}

/// [`evaluate_classification`], calling `on_fold(done, total)` after each
/// fold (for progress reports).
pub fn evaluate_classification_with(
    clips: &[Clip],
    opts: &EvalOptions,
    on_fold: &dyn Fn(usize, usize),
) -> Result<(ClassificationResult, ClassificationResult), TemplateError> {
    let classes = sorted_unique(clips.iter().map(|c| c.label.clone()));
    let groups = sorted_unique(clips.iter().map(|c| c.group.clone()));
    let mut preds_mt = Vec::new();
    let mut preds_nn = Vec::new();
    for g in &groups {
        let matchers = fold_matchers(clips, g, &classes, opts)?;
        let train: Vec<&Clip> = clips.iter().filter(|c| &c.group != g).collect();
        let test: Vec<&Clip> = clips.iter().filter(|c| &c.group == g).collect();
        let out: Vec<(Prediction, Prediction)> = test
            .par_iter()
            .map(|c| {
                let ranking = classify(&matchers, c.features.rows());
                let mt = ranking.first().map_or(String::new(), |s| s.label.clone());
                let nn = train
                    .iter()
                    .map(|t| (dtw_distance(c.features.rows(), t.features.rows()), &t.label))
                    .min_by(|a, b| a.0.total_cmp(&b.0))
                    .map_or(String::new(), |(_, l)| l.clone());
                (
                    (c.name.clone(), c.label.clone(), mt),
                    (c.name.clone(), c.label.clone(), nn),
                )
            })
            .collect();
        for (a, b) in out {
            preds_mt.push(a);
            preds_nn.push(b);
        }
        on_fold(preds_mt.len(), clips.len());
    }
    Ok((tally(&classes, preds_mt), tally(&classes, preds_nn)))
}

fn tally(classes: &[String], predictions: Vec<(String, String, String)>) -> ClassificationResult {
    let k = classes.len();
    let mut confusion = vec![vec![0usize; k]; k];
    let mut correct = 0;
    for (_, t, p) in &predictions {
        if t == p {
            correct += 1;
        }
        if let (Ok(ti), Ok(pi)) = (classes.binary_search(t), classes.binary_search(p)) {
            confusion[ti][pi] += 1;
        }
    }
    ClassificationResult {
        classes: classes.to_vec(),
        confusion,
        correct,
        total: predictions.len(),
        predictions,
    }
}

/// Leave-one-group-out retrieval at each τ of `taus` (see the module docs).
pub fn evaluate_retrieval(
    clips: &[Clip],
    taus: &[f64],
    opts: &EvalOptions,
) -> Result<Vec<RetrievalResult>, TemplateError> {
    evaluate_retrieval_with(clips, taus, opts, &|_, _| {})
}

/// [`evaluate_retrieval`], calling `on_fold(done, total)` after each fold
/// with the test clips done so far (for progress reports).
pub fn evaluate_retrieval_with(
    clips: &[Clip],
    taus: &[f64],
    opts: &EvalOptions,
    on_fold: &dyn Fn(usize, usize),
) -> Result<Vec<RetrievalResult>, TemplateError> {
    let mut done = 0;
    let classes = sorted_unique(clips.iter().map(|c| c.label.clone()));
    let groups = sorted_unique(clips.iter().map(|c| c.group.clone()));
    let mut results: Vec<RetrievalResult> = taus
        .iter()
        .map(|&tau| RetrievalResult {
            tau,
            classes: classes.iter().map(|c| ClassRetrieval::empty(c)).collect(),
        })
        .collect();
    let max_tau = taus.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    for g in &groups {
        let matchers = fold_matchers(clips, g, &classes, opts)?;
        let test: Vec<&Clip> = clips.iter().filter(|c| &c.group == g).collect();
        let docs: Vec<&[u64]> = test.iter().map(|c| c.features.rows()).collect();
        for m in &matchers {
            let ci = classes
                .binary_search(&m.name().to_string())
                .expect("class of a matcher");
            let hits = retrieve(m, &docs, &HitParams::with_tau(max_tau));
            for r in &mut results {
                r.classes[ci].count(&test, &hits, r.tau);
            }
        }
        done += test.len();
        on_fold(done, clips.len());
    }
    Ok(results)
}

/// A class MT of one fold with its calibrated threshold.
#[derive(Debug, Clone)]
pub struct CalibratedModel {
    /// The class MT, quantised.
    pub matcher: Matcher,
    /// τ_c, or [`DEFAULT_TAU`] when not calibrated.
    pub tau: f64,
    /// The calibration, or why there is none.
    pub calibration: Result<Calibration, NotCalibrated>,
}

/// The class MTs learnt from the clips outside `group` (all clips when
/// `group` is `None`), each calibrated ([`calibrate`]) over the actors of
/// its own training clips, with the training clips of the other classes as
/// negatives: the clips of `group` are seen neither by learning nor by
/// calibration.
pub fn fold_models(
    clips: &[Clip],
    group: Option<&str>,
    classes: &[String],
    opts: &EvalOptions,
) -> Result<Vec<CalibratedModel>, TemplateError> {
    let train: Vec<&Clip> = clips
        .iter()
        .filter(|x| group.is_none_or(|g| x.group != g))
        .collect();
    classes
        .par_iter()
        .filter_map(|c| {
            let own: Vec<&&Clip> = train.iter().filter(|x| &x.label == c).collect();
            if own.is_empty() {
                return None;
            }
            let feats: Vec<FeatureMatrix> = own.iter().map(|x| x.features.clone()).collect();
            let groups: Vec<&str> = own.iter().map(|x| x.group.as_str()).collect();
            let negatives: Vec<FeatureMatrix> = train
                .iter()
                .filter(|x| &x.label != c)
                .map(|x| x.features.clone())
                .collect();
            Some((|| {
                let (t, _) = learn_template(c, &feats, &opts.learn)?;
                let class = ClassExamples {
                    name: c,
                    clips: &feats,
                    groups: &groups,
                };
                let calibration = calibrate(&class, &negatives, &opts.learn, opts.delta)?;
                Ok(CalibratedModel {
                    matcher: Matcher::new(&t.quantize(opts.delta)),
                    tau: calibration.as_ref().map_or(DEFAULT_TAU, |c| c.tau),
                    calibration,
                })
            })())
        })
        .collect()
}

/// One open-set answer: (clip, held-out group of the fold or `"all"`,
/// label given, its cost).
pub type OpenSetAnswer = (String, String, Option<String>, f64);

/// Leave-one-group-out figures with each template's own τ_c
/// ([`evaluate_calibrated`]).
#[derive(Debug, Clone)]
pub struct CalibratedReport {
    /// Retrieval at each class's τ_c (`tau` is NaN: per class).
    pub retrieval: RetrievalResult,
    /// Open-set classification of the labelled clips (competition on):
    /// (clip, true label, label given or `None`).
    pub classification: Vec<(String, String, Option<String>)>,
    /// Per fold (held-out group) and class: τ_c and the calibration's F1
    /// (`None` when not calibrated).
    pub taus: Vec<(String, String, f64, Option<f64>)>,
    /// The "none of these" clips classified by each fold's templates and by
    /// templates learnt and calibrated on every labelled clip (`"all"`).
    pub none: Vec<OpenSetAnswer>,
}

impl CalibratedReport {
    /// Labelled clips given their own class.
    pub fn correct(&self) -> usize {
        self.classification
            .iter()
            .filter(|c| c.2.as_deref() == Some(c.1.as_str()))
            .count()
    }

    /// Labelled clips answered "none of these".
    pub fn rejected(&self) -> usize {
        self.classification.iter().filter(|c| c.2.is_none()).count()
    }

    /// "None of these" answers that wrongly gave a class, per fold name.
    pub fn none_given_a_class(&self, fold: &str) -> usize {
        self.none
            .iter()
            .filter(|n| n.1 == fold && n.2.is_some())
            .count()
    }
}

/// Leave-one-group-out retrieval and open-set classification with each
/// class's calibrated τ_c ([`fold_models`]), and the answers for the
/// `none` clips (of no class; never used for learning or calibration).
pub fn evaluate_calibrated(
    clips: &[Clip],
    none: &[Clip],
    opts: &EvalOptions,
    on_fold: &dyn Fn(usize, usize),
) -> Result<CalibratedReport, TemplateError> {
    let classes = sorted_unique(clips.iter().map(|c| c.label.clone()));
    let groups = sorted_unique(clips.iter().map(|c| c.group.clone()));
    let comp = Competition::default();
    let mut retrieval = RetrievalResult {
        tau: f64::NAN,
        classes: classes.iter().map(|c| ClassRetrieval::empty(c)).collect(),
    };
    let (mut classification, mut taus, mut none_answers) = (Vec::new(), Vec::new(), Vec::new());
    let mut folds: Vec<Option<&str>> = groups.iter().map(|g| Some(g.as_str())).collect();
    folds.push(None);
    for (k, g) in folds.iter().enumerate() {
        let models = fold_models(clips, *g, &classes, opts)?;
        let ms: Vec<Matcher> = models.iter().map(|m| m.matcher.clone()).collect();
        let tau_of = |label: &str| {
            models
                .iter()
                .find(|m| m.matcher.name() == label)
                .map_or(DEFAULT_TAU, |m| m.tau)
        };
        let decide = |c: &Clip| {
            let ranking = classify(&ms, c.features.rows());
            let best = open_set_label(&ranking, tau_of, Some(&comp));
            let cost = ranking.first().map_or(f64::INFINITY, |s| s.cost);
            (best.map(|s| s.label.clone()), cost)
        };
        let fold_name = g.unwrap_or("all").to_string();
        none_answers.extend(
            none.par_iter()
                .map(|c| {
                    let (label, cost) = decide(c);
                    (c.name.clone(), fold_name.clone(), label, cost)
                })
                .collect::<Vec<_>>(),
        );
        let Some(g) = g else { continue };
        for m in &models {
            taus.push((
                g.to_string(),
                m.matcher.name().to_string(),
                m.tau,
                m.calibration.as_ref().ok().map(|c| c.f1),
            ));
        }
        let test: Vec<&Clip> = clips.iter().filter(|c| &c.group == g).collect();
        classification.extend(
            test.par_iter()
                .map(|c| (c.name.clone(), c.label.clone(), decide(c).0))
                .collect::<Vec<_>>(),
        );
        let docs: Vec<&[u64]> = test.iter().map(|c| c.features.rows()).collect();
        for m in &models {
            let ci = classes
                .binary_search(&m.matcher.name().to_string())
                .expect("class of a model");
            let hits = retrieve(&m.matcher, &docs, &HitParams::with_tau(m.tau));
            retrieval.classes[ci].count(&test, &hits, m.tau);
        }
        on_fold(k + 1, folds.len());
    }
    Ok(CalibratedReport {
        retrieval,
        classification,
        taus,
        none: none_answers,
    })
}
