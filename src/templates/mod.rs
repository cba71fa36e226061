//! Motion templates (MTs): learning, quantisation, subsequence-DTW matching,
//! annotation, classification and retrieval (seed chapter §5.3–5.4;
//! algorithms.md §7; issue 5).
//!
//! # Brief overview
//!
//! * [`MotionTemplate`] (module [`template`]): the real-valued f × K class
//!   template with column weights, its editing operations and JSON form.
//!   [`MotionTemplate::quantize`] gives a [`QuantizedTemplate`] (δ = 0.1:
//!   0, 1 or gray), stored as bit masks per column.
//! * [`learn_template`] (module [`learn`]): reference-based iterative warping
//!   from γ ≥ 2 training clips (§7.2), bit-identical to the authors' toolbox.
//! * [`Matcher`] (module [`matching`]): the subsequence DTW of §7.4 with the
//!   local cost c^Q of eq. (1.9), computed with popcounts, O(K) memory per
//!   document; [`DistanceCurve`] is Δ_C; [`extract_hits`] the §7.5 hits.
//! * Module [`annotate`](mod@annotate): [`annotate`](fn@annotate::annotate) (one motion, many
//!   MTs), [`classify`](fn@annotate::classify) (the best class and the ranking)
//!   and [`retrieve`](fn@annotate::retrieve) (one MT, many motions), over
//!   every frame or with keyframe pre-selection through the inverted-list
//!   index ([`keyframes`], §7.6).
//! * Module [`calibrate`](mod@calibrate): per-class hit thresholds τ_c by
//!   leave-one-performer-out cross-validation (issue 18).
//! * Module [`eval`]: leave-one-actor-out classification and retrieval
//!   figures, with fixed τ and with τ_c, and a 1-nearest-neighbour DTW
//!   baseline.
//!
//! ```
//! use relmo::templates::{MotionTemplate, Quantized};
//! let t = MotionTemplate::new("demo", vec![1, 2], 30.0,
//!     vec![vec![0.05, 0.5], vec![0.95, 0.2]], vec![1.0, 1.0]).unwrap();
//! let q = t.quantize(0.1);
//! assert_eq!(q.get(1, 0), Some(Quantized::Zero));
//! assert_eq!(q.get(2, 0), Some(Quantized::Gray));
//! assert_eq!(q.get(1, 1), Some(Quantized::One));
//! ```
//!
//! # Measured figures
//!
//! Accuracy, precision and recall on the shared HDM05 clips, and the DP's
//! throughput, are in README.md ("Measured"), each with the command that
//! gives it (`relmo eval …`, `relmo-bench templates`): figures go stale in
//! API docs.
//!
//! **Architecture invariant**: the module does no IO; templates are
//! read and written as JSON text by the caller.

pub mod annotate;
pub mod calibrate;
pub mod eval;
pub mod keyframes;
pub mod learn;
pub mod matching;
pub mod template;

pub use annotate::{
    annotate, annotate_classes, annotate_with_cancel, classify, classify_with_cancel,
    open_set_label, retrieve, retrieve_with_cancel, Annotation, ClassScore, Competition,
    NativeFrames, RetrievalHit,
};
pub use calibrate::{calibrate, Calibration, NotCalibrated, DEFAULT_TAU};
pub use learn::{
    dtw_distance, learn_from_templates, learn_from_templates_with_cancel, learn_template,
    learn_template_with_cancel, LearnOptions, LearnReport,
};
pub use matching::{extract_hits, DistanceCurve, HitParams, MatchHit, Matcher};
pub use template::{
    quantize_value, MotionTemplate, Quantized, QuantizedTemplate, TemplateJson, DEFAULT_DELTA,
    TEMPLATE_FPS,
};

/// A problem with a template or its inputs. Messages are lowercase and name
/// the offending value.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum TemplateError {
    /// The template's JSON text is malformed or has the wrong shape.
    #[error("template json: {0}")]
    Json(String),
    /// The template or the inputs violate a rule (ids, sizes, ranges).
    #[error("template: {0}")]
    Invalid(String),
    /// The work was stopped through its [`Cancel`](crate::cancel::Cancel) token.
    #[error("template: {0}")]
    Cancelled(#[from] crate::cancel::Cancelled),
}
