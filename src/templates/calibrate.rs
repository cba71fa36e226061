//! Per-class hit thresholds τ_c calibrated by cross-validation over the
//! actors of the training examples (issue 18, item 1; **our design**, the
//! toolbox has one global τ, algorithms.md §7.5).
//!
//! # The procedure
//!
//! The training clips of a class carry a group each (the actor). For every
//! group g with clips (a *fold*), the class MT is learnt from the clips of
//! the other groups only ([`actor_folds`]: the fold's training and test
//! clips are disjoint) and quantised with the template's δ. Then
//!
//! * **positives**: for every clip of g, min Δ_C over the clip (the best
//!   match a clip of an actor the template has not seen gets);
//! * **negatives**: for every labelled clip of *another* class, min Δ_C
//!   over the clip, with the same fold template (a negative clip yields a
//!   false hit at τ exactly when its minimum is ≤ τ).
//!
//! A class with fewer than two groups has no fold and is not calibrated;
//! neither is one without negatives (there is nothing to trade recall
//! against). The caller then keeps the fixed τ (0.1) and says so.
//!
//! # The rule ([`choose_tau`])
//!
//! Sort the pooled scores. Between two consecutive distinct scores, a
//! threshold accepts the same positives (TP) and negatives (FP), so F1 =
//! 2 TP / (2 TP + FP + FN) is constant on each gap. τ_c is the **middle
//! of the gap with the best F1**: ties go to the widest gap, then to the
//! lower one. The middle rather than the edge leaves the same room on both
//! sides for actors the calibration has not seen (max-margin, the choice
//! of a linear SVM in one dimension). When the best gap has no score above
//! it (every score accepted), τ_c = 1.25 × the largest score.
//!
//! The fold templates are learnt from fewer clips than the final one, so
//! their positive Δ are, if anything, higher than the final template's on a
//! new actor: the rule errs on the side of recall.
//!
//! Principal items: [`Calibration`], [`calibrate`], [`actor_folds`],
//! [`choose_tau`].

use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use super::learn::{learn_template, LearnOptions};
use super::matching::Matcher;
use super::TemplateError;
use crate::features::FeatureMatrix;

/// The rule [`choose_tau`] implements, as stored in [`Calibration::rule`].
pub const RULE: &str = "loao-best-f1-gap-middle";

/// The hit threshold τ of an uncalibrated template (the toolbox's, §7.5).
pub const DEFAULT_TAU: f64 = 0.1;

/// A template's calibrated threshold and how it was found (stored in the
/// template JSON as `"calibration"`; additive: no template cell depends on
/// it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The calibrated hit threshold τ_c on Δ_C.
    pub tau: f64,
    /// The rule that chose it ([`RULE`]).
    pub rule: String,
    /// The quantisation δ the fold templates were matched with.
    pub delta: f64,
    /// Folds (held-out groups).
    pub folds: usize,
    /// Positive scores (held-out clips of the class).
    pub positives: usize,
    /// Negative scores (clips of other classes, per fold).
    pub negatives: usize,
    /// Of the positive scores, those ≤ τ_c.
    pub true_positives: usize,
    /// Of the negative scores, those ≤ τ_c.
    pub false_positives: usize,
    /// F1 of τ_c on the calibration scores.
    pub f1: f64,
}

/// One cross-validation fold: the clips (indices into the input) learnt
/// from and those scored, which never share a group.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Fold {
    /// The held-out group.
    pub held_out: String,
    /// Indices of the training clips (every other group).
    pub train: Vec<usize>,
    /// Indices of the held-out clips.
    pub test: Vec<usize>,
}

/// Leave-one-group-out folds over `groups` (one entry per clip), in
/// sorted group order; a group with every clip gives no fold (nothing to
/// learn from).
pub fn actor_folds<S: AsRef<str>>(groups: &[S]) -> Vec<Fold> {
    let mut names: Vec<&str> = groups.iter().map(AsRef::as_ref).collect();
    names.sort_unstable();
    names.dedup();
    names
        .iter()
        .filter_map(|&g| {
            let (test, train): (Vec<usize>, Vec<usize>) =
                (0..groups.len()).partition(|&i| groups[i].as_ref() == g);
            (!train.is_empty()).then(|| Fold {
                held_out: g.to_string(),
                train,
                test,
            })
        })
        .collect()
}

/// The scores of a calibration: per fold, the held-out positives' and the
/// negatives' min Δ_C.
#[derive(Debug, Clone, PartialEq)]
pub struct Scores {
    /// The folds, in [`actor_folds`] order.
    pub folds: Vec<Fold>,
    /// Positive scores (min Δ_C of held-out clips; +∞ when too short).
    pub positives: Vec<f64>,
    /// Negative scores.
    pub negatives: Vec<f64>,
}

fn min_delta(m: &Matcher, rows: &[u64]) -> f64 {
    m.curve(rows).min().map_or(f64::INFINITY, |(_, v)| v)
}

/// The training examples of one class: its name, its clips (30 Hz) and the
/// group (performer) of each clip.
#[derive(Debug, Clone, Copy)]
pub struct ClassExamples<'a, S> {
    /// The class.
    pub name: &'a str,
    /// Its training clips.
    pub clips: &'a [FeatureMatrix],
    /// One group per clip.
    pub groups: &'a [S],
}

/// The fold scores of a class ([`Scores`]; module docs).
pub fn fold_scores<S: AsRef<str> + Sync>(
    class: &ClassExamples<'_, S>,
    negatives: &[FeatureMatrix],
    learn: &LearnOptions,
    delta: f64,
) -> Result<Scores, TemplateError> {
    let (name, clips, groups) = (class.name, class.clips, class.groups);
    if clips.len() != groups.len() {
        return Err(TemplateError::Invalid(format!(
            "{} clips and {} groups",
            clips.len(),
            groups.len()
        )));
    }
    let folds = actor_folds(groups);
    let per_fold: Vec<(Vec<f64>, Vec<f64>)> = folds
        .par_iter()
        .map(|f| {
            let train: Vec<FeatureMatrix> = f.train.iter().map(|&i| clips[i].clone()).collect();
            let (t, _) = learn_template(name, &train, learn)?;
            let m = Matcher::new(&t.quantize(delta));
            let pos = f
                .test
                .iter()
                .map(|&i| min_delta(&m, clips[i].rows()))
                .collect();
            let neg = negatives
                .par_iter()
                .map(|n| min_delta(&m, n.rows()))
                .collect();
            Ok((pos, neg))
        })
        .collect::<Result<_, TemplateError>>()?;
    let (mut positives, mut negs) = (Vec::new(), Vec::new());
    for (p, n) in per_fold {
        positives.extend(p);
        negs.extend(n);
    }
    Ok(Scores {
        folds,
        positives,
        negatives: negs,
    })
}

/// Why a template was not calibrated (what the caller says in its answer).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum NotCalibrated {
    /// No negative clips were given.
    NoNegatives,
    /// The examples come from fewer than two groups (actors): no fold.
    OneGroup,
}

impl std::fmt::Display for NotCalibrated {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NotCalibrated::NoNegatives => {
                "not calibrated: no negatives (clips of other classes) were given; the fixed τ = 0.1 applies"
            }
            NotCalibrated::OneGroup => {
                "not calibrated: the examples come from fewer than two actors, so no actor can be held out; the fixed τ = 0.1 applies"
            }
        })
    }
}

/// Calibrates τ_c for a class from its training examples and the
/// `negatives` (module docs). Deterministic: the same inputs give the same
/// calibration, to the bit.
pub fn calibrate<S: AsRef<str> + Sync>(
    class: &ClassExamples<'_, S>,
    negatives: &[FeatureMatrix],
    learn: &LearnOptions,
    delta: f64,
) -> Result<Result<Calibration, NotCalibrated>, TemplateError> {
    if negatives.is_empty() {
        return Ok(Err(NotCalibrated::NoNegatives));
    }
    let s = fold_scores(class, negatives, learn, delta)?;
    if s.folds.is_empty() {
        return Ok(Err(NotCalibrated::OneGroup));
    }
    let tau = choose_tau(&s.positives, &s.negatives);
    let tp = s.positives.iter().filter(|&&x| x <= tau).count();
    let fp = s.negatives.iter().filter(|&&x| x <= tau).count();
    Ok(Ok(Calibration {
        tau,
        rule: RULE.to_string(),
        delta,
        folds: s.folds.len(),
        positives: s.positives.len(),
        negatives: s.negatives.len(),
        true_positives: tp,
        false_positives: fp,
        f1: f1(tp, fp, s.positives.len() - tp),
    }))
}

fn f1(tp: usize, fp: usize, fn_: usize) -> f64 {
    if tp == 0 {
        0.0
    } else {
        2.0 * tp as f64 / (2 * tp + fp + fn_) as f64
    }
}

/// τ_c from positive and negative scores by the rule of the module docs:
/// the middle of the gap between consecutive distinct finite scores with
/// the best F1, ties to the widest gap, then the lower one. Without a
/// finite positive score: 0 hits are best, τ_c = half the smallest finite
/// score (or [`DEFAULT_TAU`] when there is none).
pub fn choose_tau(positives: &[f64], negatives: &[f64]) -> f64 {
    // (score, is_positive), finite scores only, ascending
    let mut all: Vec<(f64, bool)> = positives
        .iter()
        .map(|&x| (x, true))
        .chain(negatives.iter().map(|&x| (x, false)))
        .filter(|(x, _)| x.is_finite())
        .collect();
    all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let n_pos = positives.len();
    if !all.iter().any(|p| p.1) {
        return all.first().map_or(DEFAULT_TAU, |p| p.0 / 2.0);
    }
    // best: (f1, gap width, -lower) as a key, and τ
    let mut best: Option<(f64, f64, f64)> = None; // (f1, width, tau)
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut i = 0;
    while i < all.len() {
        let x = all[i].0;
        while i < all.len() && all[i].0 == x {
            if all[i].1 {
                tp += 1
            } else {
                fp += 1
            }
            i += 1;
        }
        let score = f1(tp, fp, n_pos - tp);
        let (width, tau) = match all.get(i) {
            Some(&(next, _)) => (next - x, (x + next) / 2.0),
            None => (f64::INFINITY, 1.25 * x),
        };
        let better = match best {
            None => true,
            Some((bf, bw, _)) => score > bf || (score == bf && width > bw),
        };
        if better {
            best = Some((score, width, tau));
        }
    }
    best.map_or(DEFAULT_TAU, |b| b.2)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separable_scores_give_the_middle_of_the_gap() {
        assert_eq!(choose_tau(&[0.01, 0.03], &[0.07, 0.2]), 0.05);
    }

    #[test]
    fn overlapping_scores_give_the_best_f1_gap() {
        // positives 0.02 0.04 0.09, negatives 0.05 0.06 0.3:
        // at 0.04 → TP 2, FP 0, FN 1: F1 0.8; at 0.09 → TP 3, FP 2: F1 0.75
        assert!((choose_tau(&[0.02, 0.04, 0.09], &[0.05, 0.06, 0.3]) - 0.045).abs() < 1e-12);
    }

    #[test]
    fn equal_f1_goes_to_the_widest_gap() {
        // F1 2/3 above 0.01 (TP 1, FN 1; gap 0.01) and above 0.1 (TP 2,
        // FP 2; gap 0.4): the wider gap wins
        let t = choose_tau(&[0.01, 0.1], &[0.02, 0.03, 0.5]);
        assert!((t - 0.3).abs() < 1e-12, "{t}");
    }

    #[test]
    fn all_scores_accepted_gives_a_quarter_more_than_the_largest() {
        assert!((choose_tau(&[0.02, 0.04], &[]) - 0.05).abs() < 1e-12);
    }

    #[test]
    fn folds_are_disjoint_and_cover_every_group() {
        let groups = ["bk", "bd", "bk", "dg", "bd"];
        let folds = actor_folds(&groups);
        assert_eq!(folds.len(), 3);
        for f in &folds {
            assert!(f.test.iter().all(|&i| groups[i] == f.held_out));
            assert!(f.train.iter().all(|&i| groups[i] != f.held_out));
            assert_eq!(f.train.len() + f.test.len(), groups.len());
        }
        assert!(actor_folds(&["a", "a"]).is_empty());
    }
}
