//! MT-based annotation, classification and retrieval (seed §5.4,
//! algorithms.md §7.7).
//!
//! * [`annotate`]: one motion against many class MTs: per class its Δ curve
//!   and hits, plus a non-overlapping labelling in which competing classes
//!   are resolved by lowest cost ([`resolve_overlaps`]).
//! * [`classify`]: the ranking of all classes for one clip by the minimum
//!   of Δ over the clip, lowest first (the protocol of correction 15).
//! * [`retrieve`]: all hits of one MT across many documents, sorted by
//!   cost.
//!
//! Documents are independent (the toolbox separates them by NaN columns, so
//! no path crosses a boundary); work is spread over documents (or classes)
//! with rayon.
//!
//! Retrieval runs the DP over every frame. An exact per-block lower bound on
//! Δ_C, running the DP only on windows whose bound allowed a hit, was
//! measured and dropped: computing the bound and the windows cost more than
//! the vectorised full DP it tried to avoid. The keyframe pre-selection of
//! [`super::keyframes`] computes fewer cells, at the price of recall.

use rayon::prelude::*;

use super::matching::{extract_hits, DistanceCurve, HitParams, MatchHit, MatchScratch, Matcher};
use crate::cancel::{Cancel, Cancelled};

/// The native frames of a motion's 30 Hz template frames: 30 Hz frame t
/// is native frame t · step (step = round(fps / 30) ≥ 1, as
/// [`FeatureMatrix::decimate_to`](crate::features::FeatureMatrix::decimate_to)
/// keeps them), and an inclusive end t stands for native frames up to
/// (t + 1) · step − 1, within the motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NativeFrames {
    /// Native frame rate.
    pub fps: f64,
    /// Decimation step to the template rate.
    pub step: usize,
    /// Native frames of the motion.
    pub n_frames: usize,
}

impl NativeFrames {
    /// The clock of a motion of `n_frames` frames at `fps`.
    pub fn new(fps: f64, n_frames: usize) -> NativeFrames {
        let k = (fps / super::TEMPLATE_FPS).round();
        let step = if k.is_finite() && k >= 1.0 {
            k as usize
        } else {
            1
        };
        NativeFrames {
            fps,
            step,
            n_frames,
        }
    }

    /// The native frames (first, last inclusive) and seconds (start, end:
    /// the end of the last frame) of 30 Hz frames `start..=end`.
    pub fn range(&self, start: usize, end: usize) -> (usize, usize, f64, f64) {
        let e = ((end + 1) * self.step)
            .saturating_sub(1)
            .min(self.n_frames.saturating_sub(1));
        let s = (start * self.step).min(e);
        (s, e, s as f64 / self.fps, (e + 1) as f64 / self.fps)
    }
}

/// One labelled interval of an [`Annotation`].
#[derive(Debug, Clone, PartialEq)]
pub struct AnnotationHit {
    /// The class (template name).
    pub label: String,
    /// First frame (30 Hz, 0-based).
    pub start_frame: usize,
    /// Last frame (inclusive).
    pub end_frame: usize,
    /// Δ_C at the end frame.
    pub cost: f64,
}

/// The result of [`annotate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Annotation {
    /// Frame rate of the curves and frames.
    pub fps: f64,
    /// Per class (in the order of the matchers): its name and Δ curve.
    pub curves: Vec<(String, DistanceCurve)>,
    /// Every hit of every class, sorted by start frame, then cost.
    pub hits: Vec<AnnotationHit>,
    /// Non-overlapping labelling: hits taken by increasing cost, dropping
    /// any that overlaps an accepted one ([`resolve_overlaps`]).
    pub segments: Vec<AnnotationHit>,
}

/// One class of a [`classify`] ranking.
#[derive(Debug, Clone, PartialEq)]
pub struct ClassScore {
    /// The class (template name).
    pub label: String,
    /// min over the clip of Δ_C (+∞ when the clip is too short for any path).
    pub cost: f64,
}

/// One hit of [`retrieve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RetrievalHit {
    /// Index of the document in the input slice.
    pub doc: usize,
    /// The match inside the document.
    pub hit: MatchHit,
}

/// Competition between classes (issue 18, item 3; **our design**): a hit
/// of class c is kept only where no other class has a *clearly* lower cost
/// on an *overlapping* interval.
///
/// * **Overlap**: the two intervals share at least `min_overlap` (½) of
///   the shorter one's frames. DTW paths often reach a few frames into a
///   neighbouring motion; half the shorter interval is the same motion.
/// * **Clearly lower**: the other class's cost is below `(1 − margin)`
///   (0.8) times c's: a fifth lower. Near-ties keep both hits, since Δ_C
///   of different classes differ by a few hundredths on ambiguous poses.
/// * **Competitors** are the other classes' matches whatever their own
///   threshold: their hits at the largest τ of any class (a match below
///   c's cost is below that τ). A class that never reaches its own τ can
///   thus still veto a class that explains the frames worse.
///
/// Only hit lists change; Δ curves are the same with or without it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Competition {
    /// Relative margin of "clearly lower" (0.2).
    pub margin: f64,
    /// Fraction of the shorter interval two hits must share (0.5).
    pub min_overlap: f64,
}

impl Default for Competition {
    fn default() -> Competition {
        Competition {
            margin: 0.2,
            min_overlap: 0.5,
        }
    }
}

impl Competition {
    /// Whether `other` (another class) beats `h` under this rule.
    pub fn beats(&self, other: &AnnotationHit, h: &AnnotationHit) -> bool {
        if other.label == h.label || other.cost >= (1.0 - self.margin) * h.cost {
            return false;
        }
        let lo = h.start_frame.max(other.start_frame);
        let hi = h.end_frame.min(other.end_frame);
        let shorter = (h.end_frame - h.start_frame).min(other.end_frame - other.start_frame) + 1;
        hi >= lo && (hi - lo + 1) as f64 >= self.min_overlap * shorter as f64
    }

    /// The hits of `hits` that no competitor of `candidates` beats (order kept).
    pub fn filter(
        &self,
        hits: &[AnnotationHit],
        candidates: &[AnnotationHit],
    ) -> Vec<AnnotationHit> {
        hits.iter()
            .filter(|h| !candidates.iter().any(|k| self.beats(k, h)))
            .cloned()
            .collect()
    }
}

/// Annotates one motion (its 30 Hz feature rows) with many class MTs.
pub fn annotate(matchers: &[Matcher], rows: &[u64], fps: f64, params: &HitParams) -> Annotation {
    match annotate_with_cancel(matchers, rows, fps, params, &Cancel::never()) {
        Ok(a) => a,
        Err(_) => unreachable!("never cancelled"),
    }
}

/// [`annotate`] checking `cancel` between blocks of DP cells: every class
/// at `params.tau`, no competition (the toolbox's annotation).
pub fn annotate_with_cancel(
    matchers: &[Matcher],
    rows: &[u64],
    fps: f64,
    params: &HitParams,
    cancel: &Cancel,
) -> Result<Annotation, Cancelled> {
    let taus = vec![params.tau; matchers.len()];
    annotate_classes(matchers, &taus, rows, fps, params, None, cancel)
}

/// Annotation with one threshold per class (`taus[i]` for `matchers[i]`;
/// the other hit parameters from `params`) and optionally [`Competition`].
pub fn annotate_classes(
    matchers: &[Matcher],
    taus: &[f64],
    rows: &[u64],
    fps: f64,
    params: &HitParams,
    competition: Option<&Competition>,
    cancel: &Cancel,
) -> Result<Annotation, Cancelled> {
    assert_eq!(matchers.len(), taus.len(), "one τ per class");
    // hits at a lower τ are those at a higher one with cost ≤ τ (extraction
    // visits frames in cost order), so one extraction at the largest τ
    // gives both the hits and the competitors
    let max_tau = taus.iter().copied().fold(0.0, f64::max);
    let wide = HitParams {
        tau: max_tau,
        ..*params
    };
    let per_class: Vec<(DistanceCurve, Vec<MatchHit>)> = matchers
        .par_iter()
        .map(|m| {
            let c = m.curve_cancellable(rows, cancel)?;
            let h = extract_hits(&c, &wide);
            Ok((c, h))
        })
        .collect::<Result<_, Cancelled>>()?;
    let mut hits = Vec::new();
    let mut candidates = Vec::new();
    let mut curves = Vec::with_capacity(matchers.len());
    for ((m, &tau), (c, h)) in matchers.iter().zip(taus).zip(per_class) {
        for h in h {
            let lh = AnnotationHit {
                label: m.name().to_string(),
                start_frame: h.start_frame,
                end_frame: h.end_frame,
                cost: h.cost,
            };
            if h.cost <= tau {
                hits.push(lh.clone());
            }
            candidates.push(lh);
        }
        curves.push((m.name().to_string(), c));
    }
    if let Some(comp) = competition {
        hits = comp.filter(&hits, &candidates);
    }
    hits.sort_by(|a, b| {
        a.start_frame
            .cmp(&b.start_frame)
            .then(a.cost.total_cmp(&b.cost))
    });
    let segments = resolve_overlaps(&hits);
    Ok(Annotation {
        fps,
        curves,
        hits,
        segments,
    })
}

/// Competing classes resolved by lowest cost (algorithms.md §7.7; the
/// overlap rule is ours): hits are accepted in increasing cost; a hit is
/// dropped when it shares more than a quarter of the shorter interval's
/// frames with an accepted one (DTW paths often reach a few frames into the
/// neighbouring motion). The result is sorted by start frame.
pub fn resolve_overlaps(hits: &[AnnotationHit]) -> Vec<AnnotationHit> {
    let mut order: Vec<&AnnotationHit> = hits.iter().collect();
    order.sort_by(|a, b| {
        a.cost
            .total_cmp(&b.cost)
            .then(a.start_frame.cmp(&b.start_frame))
    });
    let mut kept: Vec<AnnotationHit> = Vec::new();
    for h in order {
        let clash = kept.iter().any(|k| {
            let lo = h.start_frame.max(k.start_frame);
            let hi = h.end_frame.min(k.end_frame);
            let shorter = (h.end_frame - h.start_frame).min(k.end_frame - k.start_frame) + 1;
            hi >= lo && 4 * (hi - lo + 1) > shorter
        });
        if !clash {
            kept.push(h.clone());
        }
    }
    kept.sort_by_key(|h| h.start_frame);
    kept
}

/// Ranks all classes for one clip by min Δ_C over the clip, lowest first
/// (ties keep the matchers' order).
pub fn classify(matchers: &[Matcher], rows: &[u64]) -> Vec<ClassScore> {
    match classify_with_cancel(matchers, rows, &Cancel::never()) {
        Ok(s) => s,
        Err(_) => unreachable!("never cancelled"),
    }
}

/// [`classify`] checking `cancel` between blocks of DP cells.
pub fn classify_with_cancel(
    matchers: &[Matcher],
    rows: &[u64],
    cancel: &Cancel,
) -> Result<Vec<ClassScore>, Cancelled> {
    let mut scores: Vec<ClassScore> = matchers
        .par_iter()
        .map(|m| {
            Ok(ClassScore {
                label: m.name().to_string(),
                cost: m
                    .curve_cancellable(rows, cancel)?
                    .min()
                    .map_or(f64::INFINITY, |(_, v)| v),
            })
        })
        .collect::<Result<_, Cancelled>>()?;
    scores.sort_by(|a, b| a.cost.total_cmp(&b.cost));
    Ok(scores)
}

/// The open-set label of a [`classify`] ranking (issue 18, item 2; our
/// rule): the lowest-cost class whose cost reaches its own threshold
/// (`tau_of(label)`), or `None` when no class does. With `competition`,
/// also `None` when another class, reaching its threshold or not, has a
/// clearly lower cost ([`Competition::margin`]; the clip is the one
/// interval they share).
pub fn open_set_label<'a>(
    ranking: &'a [ClassScore],
    tau_of: impl Fn(&str) -> f64,
    competition: Option<&Competition>,
) -> Option<&'a ClassScore> {
    let best = ranking
        .iter()
        .filter(|s| s.cost.is_finite() && s.cost <= tau_of(&s.label))
        .min_by(|a, b| a.cost.total_cmp(&b.cost))?;
    let undercut = competition.is_some_and(|c| {
        ranking
            .iter()
            .any(|s| s.label != best.label && s.cost < (1.0 - c.margin) * best.cost)
    });
    (!undercut).then_some(best)
}

fn sort_hits(hits: &mut [RetrievalHit]) {
    hits.sort_by(|a, b| {
        a.hit
            .cost
            .total_cmp(&b.hit.cost)
            .then(a.doc.cmp(&b.doc))
            .then(a.hit.end_frame.cmp(&b.hit.end_frame))
    });
}

/// All hits of one MT in many documents (30 Hz rows each), sorted by cost,
/// at most `params.max_hits` in all (the toolbox's global cap).
pub fn retrieve(matcher: &Matcher, docs: &[&[u64]], params: &HitParams) -> Vec<RetrievalHit> {
    match retrieve_with_cancel(matcher, docs, params, &Cancel::never()) {
        Ok(h) => h,
        Err(_) => unreachable!("never cancelled"),
    }
}

/// [`retrieve`] checking `cancel` before every document and between blocks
/// of DP cells.
pub fn retrieve_with_cancel(
    matcher: &Matcher,
    docs: &[&[u64]],
    params: &HitParams,
    cancel: &Cancel,
) -> Result<Vec<RetrievalHit>, Cancelled> {
    let per_doc: Vec<Vec<RetrievalHit>> = docs
        .par_iter()
        .enumerate()
        .map_init(
            || (MatchScratch::default(), DistanceCurve::default()),
            |(scratch, curve), (doc, rows)| {
                cancel.check()?;
                matcher.curve_with_cancel(rows, scratch, curve, cancel)?;
                Ok(extract_hits(curve, params)
                    .into_iter()
                    .map(|hit| RetrievalHit { doc, hit })
                    .collect::<Vec<_>>())
            },
        )
        .collect::<Result<_, Cancelled>>()?;
    let mut hits: Vec<RetrievalHit> = per_doc.into_iter().flatten().collect();
    sort_hits(&mut hits);
    hits.truncate(params.max_hits);
    Ok(hits)
}
