//! Class motion templates in the store: learning from stored motion ranges,
//! editing, and matching (annotation, classification, retrieval) against
//! stored motions (paper §5.3–5.4, algorithms.md §7).

use serde::{Deserialize, Serialize};

use super::{Engine, Error};
use crate::features::FeatureMatrix;
use crate::store::{now_s, sha256_hex, StoreError};
use crate::templates::annotate::{annotate, classify};
use crate::templates::{
    learn_template, HitParams, LearnOptions, Matcher, MotionTemplate, TemplateJson, DEFAULT_DELTA,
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

fn template_err(e: crate::templates::TemplateError) -> Error {
    invalid(e.to_string())
}

impl Engine {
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
        self.store
            .trees()
            .templates
            .insert(
                rec.id.as_bytes(),
                serde_json::to_vec(rec).expect("templates serialise"),
            )
            .map_err(StoreError::from)?;
        self.store.flush()?;
        Ok(())
    }

    /// Learns and stores a class MT from stored motion ranges (CPU work).
    pub fn learn_template(
        &self,
        name: &str,
        examples: Vec<ExampleRef>,
        delta: Option<f64>,
        mirrored: bool,
    ) -> Result<TemplateRecord, Error> {
        if name.trim().is_empty() {
            return Err(invalid("a template needs a class `name`"));
        }
        if examples.is_empty() {
            return Err(invalid("a template needs at least one example"));
        }
        let delta = delta.unwrap_or(DEFAULT_DELTA);
        if !(0.0..0.5).contains(&delta) {
            return Err(invalid(format!("delta {delta} must be in [0, 0.5)")));
        }
        let clips: Vec<FeatureMatrix> = examples
            .iter()
            .map(|e| self.rows_30(e).map(|c| c.0))
            .collect::<Result<_, _>>()?;
        let opts = LearnOptions {
            add_mirrored: mirrored,
            ..LearnOptions::default()
        };
        let (t, _) = learn_template(name, &clips, &opts).map_err(template_err)?;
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
        let b = self
            .store
            .trees()
            .templates
            .get(id)
            .map_err(StoreError::from)?
            .ok_or_else(|| Error::NotFound {
                what: "template",
                id: id.to_string(),
            })?;
        serde_json::from_slice(&b)
            .map_err(|e| Error::Store(StoreError::Corrupt(format!("template {id}: {e}"))))
    }

    /// Every template, by id.
    pub fn templates(&self) -> Result<Vec<TemplateRecord>, Error> {
        self.store
            .trees()
            .templates
            .iter()
            .values()
            .map(|v| {
                let v = v.map_err(StoreError::from)?;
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
            let t = MotionTemplate::try_from(t).map_err(template_err)?;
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
        if self
            .store
            .trees()
            .templates
            .remove(id)
            .map_err(StoreError::from)?
            .is_none()
        {
            return Err(Error::NotFound {
                what: "template",
                id: id.to_string(),
            });
        }
        self.store.flush()?;
        Ok(())
    }

    fn matchers(&self, ids: Option<&[String]>) -> Result<Vec<(TemplateRecord, Matcher)>, Error> {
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
                let m = Matcher::new(&t.quantize(r.delta));
                Ok((r, m))
            })
            .collect()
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
    /// curves keep every `curve_step`-th frame.
    pub fn annotate(
        &self,
        motion_id: &str,
        ids: Option<&[String]>,
        tau: f64,
        curve_step: usize,
    ) -> Result<AnnotationResult, Error> {
        let ms = self.matchers(ids)?;
        let (rows, _) = self.rows_30(&ExampleRef {
            motion_id: motion_id.to_string(),
            from_frame: None,
            to_frame: None,
        })?;
        let matchers: Vec<Matcher> = ms.iter().map(|m| m.1.clone()).collect();
        let a = annotate(&matchers, rows.rows(), 30.0, &HitParams::with_tau(tau));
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
    pub fn classify(
        &self,
        example: &ExampleRef,
        ids: Option<&[String]>,
    ) -> Result<Vec<ClassRank>, Error> {
        let ms = self.matchers(ids)?;
        let (rows, _) = self.rows_30(example)?;
        let matchers: Vec<Matcher> = ms.iter().map(|m| m.1.clone()).collect();
        let ranking = classify(&matchers, rows.rows());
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

    /// Every hit of one template across all stored motions, by cost.
    /// Every hit of template `id` in every stored motion (the full
    /// subsequence DTW), lowest cost first, at most `limit`; also the DP
    /// cells computed (twice: computed = total here, as in
    /// [`Engine::retrieve_keyframes`]).
    pub fn retrieve(
        &self,
        id: &str,
        tau: f64,
        limit: usize,
    ) -> Result<(Vec<TemplateHit>, u64, u64), Error> {
        let ms = self.matchers(Some(&[id.to_string()]))?;
        let (rec, matcher) = &ms[0];
        let motions = self.store.motions()?;
        let mut hits: Vec<TemplateHit> = Vec::new();
        let params = HitParams::with_tau(tau);
        use rayon::prelude::*;
        let per: Vec<Result<(Vec<TemplateHit>, u64), Error>> = motions
            .par_iter()
            .map(|m| {
                let (rows, _) = self.rows_30(&ExampleRef {
                    motion_id: m.id.clone(),
                    from_frame: None,
                    to_frame: None,
                })?;
                let cells = (rows.n_frames() * matcher.len()) as u64;
                let found: Vec<TemplateHit> = matcher
                    .hits(rows.rows(), &params)
                    .into_iter()
                    .map(|h| Engine::hit(rec, &m.id, h.start_frame, h.end_frame, h.cost))
                    .collect();
                Ok((found, cells))
            })
            .collect();
        let mut cells = 0u64;
        for p in per {
            let (h, c) = p?;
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
    pub fn retrieve_keyframes(
        &self,
        id: &str,
        tau: f64,
        limit: usize,
    ) -> Result<(Vec<TemplateHit>, u64, u64), Error> {
        use crate::templates::keyframes::{retrieve_keyframes, KeyframeParams};
        let rec = self.template(id)?;
        let t = MotionTemplate::try_from(rec.template.clone()).map_err(template_err)?;
        let matcher = Matcher::new(&t.quantize(rec.delta));
        let searcher = self.searcher();
        let params = HitParams {
            max_hits: limit,
            ..HitParams::with_tau(tau)
        };
        let kp = KeyframeParams {
            delta: rec.delta,
            ..KeyframeParams::default()
        };
        let (found, stats) = retrieve_keyframes(&t, &matcher, &searcher, &params, &kp);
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
