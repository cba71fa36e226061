//! The generic relational quantities of algorithms.md §2 (paper §4.1): the
//! real-valued signals that the boolean features threshold.
//!
//! * [`Quantity::Plane`] ("F_plane"): signed distance of a point from the
//!   plane through three joints, d = unit((a − c) × (b − c)) · (p − o).
//! * [`Quantity::NormalPlane`] ("F_nplane"): the plane through a joint with
//!   normal along a second pair, d = unit(to − from) · (p − o), optionally |d|.
//! * [`Quantity::Angle`] ("F_angle"): angle between two directed segments, in degrees;
//!   [`Quantity::AngleToVector`] against a fixed direction.
//! * [`Quantity::Move`] / [`Quantity::NormalMove`] ("F_move" / "F_nmove"):
//!   velocity of p − o (smoothed, §2) along the instantaneous, unsmoothed
//!   normal of a three-point or two-point plane.
//! * [`Quantity::Fast`] ("F_fast"): speed of a joint; with several joints the
//!   smallest of their speeds ("all of them fast", F25/F26).
//! * [`Quantity::Touch`]: distance between two body parts, each a joint or a
//!   segment (joint–joint, joint–segment, segment–segment), for θ-neighbourhood tests.
//! * [`Quantity::HeightAboveLowest`] (y − Ymin), [`Quantity::YExtent`]
//!   (Ymax − Ymin) and [`Quantity::XzDiameter`]: the whole-body quantities
//!   of F17/F18, F33/F34, F37, F38.
//!
//! Everything is computed in `f64` (from the kinematics' `f64` positions, or
//! widened `f32` ones, [`Positions::new`]), frame by frame in
//! a fixed order (deterministic bits), into caller-provided buffers.

use super::units::Dimension;
use super::velocity::{smoothed_velocity, window_frames, VelocityScratch};
use crate::mocap::{StandardJoint, StandardTrajectories};

/// A 3-vector in `f64`.
pub type Vec3 = [f64; 3];

#[inline]
fn sub(a: Vec3, b: Vec3) -> Vec3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline]
fn dot(a: Vec3, b: Vec3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline]
fn cross(a: Vec3, b: Vec3) -> Vec3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline]
fn norm(a: Vec3) -> f64 {
    dot(a, a).sqrt()
}

/// unit(x) = x / ‖x‖ (all `NaN` for the zero vector).
#[inline]
pub fn unit(a: Vec3) -> Vec3 {
    let n = norm(a);
    [a[0] / n, a[1] / n, a[2] / n]
}

/// Normal of the plane through `a`, `b`, `c`: unit((a − c) × (b − c)) (algorithms.md §2).
#[inline]
pub fn plane_normal(a: Vec3, b: Vec3, c: Vec3) -> Vec3 {
    unit(cross(sub(a, c), sub(b, c)))
}

/// F_plane: n · (p − o) with n = [`plane_normal`]`(a, b, c)`; with `o = c` the
/// signed distance of `p` from the plane (algorithms.md §2).
#[inline]
pub fn plane_distance(a: Vec3, b: Vec3, c: Vec3, p: Vec3, o: Vec3) -> f64 {
    dot(plane_normal(a, b, c), sub(p, o))
}

/// F_nplane: unit(to − from) · (p − o), the signed distance of `p` from the
/// plane through `o` with normal along from → to (algorithms.md §2).
#[inline]
pub fn normal_distance(from: Vec3, to: Vec3, p: Vec3, o: Vec3) -> f64 {
    dot(unit(sub(to, from)), sub(p, o))
}

/// F_angle: the angle in degrees between `s1` and `s2`,
/// acos(s1·s2 / (‖s1‖‖s2‖)) with the cosine clamped to [−1, 1] (algorithms.md §2).
#[inline]
pub fn angle_deg(s1: Vec3, s2: Vec3) -> f64 {
    let c = dot(s1, s2) / (norm(s1) * norm(s2));
    c.clamp(-1.0, 1.0).acos().to_degrees()
}

/// Distance from `p` to the closed segment `a`–`b` (both ends capped; a
/// degenerate segment is its end point).
#[inline]
pub fn point_segment_distance(p: Vec3, a: Vec3, b: Vec3) -> f64 {
    let ab = sub(b, a);
    let len2 = dot(ab, ab);
    let s = if len2 > 0.0 {
        (dot(sub(p, a), ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    norm(sub(
        p,
        [a[0] + s * ab[0], a[1] + s * ab[1], a[2] + s * ab[2]],
    ))
}

/// Smallest distance between the closed segments `a0`–`a1` and `b0`–`b1`.
pub fn segment_segment_distance(a0: Vec3, a1: Vec3, b0: Vec3, b1: Vec3) -> f64 {
    // Closest points of two segments (Ericson, Real-Time Collision Detection §5.1.9).
    let d1 = sub(a1, a0);
    let d2 = sub(b1, b0);
    let r = sub(a0, b0);
    let a = dot(d1, d1);
    let e = dot(d2, d2);
    let f = dot(d2, r);
    if a <= 0.0 && e <= 0.0 {
        return norm(r);
    }
    if a <= 0.0 {
        return point_segment_distance(a0, b0, b1);
    }
    if e <= 0.0 {
        return point_segment_distance(b0, a0, a1);
    }
    let c = dot(d1, r);
    let b = dot(d1, d2);
    let denom = a * e - b * b;
    let mut s = if denom > 0.0 {
        ((b * f - c * e) / denom).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mut t = (b * s + f) / e;
    if t < 0.0 {
        t = 0.0;
        s = (-c / a).clamp(0.0, 1.0);
    } else if t > 1.0 {
        t = 1.0;
        s = ((b - c) / a).clamp(0.0, 1.0);
    }
    let pa = [a0[0] + s * d1[0], a0[1] + s * d1[1], a0[2] + s * d1[2]];
    let pb = [b0[0] + t * d2[0], b0[1] + t * d2[1], b0[2] + t * d2[2]];
    norm(sub(pa, pb))
}

/// A body part for [`Quantity::Touch`]: one joint, or the segment between two joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    /// A single joint.
    Joint(StandardJoint),
    /// The closed segment between two joints.
    Segment(StandardJoint, StandardJoint),
}

impl Part {
    fn mirrored(self) -> Part {
        match self {
            Part::Joint(j) => Part::Joint(j.mirror()),
            Part::Segment(a, b) => Part::Segment(a.mirror(), b.mirror()),
        }
    }
}

/// A set of standard joints as a bit mask (bit = [`StandardJoint::index`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct JointSet(pub u32);

impl JointSet {
    /// The set of `joints`.
    pub fn of(joints: &[StandardJoint]) -> JointSet {
        JointSet(joints.iter().fold(0, |m, j| m | 1 << j.index()))
    }

    /// Whether `j` is in the set.
    #[inline]
    pub fn contains(self, j: StandardJoint) -> bool {
        self.0 & (1 << j.index()) != 0
    }

    fn mirrored(self) -> JointSet {
        JointSet(
            StandardJoint::ALL
                .iter()
                .filter(|j| self.contains(**j))
                .fold(0, |m, j| m | 1 << j.mirror().index()),
        )
    }
}

/// One generic relational quantity on the standard joints (algorithms.md §2).
/// Evaluated frame by frame by [`Quantity::evaluate`].
#[derive(Debug, Clone, PartialEq)]
pub enum Quantity {
    /// n · (p(point) − p(origin)) with n = unit((a − c) × (b − c)), `plane = [a, b, c]`.
    Plane {
        /// The three joints spanning the plane; the normal's sign follows their order.
        plane: [StandardJoint; 3],
        /// The tested joint.
        point: StandardJoint,
        /// Where the distance is measured from (usually `plane[2]`).
        origin: StandardJoint,
    },
    /// unit(p(to) − p(from)) · (p(point) − p(origin)), or its absolute value.
    NormalPlane {
        /// `[from, to]`: the normal's direction.
        normal: [StandardJoint; 2],
        /// The tested joint.
        point: StandardJoint,
        /// The joint the plane passes through.
        origin: StandardJoint,
        /// Take |d| (F9, F19).
        abs: bool,
    },
    /// Angle in degrees between `s1 = p(s1[0]) − p(s1[1])` and `s2 = p(s2[0]) − p(s2[1])`.
    Angle {
        /// First directed segment, head then tail.
        s1: [StandardJoint; 2],
        /// Second directed segment, head then tail.
        s2: [StandardJoint; 2],
    },
    /// Angle in degrees between `unit(p(segment[0]) − p(segment[1]))` and a fixed unit vector.
    AngleToVector {
        /// The directed segment, head then tail.
        segment: [StandardJoint; 2],
        /// The fixed direction (normalised when the set is built).
        vector: Vec3,
    },
    /// n(t) · ẋ(t), x = p(point) − p(origin) smoothed over `window_ms` (§2),
    /// n the instantaneous normal of the plane `[a, b, c]` as in [`Quantity::Plane`].
    Move {
        /// The plane's joints.
        plane: [StandardJoint; 3],
        /// The moving joint.
        point: StandardJoint,
        /// The reference joint.
        origin: StandardJoint,
        /// Smoothing window in milliseconds (w = 1 frame for "no smoothing").
        window_ms: f64,
    },
    /// unit(p(to) − p(from))(t) · ẋ(t), x = p(point) − p(origin) smoothed over `window_ms`.
    NormalMove {
        /// `[from, to]`: the direction.
        normal: [StandardJoint; 2],
        /// The moving joint.
        point: StandardJoint,
        /// The reference joint.
        origin: StandardJoint,
        /// Smoothing window in milliseconds.
        window_ms: f64,
    },
    /// min over `joints` of ‖ẋ‖ (speed, §2 estimator over `window_ms`).
    Fast {
        /// One or more joints; the quantity is the smallest of their speeds.
        joints: Vec<StandardJoint>,
        /// Smoothing window in milliseconds.
        window_ms: f64,
    },
    /// Distance between two parts (joint or segment).
    Touch {
        /// First part.
        a: Part,
        /// Second part.
        b: Part,
    },
    /// y(joint) − Ymin, Ymin the lowest y over all standard joints not in `exclude`
    /// (the joint itself included unless excluded; algorithms.md §2, correction 4).
    HeightAboveLowest {
        /// The tested joint.
        joint: StandardJoint,
        /// Joints left out of Ymin.
        exclude: JointSet,
    },
    /// Ymax − Ymin over all standard joints not in `exclude`.
    YExtent {
        /// Joints left out.
        exclude: JointSet,
    },
    /// Largest pairwise distance of `joints` projected onto the XZ (ground) plane.
    XzDiameter {
        /// The joints (two or more).
        joints: Vec<StandardJoint>,
    },
}

impl Quantity {
    /// What the quantity measures (for checking threshold units).
    pub fn dimension(&self) -> Dimension {
        match self {
            Quantity::Angle { .. } | Quantity::AngleToVector { .. } => Dimension::Angle,
            Quantity::Move { .. } | Quantity::NormalMove { .. } | Quantity::Fast { .. } => {
                Dimension::Speed
            }
            _ => Dimension::Length,
        }
    }

    /// The same quantity on the left/right mirror image: every joint replaced
    /// by its twin (the signs of plane normals are left as they come out).
    pub fn mirrored(&self) -> Quantity {
        let m = |j: StandardJoint| j.mirror();
        let m2 = |[a, b]: [StandardJoint; 2]| [m(a), m(b)];
        let m3 = |[a, b, c]: [StandardJoint; 3]| [m(a), m(b), m(c)];
        match self.clone() {
            Quantity::Plane {
                plane,
                point,
                origin,
            } => Quantity::Plane {
                plane: m3(plane),
                point: m(point),
                origin: m(origin),
            },
            Quantity::NormalPlane {
                normal,
                point,
                origin,
                abs,
            } => Quantity::NormalPlane {
                normal: m2(normal),
                point: m(point),
                origin: m(origin),
                abs,
            },
            Quantity::Angle { s1, s2 } => Quantity::Angle {
                s1: m2(s1),
                s2: m2(s2),
            },
            Quantity::AngleToVector { segment, vector } => Quantity::AngleToVector {
                segment: m2(segment),
                vector: [-vector[0], vector[1], vector[2]],
            },
            Quantity::Move {
                plane,
                point,
                origin,
                window_ms,
            } => Quantity::Move {
                plane: m3(plane),
                point: m(point),
                origin: m(origin),
                window_ms,
            },
            Quantity::NormalMove {
                normal,
                point,
                origin,
                window_ms,
            } => Quantity::NormalMove {
                normal: m2(normal),
                point: m(point),
                origin: m(origin),
                window_ms,
            },
            Quantity::Fast { joints, window_ms } => Quantity::Fast {
                joints: joints.into_iter().map(m).collect(),
                window_ms,
            },
            Quantity::Touch { a, b } => Quantity::Touch {
                a: a.mirrored(),
                b: b.mirrored(),
            },
            Quantity::HeightAboveLowest { joint, exclude } => Quantity::HeightAboveLowest {
                joint: m(joint),
                exclude: exclude.mirrored(),
            },
            Quantity::YExtent { exclude } => Quantity::YExtent {
                exclude: exclude.mirrored(),
            },
            Quantity::XzDiameter { joints } => Quantity::XzDiameter {
                joints: joints.into_iter().map(m).collect(),
            },
        }
    }

    /// The joints the quantity reads at a frame (for a velocity quantity:
    /// at every frame of its window, [`Quantity::window_ms`]). A feature
    /// cell is known when all of them are (algorithms.md §2; issue 19).
    pub fn joints(&self) -> JointSet {
        let all = JointSet((1 << StandardJoint::COUNT) - 1);
        match self {
            Quantity::Plane {
                plane,
                point,
                origin,
            }
            | Quantity::Move {
                plane,
                point,
                origin,
                ..
            } => JointSet::of(&[plane[0], plane[1], plane[2], *point, *origin]),
            Quantity::NormalPlane {
                normal,
                point,
                origin,
                ..
            }
            | Quantity::NormalMove {
                normal,
                point,
                origin,
                ..
            } => JointSet::of(&[normal[0], normal[1], *point, *origin]),
            Quantity::Angle { s1, s2 } => JointSet::of(&[s1[0], s1[1], s2[0], s2[1]]),
            Quantity::AngleToVector { segment, .. } => JointSet::of(segment),
            Quantity::Fast { joints, .. } | Quantity::XzDiameter { joints } => JointSet::of(joints),
            Quantity::Touch { a, b } => {
                let part = |p: &Part| match *p {
                    Part::Joint(j) => JointSet::of(&[j]),
                    Part::Segment(x, y) => JointSet::of(&[x, y]),
                };
                JointSet(part(a).0 | part(b).0)
            }
            Quantity::HeightAboveLowest { joint, exclude } => {
                JointSet((all.0 & !exclude.0) | JointSet::of(&[*joint]).0)
            }
            Quantity::YExtent { exclude } => JointSet(all.0 & !exclude.0),
        }
    }

    /// The smoothing window of a velocity quantity (milliseconds), `None`
    /// for the others: its value at a frame reads the joints over the
    /// window around it.
    pub fn window_ms(&self) -> Option<f64> {
        match self {
            Quantity::Move { window_ms, .. }
            | Quantity::NormalMove { window_ms, .. }
            | Quantity::Fast { window_ms, .. } => Some(*window_ms),
            _ => None,
        }
    }

    /// Writes the quantity for every frame of `pos` into `out` (length
    /// `pos.n_frames()`), using `scratch` for intermediate tracks.
    pub fn evaluate(&self, pos: &Positions, scratch: &mut QuantityScratch, out: &mut [f64]) {
        let n = pos.n_frames();
        debug_assert_eq!(out.len(), n);
        match self {
            Quantity::Plane {
                plane: [a, b, c],
                point,
                origin,
            } => {
                for (t, o) in out.iter_mut().enumerate() {
                    *o = plane_distance(
                        pos.at(t, *a),
                        pos.at(t, *b),
                        pos.at(t, *c),
                        pos.at(t, *point),
                        pos.at(t, *origin),
                    );
                }
            }
            Quantity::NormalPlane {
                normal: [from, to],
                point,
                origin,
                abs,
            } => {
                for (t, o) in out.iter_mut().enumerate() {
                    let d = normal_distance(
                        pos.at(t, *from),
                        pos.at(t, *to),
                        pos.at(t, *point),
                        pos.at(t, *origin),
                    );
                    *o = if *abs { d.abs() } else { d };
                }
            }
            Quantity::Angle {
                s1: [h1, t1],
                s2: [h2, t2],
            } => {
                for (t, o) in out.iter_mut().enumerate() {
                    *o = angle_deg(
                        sub(pos.at(t, *h1), pos.at(t, *t1)),
                        sub(pos.at(t, *h2), pos.at(t, *t2)),
                    );
                }
            }
            Quantity::AngleToVector {
                segment: [h, tl],
                vector,
            } => {
                for (t, o) in out.iter_mut().enumerate() {
                    let u = unit(sub(pos.at(t, *h), pos.at(t, *tl)));
                    *o = dot(u, *vector).clamp(-1.0, 1.0).acos().to_degrees();
                }
            }
            Quantity::Move {
                plane: [a, b, c],
                point,
                origin,
                window_ms,
            } => {
                let w = window_frames(*window_ms, pos.fps());
                scratch.smoothed_difference(pos, *point, *origin, w);
                let v = &scratch.vel;
                for (t, o) in out.iter_mut().enumerate() {
                    let nrm = plane_normal(pos.at(t, *a), pos.at(t, *b), pos.at(t, *c));
                    *o = dot(nrm, [v[0][t], v[1][t], v[2][t]]);
                }
            }
            Quantity::NormalMove {
                normal: [from, to],
                point,
                origin,
                window_ms,
            } => {
                let w = window_frames(*window_ms, pos.fps());
                scratch.smoothed_difference(pos, *point, *origin, w);
                let v = &scratch.vel;
                for (t, o) in out.iter_mut().enumerate() {
                    let nrm = unit(sub(pos.at(t, *to), pos.at(t, *from)));
                    *o = dot(nrm, [v[0][t], v[1][t], v[2][t]]);
                }
            }
            Quantity::Fast { joints, window_ms } => {
                let w = window_frames(*window_ms, pos.fps());
                out.fill(f64::INFINITY);
                for &j in joints {
                    scratch.smoothed_point(pos, j, w);
                    let v = &scratch.vel;
                    for (t, o) in out.iter_mut().enumerate() {
                        let s = norm([v[0][t], v[1][t], v[2][t]]);
                        // NaN-propagating min, so a NaN speed is never "fast".
                        if s < *o || s.is_nan() {
                            *o = s;
                        }
                    }
                }
            }
            Quantity::Touch { a, b } => {
                for (t, o) in out.iter_mut().enumerate() {
                    *o = match (*a, *b) {
                        (Part::Joint(p), Part::Joint(q)) => norm(sub(pos.at(t, p), pos.at(t, q))),
                        (Part::Joint(p), Part::Segment(s0, s1))
                        | (Part::Segment(s0, s1), Part::Joint(p)) => {
                            point_segment_distance(pos.at(t, p), pos.at(t, s0), pos.at(t, s1))
                        }
                        (Part::Segment(a0, a1), Part::Segment(b0, b1)) => segment_segment_distance(
                            pos.at(t, a0),
                            pos.at(t, a1),
                            pos.at(t, b0),
                            pos.at(t, b1),
                        ),
                    };
                }
            }
            Quantity::HeightAboveLowest { joint, exclude } => {
                let ymin = scratch.y_min(pos, *exclude);
                let y = pos.track(*joint, 1);
                for ((o, y), m) in out.iter_mut().zip(y).zip(ymin) {
                    *o = y - m;
                }
            }
            Quantity::YExtent { exclude } => {
                let (ymin, ymax) = scratch.y_min_max(pos, *exclude);
                for ((o, lo), hi) in out.iter_mut().zip(ymin).zip(ymax) {
                    *o = hi - lo;
                }
            }
            Quantity::XzDiameter { joints } => {
                for (t, o) in out.iter_mut().enumerate() {
                    let mut best = 0.0f64;
                    for (i, &p) in joints.iter().enumerate() {
                        let pp = pos.at(t, p);
                        for &q in &joints[i + 1..] {
                            let qq = pos.at(t, q);
                            let dx = pp[0] - qq[0];
                            let dz = pp[2] - qq[2];
                            let d2 = dx * dx + dz * dz;
                            if d2 > best {
                                best = d2;
                            }
                        }
                    }
                    *o = best.sqrt();
                }
            }
        }
    }
}

/// The 22 standard joint positions of a motion in `f64`, structure of arrays
/// (one contiguous track per joint and axis), with its frame rate.
#[derive(Debug, Clone)]
pub struct Positions {
    fps: f64,
    n_frames: usize,
    /// `data[(j * 3 + axis) * n_frames + t]`
    data: Vec<f64>,
}

impl Positions {
    /// The `f64` positions of `motion`: those kinematics computed
    /// ([`StandardTrajectories::exact`]), else its `f32` ones widened.
    pub fn new(motion: &StandardTrajectories) -> Positions {
        let n = motion.n_frames();
        let data = match motion.exact() {
            Some(x) => x.to_vec(),
            None => {
                let mut data = Vec::with_capacity(StandardJoint::COUNT * 3 * n);
                for j in StandardJoint::ALL {
                    for axis in motion.joint(j) {
                        data.extend(axis.iter().map(|&v| v as f64));
                    }
                }
                data
            }
        };
        Positions {
            fps: motion.fps(),
            n_frames: n,
            data,
        }
    }

    /// Number of frames.
    #[inline]
    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Frame rate.
    #[inline]
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// One coordinate track (`axis` 0 = x, 1 = y, 2 = z) of joint `j`.
    #[inline]
    pub fn track(&self, j: StandardJoint, axis: usize) -> &[f64] {
        let start = (j.index() * 3 + axis) * self.n_frames;
        &self.data[start..start + self.n_frames]
    }

    /// Position of `j` at frame `t`.
    #[inline]
    pub fn at(&self, t: usize, j: StandardJoint) -> Vec3 {
        let n = self.n_frames;
        let base = j.index() * 3 * n + t;
        [
            self.data[base],
            self.data[base + n],
            self.data[base + 2 * n],
        ]
    }
}

/// Reusable per-evaluation buffers (difference tracks, smoothed velocities,
/// Ymin/Ymax), so that evaluating a feature allocates nothing per frame.
#[derive(Debug, Default, Clone)]
pub struct QuantityScratch {
    diff: [Vec<f64>; 3],
    vel: [Vec<f64>; 3],
    velocity: VelocityScratch,
    ymin: Vec<f64>,
    ymax: Vec<f64>,
}

impl QuantityScratch {
    fn smoothed_difference(
        &mut self,
        pos: &Positions,
        p: StandardJoint,
        o: StandardJoint,
        w: usize,
    ) {
        let n = pos.n_frames();
        for axis in 0..3 {
            let d = &mut self.diff[axis];
            d.clear();
            d.extend(
                pos.track(p, axis)
                    .iter()
                    .zip(pos.track(o, axis))
                    .map(|(a, b)| a - b),
            );
            self.vel[axis].resize(n, 0.0);
            smoothed_velocity(d, w, pos.fps(), &mut self.velocity, &mut self.vel[axis]);
        }
    }

    fn smoothed_point(&mut self, pos: &Positions, p: StandardJoint, w: usize) {
        let n = pos.n_frames();
        for axis in 0..3 {
            self.vel[axis].resize(n, 0.0);
            smoothed_velocity(
                pos.track(p, axis),
                w,
                pos.fps(),
                &mut self.velocity,
                &mut self.vel[axis],
            );
        }
    }

    fn y_min(&mut self, pos: &Positions, exclude: JointSet) -> &[f64] {
        self.ymin.clear();
        self.ymin.resize(pos.n_frames(), f64::INFINITY);
        for j in StandardJoint::ALL {
            if exclude.contains(j) {
                continue;
            }
            for (m, &y) in self.ymin.iter_mut().zip(pos.track(j, 1)) {
                *m = m.min(y);
            }
        }
        &self.ymin
    }

    fn y_min_max(&mut self, pos: &Positions, exclude: JointSet) -> (&[f64], &[f64]) {
        self.y_min(pos, exclude);
        self.ymax.clear();
        self.ymax.resize(pos.n_frames(), f64::NEG_INFINITY);
        for j in StandardJoint::ALL {
            if exclude.contains(j) {
                continue;
            }
            for (m, &y) in self.ymax.iter_mut().zip(pos.track(j, 1)) {
                *m = m.max(y);
            }
        }
        (&self.ymin, &self.ymax)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use StandardJoint::*;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn plane_distance_orientation_and_value() {
        // plane z = 0 spanned by a = (0,1,0), b = (1,0,0), c = 0: (a−c)×(b−c) = y × x = −z
        let d = plane_distance(
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0; 3],
            [3.0, 4.0, 2.0],
            [0.0; 3],
        );
        assert!(close(d, -2.0));
        // measured from another origin
        let d = plane_distance(
            [0.0, 1.0, 0.0],
            [1.0, 0.0, 0.0],
            [0.0; 3],
            [3.0, 4.0, 2.0],
            [0.0, 0.0, 5.0],
        );
        assert!(close(d, 3.0));
        assert!(plane_distance([0.0; 3], [0.0; 3], [0.0; 3], [1.0; 3], [0.0; 3]).is_nan());
    }

    #[test]
    fn normal_distance_and_angles() {
        let d = normal_distance(
            [0.0, 1.0, 0.0],
            [0.0, 3.0, 0.0],
            [5.0, 2.5, 1.0],
            [0.0, 2.0, 0.0],
        );
        assert!(close(d, 0.5));
        assert!(close(angle_deg([1.0, 0.0, 0.0], [0.0, 2.0, 0.0]), 90.0));
        assert!(close(angle_deg([1.0, 1.0, 0.0], [1.0, 0.0, 0.0]), 45.0));
        assert!(close(angle_deg([1.0, 0.0, 0.0], [-3.0, 0.0, 0.0]), 180.0));
        // a cosine of 1 + ε is clamped, not NaN
        let s = [0.1, 0.2, 0.3];
        assert!(angle_deg(s, s).abs() < 1e-6);
    }

    #[test]
    fn touch_distances() {
        let (a, b) = ([0.0, 0.0, 0.0], [2.0, 0.0, 0.0]);
        assert!(close(point_segment_distance([1.0, 1.0, 0.0], a, b), 1.0));
        assert!(close(point_segment_distance([-3.0, 4.0, 0.0], a, b), 5.0));
        assert!(close(point_segment_distance([5.0, 4.0, 0.0], a, b), 5.0));
        assert!(close(
            point_segment_distance([1.0, 1.0, 0.0], a, a),
            2f64.sqrt()
        ));
        // crossing segments, 1 apart in z
        assert!(close(
            segment_segment_distance(a, b, [1.0, -1.0, 1.0], [1.0, 1.0, 1.0]),
            1.0
        ));
        // parallel, overlapping
        assert!(close(
            segment_segment_distance(a, b, [1.0, 2.0, 0.0], [3.0, 2.0, 0.0]),
            2.0
        ));
        // end to end, disjoint
        assert!(close(
            segment_segment_distance(a, b, [5.0, 4.0, 0.0], [9.0, 4.0, 0.0]),
            5.0
        ));
        // degenerate second segment
        assert!(close(
            segment_segment_distance(a, b, [1.0, 3.0, 0.0], [1.0, 3.0, 0.0]),
            3.0
        ));
    }

    fn one_frame(points: &[(StandardJoint, [f32; 3])]) -> Positions {
        let mut frame = [[0.0f32; 3]; 22];
        for (j, p) in points {
            frame[j.index()] = *p;
        }
        Positions::new(&StandardTrajectories::from_frames(120.0, &[frame]))
    }

    fn eval(q: &Quantity, pos: &Positions) -> Vec<f64> {
        let mut out = vec![0.0; pos.n_frames()];
        q.evaluate(pos, &mut QuantityScratch::default(), &mut out);
        out
    }

    #[test]
    fn whole_body_quantities() {
        let pos = one_frame(&[
            (LToes, [0.0, -0.5, 0.0]),
            (HeadTop, [0.0, 1.5, 0.0]),
            (RWrist, [3.0, -1.0, 4.0]),
            (RFingers, [0.0, -2.0, 0.0]),
        ]);
        let ex = JointSet::of(&[RWrist, RFingers]);
        let h = eval(
            &Quantity::HeightAboveLowest {
                joint: RFingers,
                exclude: ex,
            },
            &pos,
        );
        assert!(close(h[0], -1.5));
        let h = eval(
            &Quantity::HeightAboveLowest {
                joint: LToes,
                exclude: JointSet::default(),
            },
            &pos,
        );
        assert!(close(h[0], 1.5));
        let e = eval(
            &Quantity::YExtent {
                exclude: JointSet::default(),
            },
            &pos,
        );
        assert!(close(e[0], 3.5));
        let d = eval(
            &Quantity::XzDiameter {
                joints: vec![LToes, HeadTop, RWrist],
            },
            &pos,
        );
        assert!(close(d[0], 5.0));
        let a = eval(
            &Quantity::AngleToVector {
                segment: [HeadTop, LToes],
                vector: [0.0, 1.0, 0.0],
            },
            &pos,
        );
        assert!(close(a[0], 0.0));
    }

    #[test]
    fn velocity_quantities_on_a_uniform_motion() {
        // rwrist moves at (0, 0, 0.01) per frame = 1.2 units/s along +z; the rest is still.
        let frames: Vec<[[f32; 3]; 22]> = (0..20)
            .map(|t| {
                let mut f = [[0.0f32; 3]; 22];
                f[LHip.index()] = [0.1, 0.9, 0.0];
                f[RHip.index()] = [-0.1, 0.9, 0.0];
                f[Neck.index()] = [0.0, 1.5, 0.0];
                f[RWrist.index()] = [-0.2, 1.0, 0.0078125 * t as f32];
                f
            })
            .collect();
        let pos = Positions::new(&StandardTrajectories::from_frames(128.0, &frames));
        let q = Quantity::Move {
            plane: [Neck, RHip, LHip],
            point: RWrist,
            origin: LHip,
            window_ms: 250.0,
        };
        for v in eval(&q, &pos) {
            assert!(close(v, 1.0), "{v}");
        }
        let q = Quantity::Fast {
            joints: vec![RWrist, LHip],
            window_ms: 100.0,
        };
        assert!(eval(&q, &pos).iter().all(|v| *v == 0.0));
        let q = Quantity::Fast {
            joints: vec![RWrist],
            window_ms: 100.0,
        };
        assert!(eval(&q, &pos).iter().all(|v| close(*v, 1.0)));
        let q = Quantity::NormalMove {
            normal: [LHip, Neck],
            point: RWrist,
            origin: Neck,
            window_ms: 0.0,
        };
        assert!(eval(&q, &pos).iter().all(|v| v.abs() < 1e-12));
    }
}
