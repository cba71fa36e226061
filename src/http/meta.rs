//! The feature set, health, readiness and metrics.

use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use serde::Serialize;
use utoipa::ToSchema;

use super::error::{ApiError, ApiResult, CommonErrors, ErrorCode};
use super::extract::Json;
use super::AppState;
use crate::features::{FeatureSet, JointSet, Part, Quantity, Test};
use crate::mocap::StandardJoint;

/// One feature of the set.
#[derive(Debug, Serialize, ToSchema)]
pub struct FeatureView {
    /// Feature number (Table 1).
    pub id: u8,
    /// Short name.
    pub name: String,
    /// What it tests.
    pub description: String,
    /// `upper`, `lower` or `mix`.
    pub sub_index: String,
    /// The left/right mirror partner's id (its own when symmetric).
    pub mirror: u8,
    /// The generic kind as the feature-set file names it.
    pub kind: String,
    /// The real-valued quantity that is tested.
    pub quantity: QuantityView,
    /// The test that switches it on (in `unit`s).
    pub on: TestView,
    /// The test that keeps it on (in `unit`s).
    pub stay: TestView,
    /// Unit of both tests' thresholds: `hl`, `hlL`, `sw`, `hw`, `cl`, `bl`,
    /// `fl` (body lengths), `abs` (the motion's own length unit), each also
    /// with `/s`, or `deg`.
    pub unit: String,
}

/// A quantity of [`FeatureView`]: its kind, its joints by role, and its
/// parameters (absent where the kind has none).
#[derive(Debug, Serialize, ToSchema)]
pub struct QuantityView {
    /// The kind.
    pub kind: QuantityKind,
    /// The joints by role (standard joint names), e.g. `plane` (three
    /// joints; the normal follows their order), `point`, `origin`,
    /// `normal` (from, to), `s1`/`s2` and `segment` (head, tail), `joints`,
    /// `a`/`b` (a joint or a segment), `joint`, `exclude`.
    pub joints: std::collections::BTreeMap<String, Vec<String>>,
    /// Smoothing window of a velocity in milliseconds.
    pub window_ms: Option<f64>,
    /// The fixed unit vector of `angle_to_vector`.
    pub vector: Option<[f64; 3]>,
    /// Whether `normal_plane` takes the distance's absolute value.
    pub abs: Option<bool>,
}

/// The kinds of quantity (algorithms.md §2).
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum QuantityKind {
    /// Signed distance of `point` from the plane through `plane`.
    Plane,
    /// Distance of `point` from the plane through `origin` with normal `normal`.
    NormalPlane,
    /// Angle in degrees between segments `s1` and `s2`.
    Angle,
    /// Angle in degrees between `segment` and `vector`.
    AngleToVector,
    /// Velocity of `point` relative to `origin` along the normal of `plane`.
    Move,
    /// Velocity of `point` relative to `origin` along `normal`.
    NormalMove,
    /// The smallest speed of `joints`.
    Fast,
    /// Distance between the parts `a` and `b`.
    Touch,
    /// Height of `joint` above the lowest joint not in `exclude`.
    HeightAboveLowest,
    /// Vertical extent of the joints not in `exclude`.
    YExtent,
    /// Largest ground-plane distance between `joints`.
    XzDiameter,
}

/// A threshold test: `value op threshold`, or `low ≤ value ≤ high` for
/// `within`.
#[derive(Debug, Serialize, ToSchema)]
pub struct TestView {
    /// The comparison.
    pub op: TestOp,
    /// The threshold (`gt`, `ge`, `lt`, `le`); null for `within`.
    pub threshold: Option<f64>,
    /// The lower bound of `within`; null otherwise.
    pub low: Option<f64>,
    /// The upper bound of `within`; null otherwise.
    pub high: Option<f64>,
}

/// The comparisons of a [`TestView`].
#[derive(Debug, Clone, Copy, Serialize, ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum TestOp {
    /// value > threshold
    Gt,
    /// value ≥ threshold
    Ge,
    /// value < threshold
    Lt,
    /// value ≤ threshold
    Le,
    /// low ≤ value ≤ high
    Within,
}

impl From<Test> for TestView {
    fn from(t: Test) -> TestView {
        let one = |op, v| TestView {
            op,
            threshold: Some(v),
            low: None,
            high: None,
        };
        match t {
            Test::Gt(v) => one(TestOp::Gt, v),
            Test::Ge(v) => one(TestOp::Ge, v),
            Test::Lt(v) => one(TestOp::Lt, v),
            Test::Le(v) => one(TestOp::Le, v),
            Test::Within(lo, hi) => TestView {
                op: TestOp::Within,
                threshold: None,
                low: Some(lo),
                high: Some(hi),
            },
        }
    }
}

impl From<&Quantity> for QuantityView {
    fn from(q: &Quantity) -> QuantityView {
        use Quantity as Q;
        let names = |js: &[StandardJoint]| js.iter().map(|j| j.name().to_string()).collect();
        let part = |p: &Part| match *p {
            Part::Joint(j) => names(&[j]),
            Part::Segment(a, b) => names(&[a, b]),
        };
        let set = |s: JointSet| {
            names(
                &StandardJoint::ALL
                    .into_iter()
                    .filter(|&j| s.contains(j))
                    .collect::<Vec<_>>(),
            )
        };
        let mut v = QuantityView {
            kind: QuantityKind::Plane,
            joints: Default::default(),
            window_ms: None,
            vector: None,
            abs: None,
        };
        let mut role = |r: &str, js: Vec<String>| {
            v.joints.insert(r.to_string(), js);
        };
        let (kind, window_ms, vector, abs) = match q {
            Q::Plane {
                plane,
                point,
                origin,
            } => {
                role("plane", names(plane));
                role("point", names(&[*point]));
                role("origin", names(&[*origin]));
                (QuantityKind::Plane, None, None, None)
            }
            Q::NormalPlane {
                normal,
                point,
                origin,
                abs,
            } => {
                role("normal", names(normal));
                role("point", names(&[*point]));
                role("origin", names(&[*origin]));
                (QuantityKind::NormalPlane, None, None, Some(*abs))
            }
            Q::Angle { s1, s2 } => {
                role("s1", names(s1));
                role("s2", names(s2));
                (QuantityKind::Angle, None, None, None)
            }
            Q::AngleToVector { segment, vector } => {
                role("segment", names(segment));
                (QuantityKind::AngleToVector, None, Some(*vector), None)
            }
            Q::Move {
                plane,
                point,
                origin,
                window_ms,
            } => {
                role("plane", names(plane));
                role("point", names(&[*point]));
                role("origin", names(&[*origin]));
                (QuantityKind::Move, Some(*window_ms), None, None)
            }
            Q::NormalMove {
                normal,
                point,
                origin,
                window_ms,
            } => {
                role("normal", names(normal));
                role("point", names(&[*point]));
                role("origin", names(&[*origin]));
                (QuantityKind::NormalMove, Some(*window_ms), None, None)
            }
            Q::Fast { joints, window_ms } => {
                role("joints", names(joints));
                (QuantityKind::Fast, Some(*window_ms), None, None)
            }
            Q::Touch { a, b } => {
                role("a", part(a));
                role("b", part(b));
                (QuantityKind::Touch, None, None, None)
            }
            Q::HeightAboveLowest { joint, exclude } => {
                role("joint", names(&[*joint]));
                role("exclude", set(*exclude));
                (QuantityKind::HeightAboveLowest, None, None, None)
            }
            Q::YExtent { exclude } => {
                role("exclude", set(*exclude));
                (QuantityKind::YExtent, None, None, None)
            }
            Q::XzDiameter { joints } => {
                role("joints", names(joints));
                (QuantityKind::XzDiameter, None, None, None)
            }
        };
        v.kind = kind;
        v.window_ms = window_ms;
        v.vector = vector;
        v.abs = abs;
        v
    }
}

/// The feature set.
#[derive(Debug, Serialize, ToSchema)]
pub struct FeatureSetView {
    /// Number of features.
    pub n_features: usize,
    /// The features, by id.
    pub features: Vec<FeatureView>,
}

/// The relational feature set (ids, names, joints, thresholds, sub-index).
#[utoipa::path(get, path = "/v1/features", tag = "meta",
    responses((status = 200, description = "The feature set", body = FeatureSetView), CommonErrors))]
pub async fn feature_set() -> ApiResult<Json<FeatureSetView>> {
    let set = FeatureSet::standard();
    let features = set
        .features()
        .iter()
        .map(|f| FeatureView {
            id: f.id,
            name: f.name.clone(),
            description: f.description.clone(),
            sub_index: f.sub_index.name().to_string(),
            mirror: f.mirror,
            kind: f.kind.clone(),
            quantity: (&f.quantity).into(),
            on: f.on.into(),
            stay: f.stay.into(),
            unit: f.unit.to_string(),
        })
        .collect();
    Ok(Json(FeatureSetView {
        n_features: set.len(),
        features,
    }))
}

/// Liveness.
#[derive(Debug, Serialize, ToSchema)]
pub struct Health {
    /// `ok`.
    pub status: String,
}

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "meta", responses((status = 200, description = "Alive", body = Health)))]
pub async fn healthz() -> Json<Health> {
    Json(Health {
        status: "ok".into(),
    })
}

/// Readiness: the store is open and checked.
#[utoipa::path(get, path = "/readyz", tag = "meta",
    responses((status = 200, description = "Ready", body = Health), (status = 503, description = "Not ready", body = super::error::ErrorBody)))]
pub async fn readyz(State(engine): State<AppState>) -> ApiResult<Json<Health>> {
    if engine.is_ready() {
        Ok(Json(Health {
            status: "ready".into(),
        }))
    } else {
        Err(ApiError::new(ErrorCode::NotReady, "the store is not open"))
    }
}

/// Prometheus metrics (text format 0.0.4).
#[utoipa::path(get, path = "/metrics", tag = "meta",
    responses((status = 200, description = "Metrics", body = String, content_type = "text/plain")))]
pub async fn metrics(State(engine): State<AppState>) -> impl IntoResponse {
    let text = engine.metrics().render(engine.store().n_motions());
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], text)
}
