//! Class motion templates in the store: learning from stored motion ranges,
//! editing, and matching (annotation, classification, retrieval) against
//! stored motions (paper §5.3–5.4, algorithms.md §7).
//!
//! Sizes are checked before anything is allocated or computed (`[limits]`,
//! answered 422 `limit_exceeded` naming the key): the length of each
//! example (`limits.max_example_s`) and their number
//! (`limits.max_examples_per_template`), the columns of a template given as
//! JSON ([`Engine::max_template_columns`]), and the DTW cells of a request
//! (`limits.max_dp_cells`: template columns × frames, summed over templates
//! and motions; for learning, every pairwise alignment of every iteration).
//! The matching and learning loops check a [`Cancel`] token.

use serde::{Deserialize, Serialize};

use super::{Engine, Error};
use crate::cancel::Cancel;
use crate::features::FeatureMatrix;
use crate::store::{now_s, sha256_hex, StoreError};
use crate::templates::annotate::{annotate_with_cancel, classify_with_cancel};
use crate::templates::matching::{extract_hits, DistanceCurve, Scratch};
use crate::templates::{
    learn_template_with_cancel, HitParams, LearnOptions, Matcher, MotionTemplate, TemplateError,
    TemplateJson, DEFAULT_DELTA, TEMPLATE_FPS,
};

/// A stored template.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct TemplateRecord {
    /// Template id.
    pub id: String,
    /// Class name (the label hits carry).
    pub name: String,
    /// Quantisation threshold δ used for matching (default 0.1).
    pub delta: f64,
    /// The real-valued MT: `{"name", "features", "fps": 30, "matrix": [[f values] per column], "weights"}`.
    #[schema(value_type = Object)]
    pub template: TemplateJson,
    /// The examples it was learnt from.
    pub examples: Vec<ExampleRef>,
    /// Seconds since the Unix epoch.
    pub created_at: u64,
}

/// A range of a stored motion.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct ExampleRef {
    /// The motion.
    pub motion_id: String,
    /// First native frame (default 0).
    pub from_frame: Option<usize>,
    /// Last native frame, inclusive (default: the last).
    pub to_frame: Option<usize>,
}

/// One hit of a template in a motion.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct TemplateHit {
    /// The class (template name).
    pub label: String,
    /// The template.
    pub template_id: String,
    /// The motion.
    pub motion_id: String,
    /// First frame at 30 Hz.
    pub start_frame: usize,
    /// Last frame (inclusive) at 30 Hz.
    pub end_frame: usize,
    /// Start in seconds.
    pub start_s: f64,
    /// End in seconds.
    pub end_s: f64,
    /// Δ_C at the end frame (lower is better).
    pub cost: f64,
}

/// One class of a classification.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct ClassRank {
    /// The class (template name).
    pub label: String,
    /// The template.
    pub template_id: String,
    /// min over the clip of Δ_C (null when the clip is shorter than any path).
    pub cost: Option<f64>,
}

/// Δ curves and hits of one motion against several templates.
#[derive(Debug, Clone, Serialize, utoipa::ToSchema)]
pub struct AnnotationResult {
    /// Frame rate of the curves (30 / step).
    pub fps: f64,
    /// Per class: Δ_C per (kept) frame; null where no path ends.
    pub curves: std::collections::BTreeMap<String, Vec<Option<f64>>>,
    /// Hits below τ, by start frame.
    pub hits: Vec<TemplateHit>,
    /// A non-overlapping labelling (lowest cost first).
    pub segments: Vec<TemplateHit>,
}

fn invalid(message: impl Into<String>) -> Error {
    Error::BadRequest {
        code: "invalid_field",
        message: message.into(),
    }
}

fn template_err(e: TemplateError) -> Error {
    match e {
        TemplateError::Cancelled(c) => c.into(),
        e => invalid(e.to_string()),
    }
}

/// Frames of an `n`-frame range at `fps` after decimation to the template
/// rate ([`FeatureMatrix::decimate_to`]: every k-th frame, k = round(fps / 30) ≥ 1).
fn frames_30(n: usize, fps: f64) -> u64 {
    let k = (fps / TEMPLATE_FPS).round();
    let k = if k.is_finite() && k >= 1.0 {
        k as u64
    } else {
        1
    };
    (n as u64).div_ceil(k)
}

/// Decimation to 30 Hz keeps up to 1.5 frames per 1/30 s (rates just
/// below 45 Hz keep every frame).
const MAX_FRAMES_PER_TEMPLATE_FRAME: f64 = 1.5;

impl Engine {
    /// Most columns of a template, and half the most columns of its
    /// weight-expanded form that matching runs on: what an example of
    /// `limits.max_example_s` seconds can give at the template rate
    /// (30 Hz, up to 1.5 × for rates just below 45 Hz that decimation keeps
    /// whole). Learnt templates stay within it; a template given as JSON
    /// beyond it is refused (422, `limits.max_example_s`).
    pub fn max_template_columns(&self) -> u64 {
        let c = self.config.limits.max_example_s * TEMPLATE_FPS * MAX_FRAMES_PER_TEMPLATE_FRAME;
        // `as` saturates
        c.ceil() as u64
    }

    /// `Err(LimitExceeded)` when `t` is larger than
    /// [`Engine::max_template_columns`] allows (checked before expanding).
    fn check_template_size(&self, t: &MotionTemplate, what: &str) -> Result<(), Error> {
        let max = self.max_template_columns();
        let s = self.config.limits.max_example_s;
        let too_big = |message: String| Error::LimitExceeded {
            limit: "limits.max_example_s",
            message,
        };
        if t.len() as u64 > max {
            return Err(too_big(format!(
                "{what} has {} columns, more than the {max} an example of {s} s can give",
                t.len()
            )));
        }
        let e = t.expanded_len();
        if e > 2 * max {
            return Err(too_big(format!(
                "{what} expands by its weights to {e} columns, more than the {} an example of {s} s can give",
                2 * max
            )));
        }
        Ok(())
    }

    /// Checks an example range against the catalogue (no feature read):
    /// inside the motion and at most `limits.max_example_s` long. Returns
    /// its frames at 30 Hz.
    fn check_example(&self, i: usize, r: &ExampleRef) -> Result<u64, Error> {
        let rec = self.motion(&r.motion_id)?;
        let n = rec.n_frames;
        let from = r.from_frame.unwrap_or(0);
        let to = r.to_frame.unwrap_or(n.saturating_sub(1));
        if n == 0 || from > to || to >= n {
            return Err(invalid(format!(
                "frames {from}..={to} are outside motion {}'s {n} frames",
                r.motion_id
            )));
        }
        let len = to - from + 1;
        let secs = len as f64 / rec.fps;
        let max = self.config.limits.max_example_s;
        if secs.is_nan() || secs > max {
            return Err(Error::LimitExceeded {
                limit: "limits.max_example_s",
                message: format!(
                    "example {i} (motion {}, frames {from}..={to}) is {secs:.1} s long, more than the {max} s an example may be",
                    r.motion_id
                ),
            });
        }
        Ok(frames_30(len, rec.fps))
    }

    /// A stored motion's 30 Hz rows, native frames `from..=to`.
    fn rows_30(&self, r: &ExampleRef) -> Result<(FeatureMatrix, f64), Error> {
        let fm = self.features(&r.motion_id, None)?;
        let n = fm.n_frames();
        let from = r.from_frame.unwrap_or(0);
        let to = r.to_frame.unwrap_or(n.saturating_sub(1));
        if n == 0 || from > to || to >= n {
            return Err(invalid(format!(
                "frames {from}..={to} are outside motion {}'s {n} frames",
                r.motion_id
            )));
        }
        let clip = fm.frames(from, to);
        Ok((clip.decimate_to(30.0), fm.fps()))
    }

    fn put_template(&self, rec: &TemplateRecord) -> Result<(), Error> {
        let json = serde_json::to_value(rec).expect("templates serialise");
        self.store.put_template(&rec.id, &json)?;
        Ok(())
    }

    /// Learns and stores a class MT from stored motion ranges (CPU work,
    /// checking `cancel`). The examples' number and lengths and the DTW
    /// cells of learning are checked against `[limits]` first.
    pub fn learn_template(
        &self,
        name: &str,
        examples: Vec<ExampleRef>,
        delta: Option<f64>,
        mirrored: bool,
        cancel: &Cancel,
    ) -> Result<TemplateRecord, Error> {
        if name.trim().is_empty() {
            return Err(invalid("a template needs a class `name`"));
        }
        if examples.is_empty() {
            return Err(invalid("a template needs at least one example"));
        }
        let max = self.config.limits.max_examples_per_template;
        if examples.len() > max {
            return Err(Error::LimitExceeded {
                limit: "limits.max_examples_per_template",
                message: format!(
                    "{} examples, more than the {max} a template may be learnt from",
                    examples.len()
                ),
            });
        }
        let delta = delta.unwrap_or(DEFAULT_DELTA);
        if !(0.0..0.5).contains(&delta) {
            return Err(invalid(format!("delta {delta} must be in [0, 0.5)")));
        }
        let lens: Vec<u64> = examples
            .iter()
            .enumerate()
            .map(|(i, e)| self.check_example(i, e))
            .collect::<Result<_, _>>()?;
        let opts = LearnOptions {
            add_mirrored: mirrored,
            ..LearnOptions::default()
        };
        self.check_dp_cells(
            learning_cells(&lens, mirrored, opts.max_iterations),
            &format!("learning from {} examples", examples.len()),
        )?;
        let mut clips = Vec::with_capacity(examples.len());
        for e in &examples {
            cancel.check()?;
            clips.push(self.rows_30(e)?.0);
        }
        let (t, _) =
            learn_template_with_cancel(name, &clips, &opts, cancel).map_err(template_err)?;
        // The id derives from the class, the examples and the time: learning
        // the same thing twice in one second gives the same template.
        let created_at = now_s();
        let key = format!(
            "{name}:{created_at}:{}",
            serde_json::to_string(&examples).expect("examples serialise")
        );
        let id = format!("c{}", &sha256_hex(key.as_bytes())[..16]);
        let rec = TemplateRecord {
            id,
            name: name.to_string(),
            delta,
            template: t.to_json(),
            examples,
            created_at,
        };
        self.put_template(&rec)?;
        Ok(rec)
    }

    /// One template.
    pub fn template(&self, id: &str) -> Result<TemplateRecord, Error> {
        let b = self.store.template(id)?.ok_or_else(|| Error::NotFound {
            what: "template",
            id: id.to_string(),
        })?;
        serde_json::from_slice(&b)
            .map_err(|e| Error::Store(StoreError::Corrupt(format!("template {id}: {e}"))))
    }

    /// Every template, by id.
    pub fn templates(&self) -> Result<Vec<TemplateRecord>, Error> {
        self.store
            .templates()?
            .into_iter()
            .map(|v| {
                serde_json::from_slice(&v)
                    .map_err(|e| Error::Store(StoreError::Corrupt(format!("template: {e}"))))
            })
            .collect()
    }

    /// Replaces a template's name, δ or matrix (validated).
    pub fn update_template(
        &self,
        id: &str,
        name: Option<String>,
        delta: Option<f64>,
        template: Option<TemplateJson>,
    ) -> Result<TemplateRecord, Error> {
        let mut rec = self.template(id)?;
        if let Some(t) = template {
            // The body limit bounds the JSON; the columns (and what they
            // expand to) are bounded here, before anything is matched.
            let t = MotionTemplate::try_from(t).map_err(template_err)?;
            self.check_template_size(&t, "the template")?;
            rec.template = t.to_json();
        }
        if let Some(d) = delta {
            if !(0.0..0.5).contains(&d) {
                return Err(invalid(format!("delta {d} must be in [0, 0.5)")));
            }
            rec.delta = d;
        }
        if let Some(n) = name {
            if n.trim().is_empty() {
                return Err(invalid("a template needs a class `name`"));
            }
            rec.name = n;
        }
        rec.template.name = rec.name.clone();
        self.put_template(&rec)?;
        Ok(rec)
    }

    /// Deletes a template.
    pub fn delete_template(&self, id: &str) -> Result<(), Error> {
        if !self.store.delete_template(id)? {
            return Err(Error::NotFound {
                what: "template",
                id: id.to_string(),
            });
        }
        Ok(())
    }

    /// The chosen (or all) templates, parsed and checked against
    /// [`Engine::max_template_columns`] (nothing expanded yet).
    fn checked_templates(
        &self,
        ids: Option<&[String]>,
    ) -> Result<Vec<(TemplateRecord, MotionTemplate)>, Error> {
        let recs = match ids {
            Some(ids) => ids
                .iter()
                .map(|i| self.template(i))
                .collect::<Result<Vec<_>, _>>()?,
            None => self.templates()?,
        };
        if recs.is_empty() {
            return Err(invalid(
                "no templates to match (learn one with POST /v1/templates)",
            ));
        }
        recs.into_iter()
            .map(|r| {
                let t = MotionTemplate::try_from(r.template.clone()).map_err(template_err)?;
                self.check_template_size(&t, &format!("template {}", r.id))?;
                Ok((r, t))
            })
            .collect()
    }

    /// The matchers of checked templates (expanded by their weights).
    fn matchers(ts: Vec<(TemplateRecord, MotionTemplate)>) -> Vec<(TemplateRecord, Matcher)> {
        ts.into_iter()
            .map(|(r, t)| {
                let m = Matcher::new(&t.quantize(r.delta));
                (r, m)
            })
            .collect()
    }

    /// Σ over `ts` of expanded columns × `frames`: the DP cells of matching
    /// them all against `frames` frames.
    fn cells_of(ts: &[(TemplateRecord, MotionTemplate)], frames: u64) -> u64 {
        ts.iter()
            .map(|(_, t)| t.expanded_len())
            .fold(0u64, u64::saturating_add)
            .saturating_mul(frames)
    }

    fn hit(
        rec: &TemplateRecord,
        motion_id: &str,
        start: usize,
        end: usize,
        cost: f64,
    ) -> TemplateHit {
        TemplateHit {
            label: rec.name.clone(),
            template_id: rec.id.clone(),
            motion_id: motion_id.to_string(),
            start_frame: start,
            end_frame: end,
            start_s: start as f64 / 30.0,
            end_s: (end + 1) as f64 / 30.0,
            cost,
        }
    }

    /// Δ curves and hits of a stored motion against chosen (or all) templates;
    /// curves keep every `curve_step`-th frame. Refused beyond
    /// `limits.max_dp_cells` before any DP; checks `cancel`.
    pub fn annotate(
        &self,
        motion_id: &str,
        ids: Option<&[String]>,
        tau: f64,
        curve_step: usize,
        cancel: &Cancel,
    ) -> Result<AnnotationResult, Error> {
        let ts = self.checked_templates(ids)?;
        let (rows, _) = self.rows_30(&ExampleRef {
            motion_id: motion_id.to_string(),
            from_frame: None,
            to_frame: None,
        })?;
        self.check_dp_cells(
            Engine::cells_of(&ts, rows.n_frames() as u64),
            &format!(
                "annotating {} frames with {} templates",
                rows.n_frames(),
                ts.len()
            ),
        )?;
        cancel.check()?;
        let ms = Engine::matchers(ts);
        let matchers: Vec<Matcher> = ms.iter().map(|m| m.1.clone()).collect();
        let a = annotate_with_cancel(
            &matchers,
            rows.rows(),
            30.0,
            &HitParams::with_tau(tau),
            cancel,
        )?;
        let by_name = |label: &str| {
            ms.iter()
                .find(|(r, _)| r.name == label)
                .map(|(r, _)| r)
                .expect("a matcher's label")
        };
        let step = curve_step.max(1);
        let curves = a
            .curves
            .iter()
            .map(|(name, c)| {
                (
                    name.clone(),
                    c.values
                        .iter()
                        .step_by(step)
                        .map(|v| v.is_finite().then_some(*v))
                        .collect(),
                )
            })
            .collect();
        let conv = |hs: &[crate::templates::annotate::LabelledHit]| {
            hs.iter()
                .map(|h| {
                    Engine::hit(
                        by_name(&h.label),
                        motion_id,
                        h.start_frame,
                        h.end_frame,
                        h.cost,
                    )
                })
                .collect()
        };
        Ok(AnnotationResult {
            fps: 30.0 / step as f64,
            curves,
            hits: conv(&a.hits),
            segments: conv(&a.segments),
        })
    }

    /// Ranks the templates for a stored motion range (lowest min Δ first).
    /// Refused beyond `limits.max_dp_cells` before any DP; checks `cancel`.
    pub fn classify(
        &self,
        example: &ExampleRef,
        ids: Option<&[String]>,
        cancel: &Cancel,
    ) -> Result<Vec<ClassRank>, Error> {
        let ts = self.checked_templates(ids)?;
        let (rows, _) = self.rows_30(example)?;
        self.check_dp_cells(
            Engine::cells_of(&ts, rows.n_frames() as u64),
            &format!(
                "classifying {} frames with {} templates",
                rows.n_frames(),
                ts.len()
            ),
        )?;
        cancel.check()?;
        let ms = Engine::matchers(ts);
        let matchers: Vec<Matcher> = ms.iter().map(|m| m.1.clone()).collect();
        let ranking = classify_with_cancel(&matchers, rows.rows(), cancel)?;
        Ok(ranking
            .into_iter()
            .map(|c| {
                let rec = ms
                    .iter()
                    .find(|(r, _)| r.name == c.label)
                    .map(|(r, _)| r)
                    .expect("a matcher's label");
                ClassRank {
                    label: c.label,
                    template_id: rec.id.clone(),
                    cost: c.cost.is_finite().then_some(c.cost),
                }
            })
            .collect())
    }

    /// Every hit of template `id` in every stored motion (the full
    /// subsequence DTW), lowest cost first, at most `limit`; also the DP
    /// cells computed (twice: computed = total here, as in
    /// [`Engine::retrieve_keyframes`]). Refused beyond `limits.max_dp_cells`
    /// (counted from the catalogue) before any DP; checks `cancel` before
    /// each motion and between blocks of cells.
    pub fn retrieve(
        &self,
        id: &str,
        tau: f64,
        limit: usize,
        cancel: &Cancel,
    ) -> Result<(Vec<TemplateHit>, u64, u64), Error> {
        let ts = self.checked_templates(Some(&[id.to_string()]))?;
        let motions = self.store.motions()?;
        let frames = motions
            .iter()
            .map(|m| frames_30(m.n_frames, m.fps))
            .fold(0u64, u64::saturating_add);
        self.check_dp_cells(
            Engine::cells_of(&ts, frames),
            &format!(
                "retrieval over {} motions ({frames} frames at 30 Hz)",
                motions.len()
            ),
        )?;
        cancel.check()?;
        let ms = Engine::matchers(ts);
        let (rec, matcher) = &ms[0];
        let mut hits: Vec<TemplateHit> = Vec::new();
        let params = HitParams::with_tau(tau);
        use rayon::prelude::*;
        let per: Vec<(Vec<TemplateHit>, u64)> = motions
            .par_iter()
            .map_init(
                || (Scratch::default(), DistanceCurve::default()),
                |(scratch, curve), m| {
                    cancel.check()?;
                    let (rows, _) = self.rows_30(&ExampleRef {
                        motion_id: m.id.clone(),
                        from_frame: None,
                        to_frame: None,
                    })?;
                    let cells = (rows.n_frames() * matcher.len()) as u64;
                    matcher.curve_with_cancel(rows.rows(), scratch, curve, cancel)?;
                    let found: Vec<TemplateHit> = extract_hits(curve, &params)
                        .into_iter()
                        .map(|h| Engine::hit(rec, &m.id, h.start_frame, h.end_frame, h.cost))
                        .collect();
                    Ok((found, cells))
                },
            )
            .collect::<Result<_, Error>>()?;
        let mut cells = 0u64;
        for (h, c) in per {
            hits.extend(h);
            cells += c;
        }
        hits.sort_by(|a, b| {
            a.cost
                .total_cmp(&b.cost)
                .then_with(|| a.motion_id.cmp(&b.motion_id))
                .then(a.start_frame.cmp(&b.start_frame))
        });
        hits.truncate(limit);
        Ok((hits, cells, cells))
    }

    /// [`Engine::retrieve`] with keyframe pre-selection through the index
    /// (algorithms.md §7.6, [`crate::templates::keyframes`]): the DP runs
    /// only around ordered chains of keyframe matches, on rows rebuilt from
    /// the index (no store reads). Faster on large stores; may miss
    /// performances that lack a keyframe. Also returns the DP cells computed
    /// and those of the full retrieval.
    ///
    /// The DP cells of the candidate windows are known once the index has
    /// given them: beyond `limits.max_dp_cells` the request is refused
    /// before any DP. Checks `cancel`.
    pub fn retrieve_keyframes(
        &self,
        id: &str,
        tau: f64,
        limit: usize,
        cancel: &Cancel,
    ) -> Result<(Vec<TemplateHit>, u64, u64), Error> {
        use crate::templates::keyframes::{
            keyframe_windows, retrieve_in_windows, window_cells, KeyframeParams,
        };
        let mut ts = self.checked_templates(Some(&[id.to_string()]))?;
        let (rec, t) = ts.remove(0);
        let searcher = self.searcher();
        let params = HitParams {
            max_hits: limit,
            ..HitParams::with_tau(tau)
        };
        let kp = KeyframeParams {
            delta: rec.delta,
            ..KeyframeParams::default()
        };
        cancel.check()?;
        let windows = keyframe_windows(&t, &searcher, &kp);
        self.check_dp_cells(
            window_cells(&windows, t.expanded_len() as usize),
            &format!("keyframe retrieval in {} candidate windows", windows.len()),
        )?;
        let matcher = Matcher::new(&t.quantize(rec.delta));
        let (found, stats) = retrieve_in_windows(&matcher, &searcher, &windows, &params, cancel)?;
        let docs = searcher.documents();
        let hits = found
            .iter()
            .filter_map(|h| {
                let d = docs.get(&h.doc)?;
                Some(Engine::hit(
                    &rec,
                    &d.name,
                    h.hit.start_frame,
                    h.hit.end_frame,
                    h.hit.cost,
                ))
            })
            .collect();
        Ok((hits, stats.cells_computed, stats.cells_total))
    }
}

/// The DP cells of learning from examples of `lens` frames (30 Hz), with
/// their mirrored copies when `mirrored`: every ordered pair of different
/// inputs is aligned once per iteration, for at most `iterations`. Each
/// input keeps about its length through the iterations (they are warped
/// onto one another's time axes), so this is the estimate checked against
/// `limits.max_dp_cells`.
fn learning_cells(lens: &[u64], mirrored: bool, iterations: usize) -> u64 {
    let copies: u128 = if mirrored { 2 } else { 1 };
    let (mut sum, mut squares) = (0u128, 0u128);
    for &l in lens {
        let l = u128::from(l);
        sum = sum.saturating_add(l.saturating_mul(copies));
        squares = squares.saturating_add(l.saturating_mul(l).saturating_mul(copies));
    }
    // Σᵢ lᵢ² ≤ (Σᵢ lᵢ)²: when the square saturates, so does the count
    let per_iteration = sum
        .checked_mul(sum)
        .map_or(u128::MAX, |s2| s2.saturating_sub(squares));
    u64::try_from(per_iteration.saturating_mul(iterations as u128)).unwrap_or(u64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_30_counts_the_decimated_frames() {
        let set = crate::features::FeatureSet::standard();
        for (fps, n) in [
            (120.0, 12),
            (120.0, 13),
            (100.0, 1000),
            (44.0, 7),
            (25.0, 9),
            (30.0, 1),
        ] {
            let fm =
                FeatureMatrix::from_rows(fps, vec![0; n], set.mask(), set.mirror_permutation());
            assert_eq!(
                frames_30(n, fps),
                fm.decimate_to(30.0).n_frames() as u64,
                "{fps} Hz × {n}"
            );
        }
    }

    #[test]
    fn learning_cells_count_every_ordered_pair_per_iteration() {
        assert_eq!(learning_cells(&[10], false, 10), 0);
        assert_eq!(learning_cells(&[10, 20], false, 1), 2 * 10 * 20);
        assert_eq!(
            learning_cells(&[10, 20], true, 10),
            10 * ((60 * 60) - 2 * (100 + 400))
        );
        // two 20-minute examples at 30 Hz: far beyond the default limit
        assert!(learning_cells(&[36_000, 36_000], false, 10) > 20_000_000_000);
        assert_eq!(learning_cells(&[u64::MAX, u64::MAX], true, 10), u64::MAX);
    }
}
