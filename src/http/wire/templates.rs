//! Motion templates and their matches as answers show them.

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use utoipa::ToSchema;

use crate::engine::templates::{self as et, TemplateRecord};
use crate::templates::{self as mt, TemplateJson};

/// A range of a stored motion: native frames or seconds (not both for one
/// bound), the whole motion by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct ExampleRef {
    /// The motion.
    #[schema(min_length = 1)]
    pub motion_id: String,
    /// First native frame (default 0).
    #[serde(
        default,
        deserialize_with = "crate::http::wire::int::opt",
        skip_serializing_if = "Option::is_none"
    )]
    pub from_frame: Option<usize>,
    /// Last native frame, inclusive (default: the last).
    #[serde(
        default,
        deserialize_with = "crate::http::wire::int::opt",
        skip_serializing_if = "Option::is_none"
    )]
    pub to_frame: Option<usize>,
    /// Or the start in seconds (≥ 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0)]
    pub from_s: Option<f64>,
    /// Or the end in seconds (≥ 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schema(minimum = 0.0)]
    pub to_s: Option<f64>,
}

impl From<ExampleRef> for et::ExampleRef {
    fn from(e: ExampleRef) -> et::ExampleRef {
        et::ExampleRef {
            motion_id: e.motion_id,
            from_frame: e.from_frame,
            to_frame: e.to_frame,
            from_s: e.from_s,
            to_s: e.to_s,
        }
    }
}

impl From<et::ExampleRef> for ExampleRef {
    fn from(e: et::ExampleRef) -> ExampleRef {
        ExampleRef {
            motion_id: e.motion_id,
            from_frame: e.from_frame,
            to_frame: e.to_frame,
            from_s: e.from_s,
            to_s: e.to_s,
        }
    }
}

/// How a template's hit threshold τ_c was calibrated (leave one performer
/// out over its examples and the negatives, issue 18).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// The calibrated hit threshold τ_c on Δ_C.
    #[schema(minimum = 0.0)]
    pub tau: f64,
    /// The rule that chose it (`loao-best-f1-gap-middle`).
    pub rule: String,
    /// The quantisation δ the fold templates were matched with.
    pub delta: f64,
    /// Folds (held-out performers).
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

impl From<mt::Calibration> for Calibration {
    fn from(c: mt::Calibration) -> Calibration {
        Calibration {
            tau: c.tau,
            rule: c.rule,
            delta: c.delta,
            folds: c.folds,
            positives: c.positives,
            negatives: c.negatives,
            true_positives: c.true_positives,
            false_positives: c.false_positives,
            f1: c.f1,
        }
    }
}

impl From<Calibration> for mt::Calibration {
    fn from(c: Calibration) -> mt::Calibration {
        mt::Calibration {
            tau: c.tau,
            rule: c.rule,
            delta: c.delta,
            folds: c.folds,
            positives: c.positives,
            negatives: c.negatives,
            true_positives: c.true_positives,
            false_positives: c.false_positives,
            f1: c.f1,
        }
    }
}

/// The real-valued motion template (§7.2, Fig. 21): one column per 30 Hz
/// frame of the averaged example, one value in [0, 1] per feature (the
/// share of examples with the feature's bit set there), and a weight per
/// column (how many examples were warped onto it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, ToSchema)]
#[serde(deny_unknown_fields)]
pub struct TemplateMatrix {
    /// Class name.
    #[schema(min_length = 1)]
    pub name: String,
    /// Feature ids (Table 1 numbering, 1–39), one per matrix row, no repeats.
    #[schema(min_items = 1, max_items = 39, inline, value_type = Vec<crate::http::queries::FeatureId>)]
    pub features: Vec<u8>,
    /// Frame rate of the columns (30).
    #[schema(minimum = 30.0, maximum = 30.0)]
    pub fps: f64,
    /// One inner array per column, each with one value in [0, 1] per feature.
    #[schema(min_items = 1)]
    pub matrix: Vec<Vec<f64>>,
    /// One weight > 0 per column.
    #[schema(min_items = 1)]
    pub weights: Vec<f64>,
    /// The calibrated hit threshold τ_c and how it was found, or null (the
    /// fixed τ = 0.1 applies). Read only: a request's is not read (an edit
    /// keeps the stored one when the cells are unchanged and drops it when
    /// they change), so a template sent back as it was fetched is accepted.
    #[serde(default, deserialize_with = "not_read")]
    #[schema(read_only)]
    pub calibration: Option<Calibration>,
}

/// Consumes a read-only field's value, whatever it is, and reads nothing.
fn not_read<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Option<Calibration>, D::Error> {
    serde::de::IgnoredAny::deserialize(d)?;
    Ok(None)
}

impl From<TemplateJson> for TemplateMatrix {
    fn from(t: TemplateJson) -> TemplateMatrix {
        TemplateMatrix {
            name: t.name,
            features: t.features,
            fps: t.fps,
            matrix: t.matrix,
            weights: t.weights,
            calibration: t.calibration.map(Calibration::from),
        }
    }
}

impl From<TemplateMatrix> for TemplateJson {
    fn from(t: TemplateMatrix) -> TemplateJson {
        TemplateJson {
            name: t.name,
            features: t.features,
            fps: t.fps,
            matrix: t.matrix,
            weights: t.weights,
            calibration: t.calibration.map(mt::Calibration::from),
        }
    }
}

/// A stored motion template.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Template {
    /// Template id.
    pub id: String,
    /// Class name (the label hits carry).
    pub name: String,
    /// Quantisation threshold δ used for matching (default 0.1).
    pub delta: f64,
    /// The hit threshold annotation, classification and retrieval use by
    /// default: τ_c when calibrated at this δ, else 0.1.
    pub tau: f64,
    /// The real-valued template.
    pub template: TemplateMatrix,
    /// The examples it was learnt from.
    pub examples: Vec<ExampleRef>,
    /// Seconds since the Unix epoch.
    pub created_at: u64,
    /// Why `template.calibration` is null (no negatives, one performer, an
    /// edit of the cells or δ), or null when the template is calibrated.
    pub calibration_reason: Option<String>,
}

impl From<TemplateRecord> for Template {
    fn from(r: TemplateRecord) -> Template {
        Template {
            tau: r.template.tau(r.delta),
            id: r.id,
            name: r.name,
            delta: r.delta,
            template: r.template.into(),
            examples: r.examples.into_iter().map(ExampleRef::from).collect(),
            created_at: r.created_at,
            calibration_reason: r.calibration_reason,
        }
    }
}

/// One hit of a template in a motion.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct TemplateHit {
    /// The class (template name).
    pub label: String,
    /// The template.
    pub template_id: String,
    /// The motion.
    pub motion_id: String,
    /// First frame at the motion's native rate.
    pub start_frame: usize,
    /// Last frame (inclusive) at the motion's native rate.
    pub end_frame: usize,
    /// Start in seconds (`start_frame` / fps).
    pub start_s: f64,
    /// End in seconds (the end of `end_frame`).
    pub end_s: f64,
    /// First frame at 30 Hz (an index into the Δ curves at `curve_step` 1).
    pub start_frame_30: usize,
    /// Last frame (inclusive) at 30 Hz.
    pub end_frame_30: usize,
    /// Δ_C at the end frame (lower is better).
    pub cost: f64,
}

impl From<et::TemplateHit> for TemplateHit {
    fn from(h: et::TemplateHit) -> TemplateHit {
        TemplateHit {
            label: h.label,
            template_id: h.template_id,
            motion_id: h.motion_id,
            start_frame: h.start_frame,
            end_frame: h.end_frame,
            start_s: h.start_s,
            end_s: h.end_s,
            start_frame_30: h.start_frame_30,
            end_frame_30: h.end_frame_30,
            cost: h.cost,
        }
    }
}

/// One class of a classification.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct ClassRank {
    /// The class (template name).
    pub label: String,
    /// The template.
    pub template_id: String,
    /// min over the clip of Δ_C (null when the clip is shorter than any path).
    pub cost: Option<f64>,
    /// The threshold the class had to reach: the request's `tau`, else the
    /// template's τ_c (0.1 when uncalibrated).
    pub tau: f64,
}

/// A classification: the open-set label and the ranking of every class.
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Classification {
    /// The lowest-cost class that reaches its own threshold, or null (none
    /// of these): no class reaches it, or (competitive) another class has
    /// a clearly lower cost.
    pub label: Option<String>,
    /// Its template, or null.
    pub template_id: Option<String>,
    /// Whether competition between classes decided (default true).
    pub competitive: bool,
    /// Every class, best (lowest cost) first.
    pub ranking: Vec<ClassRank>,
}

impl From<et::Classification> for Classification {
    fn from(c: et::Classification) -> Classification {
        Classification {
            label: c.label,
            template_id: c.template_id,
            competitive: c.competitive,
            ranking: c
                .ranking
                .into_iter()
                .map(|r| ClassRank {
                    label: r.label,
                    template_id: r.template_id,
                    cost: r.cost,
                    tau: r.tau,
                })
                .collect(),
        }
    }
}

/// Δ curves and hits of one motion against several templates (§7.4–7.5).
#[derive(Debug, Clone, Serialize, ToSchema)]
pub struct Annotation {
    /// Frame rate of the curves: 30 / `curve_step` (the curves are at
    /// 30 Hz, not the motion's rate; value i is at i / `curve_fps` s).
    pub curve_fps: f64,
    /// Per class: Δ_C per (kept) 30 Hz frame; null where no path ends.
    pub curves: BTreeMap<String, Vec<Option<f64>>>,
    /// The threshold of each class (the request's `tau`, else the
    /// template's τ_c, 0.1 when uncalibrated).
    pub taus: BTreeMap<String, f64>,
    /// Whether hits were kept only where no other class has a clearly
    /// lower cost on an overlapping interval (default true).
    pub competitive: bool,
    /// Hits below their class's τ, by start frame.
    pub hits: Vec<TemplateHit>,
    /// A non-overlapping labelling (lowest cost first).
    pub segments: Vec<TemplateHit>,
}

impl From<et::AnnotationResult> for Annotation {
    fn from(a: et::AnnotationResult) -> Annotation {
        Annotation {
            curve_fps: a.fps,
            curves: a.curves,
            taus: a.taus,
            competitive: a.competitive,
            hits: a.hits.into_iter().map(TemplateHit::from).collect(),
            segments: a.segments.into_iter().map(TemplateHit::from).collect(),
        }
    }
}
