//! Forward kinematics (algorithms.md §9).
//!
//! **ASF** (§9.1–9.2): a bone's local rotation is L = C·M·C⁻¹, with C the
//! bone's `axis` frame and M the product of its dof rotations in axis order
//! (XYZ: M = Rz·Ry·Rx); its world rotation is R = R_parent·L, and its end point
//! is end(parent) + R·(direction·length). Directions are world axes in the
//! rest pose and are never rotated by C. The root has R_root = O·M_root (O the
//! `orientation` preset) and sits at `position` + the AMC translation.
//!
//! **BVH** (§9.3 and corrections 1–2): R_world(j) = R_world(parent)·R_local(j)
//! with the rotation channels composed in the order listed, and
//! p(j) = p(parent) + R_world(parent)·t(j), where t(j) is the OFFSET with
//! every position channel *replacing* its component, on any joint.
//!
//! Implementation: quaternions in f64. For ASF we carry Q = R·C instead of R,
//! so that Q_b = Q_parent·(C_parentᵀ·C_b)·M_b with the bracket a constant, and
//! end_b = end_parent + Q_b·(C_bᵀ·offset_b): one constant product, the
//! elementary rotations and one vector rotation per bone and frame. Positions
//! are computed in file units and scaled to metres when stored as f32.

use glam::{DMat3, DQuat, DVec3};

use super::skeleton::{Channel, Skeleton, SkeletonFormat};
use super::trig;
use super::{Motion, Trajectories};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Place {
    /// ASF root: base + translation channels, no rotation.
    Root,
    /// ASF bone: parent point + own Q · local vector.
    Own,
    /// BVH: parent point + parent Q · local vector (replacing components).
    Parent,
}

#[derive(Debug, Clone)]
struct JointPlan {
    joint: usize,
    parent: Option<usize>,
    /// Constant left factor; `None` when it is the identity (common: a bone
    /// whose axis frame equals its parent's), which saves a product.
    pre: Option<DQuat>,
    /// Up to three rotations (axis, absolute channel), in product order.
    rot: [(super::skeleton::Axis, usize); 3],
    n_rot: usize,
    /// Index of this joint's first rotation in the frame's flat list.
    first_rot: usize,
    base: DVec3,
    trans: [Option<usize>; 3],
    length: Option<usize>,
    stretch: DVec3,
    place: Place,
    /// Whether any translation or length channel moves this joint.
    moves: bool,
}

/// Precomputed, frame-independent part of forward kinematics.
#[derive(Debug, Clone)]
pub(crate) struct FkPlan {
    joints: Vec<JointPlan>,
    n_joints: usize,
    /// Channel of every rotation, in evaluation order (for the batched sin/cos).
    rot_channels: Vec<usize>,
}

/// Per-frame working memory of [`FkPlan::pose`], reused across frames.
#[derive(Debug, Clone)]
pub(crate) struct FkScratch {
    q: Vec<DQuat>,
    half: Vec<f64>,
    sin: Vec<f64>,
    cos: Vec<f64>,
}

impl FkScratch {
    pub fn new(plan: &FkPlan) -> FkScratch {
        let r = plan.rot_channels.len();
        FkScratch {
            q: vec![DQuat::IDENTITY; plan.n_joints],
            half: vec![0.0; r],
            sin: vec![0.0; r],
            cos: vec![0.0; r],
        }
    }
}

fn quat_of(m: DMat3) -> DQuat {
    DQuat::from_mat3(&m).normalize()
}

impl FkPlan {
    pub fn new(skel: &Skeleton) -> FkPlan {
        let mut joints = Vec::with_capacity(skel.joints.len());
        let mut rot_channels = Vec::new();
        for &i in skel.eval_order() {
            let j = &skel.joints[i];
            let mut trans = [None; 3];
            let mut length = None;
            for (k, c) in j.channels.iter().enumerate() {
                match c {
                    Channel::Translation(a) => trans[a.index()] = Some(j.first_channel + k),
                    Channel::Length => length = Some(j.first_channel + k),
                    Channel::Rotation(_) => {}
                }
            }
            // More than three rotation channels cannot occur (each axis at most once).
            let n_rot = j.rotations.len().min(3);
            let mut rot = [(super::skeleton::Axis::X, 0); 3];
            for (slot, &(a, k)) in rot.iter_mut().zip(&j.rotations) {
                *slot = (a, j.first_channel + k);
            }
            let pre_of = |q: DQuat| (!q.abs_diff_eq(DQuat::IDENTITY, 0.0)).then_some(q);
            let first_rot = rot_channels.len();
            rot_channels.extend(rot[..n_rot].iter().map(|r| r.1));
            let plan = match (skel.format, j.parent) {
                (SkeletonFormat::Asf, None) => JointPlan {
                    joint: i,
                    parent: None,
                    pre: pre_of(quat_of(j.axis)),
                    rot,
                    n_rot,
                    first_rot,
                    base: j.offset,
                    trans,
                    length: None,
                    stretch: DVec3::ZERO,
                    place: Place::Root,
                    moves: false,
                },
                (SkeletonFormat::Asf, Some(p)) => {
                    // The root's Q is R_root itself (its C is folded into `pre`).
                    let c_parent = if skel.joints[p].parent.is_none() {
                        DMat3::IDENTITY
                    } else {
                        skel.joints[p].axis
                    };
                    let ct = j.axis.transpose();
                    let dir = j.offset.try_normalize().unwrap_or(DVec3::ZERO);
                    JointPlan {
                        joint: i,
                        parent: Some(p),
                        pre: pre_of(quat_of(c_parent.transpose() * j.axis)),
                        rot,
                        n_rot,
                        first_rot,
                        base: ct * j.offset,
                        trans,
                        length,
                        stretch: ct * dir,
                        place: Place::Own,
                        moves: false,
                    }
                }
                (SkeletonFormat::Bvh, parent) => JointPlan {
                    joint: i,
                    parent,
                    pre: None,
                    rot,
                    n_rot,
                    first_rot,
                    base: j.offset,
                    trans,
                    length: None,
                    stretch: DVec3::ZERO,
                    place: Place::Parent,
                    moves: false,
                },
            };
            let mut plan = plan;
            plan.moves = plan.trans.iter().any(Option::is_some) || plan.length.is_some();
            joints.push(plan);
        }
        FkPlan {
            joints,
            n_joints: skel.joints.len(),
            rot_channels,
        }
    }

    /// Points of one frame in file units.
    #[inline]
    pub fn pose(&self, values: &[f64], to_rad: f64, scratch: &mut FkScratch, out: &mut [DVec3]) {
        debug_assert_eq!(out.len(), self.n_joints);
        let half = 0.5 * to_rad;
        for (h, &ch) in scratch.half.iter_mut().zip(&self.rot_channels) {
            *h = values[ch] * half;
        }
        trig::sin_cos_batch(&scratch.half, &mut scratch.sin, &mut scratch.cos);
        let q = &mut scratch.q;
        for jp in &self.joints {
            let mut rot = match (jp.parent, jp.pre) {
                (Some(p), Some(pre)) => q[p] * pre,
                (Some(p), None) => q[p],
                (None, Some(pre)) => pre,
                (None, None) => DQuat::IDENTITY,
            };
            for (k, &(axis, _)) in jp.rot[..jp.n_rot].iter().enumerate() {
                let r = jp.first_rot + k;
                rot = axis.post_rotate_sc(rot, scratch.sin[r], scratch.cos[r]);
            }
            let mut v = jp.base;
            match jp.place {
                _ if !jp.moves => {}
                Place::Root | Place::Own => {
                    for (a, ch) in jp.trans.iter().enumerate() {
                        if let Some(ch) = ch {
                            v[a] += values[*ch];
                        }
                    }
                    if let Some(ch) = jp.length {
                        v += jp.stretch * values[ch];
                    }
                }
                Place::Parent => {
                    for (a, ch) in jp.trans.iter().enumerate() {
                        if let Some(ch) = ch {
                            v[a] = values[*ch];
                        }
                    }
                }
            }
            let p = match (jp.place, jp.parent) {
                (Place::Root, _) => v,
                (Place::Own, Some(p)) => out[p] + rot * v,
                (Place::Parent, Some(p)) => out[p] + q[p] * v,
                (_, None) => v,
            };
            q[jp.joint] = rot;
            out[jp.joint] = p;
        }
    }
}

/// World rotations R of every joint for one pose (ASF: R_bone, the
/// rotation that moves the bone's own end; BVH: R_world). Indexed by joint.
pub fn pose_rotations(skel: &Skeleton, values: &[f64], to_rad: f64) -> Vec<DQuat> {
    let plan = FkPlan::new(skel);
    let mut scratch = FkScratch::new(&plan);
    let mut pts = vec![DVec3::ZERO; skel.joints.len()];
    plan.pose(values, to_rad, &mut scratch, &mut pts);
    let mut q = scratch.q;
    if skel.format == SkeletonFormat::Asf {
        for (i, j) in skel.joints.iter().enumerate() {
            if j.parent.is_some() {
                q[i] = (q[i] * quat_of(j.axis).conjugate()).normalize();
            }
        }
    }
    q
}

/// Points of one pose (channel values `values`, angles × `to_rad` = radians)
/// in file units.
pub fn pose_points(skel: &Skeleton, values: &[f64], to_rad: f64, out: &mut [DVec3]) {
    let plan = FkPlan::new(skel);
    let mut scratch = FkScratch::new(&plan);
    plan.pose(values, to_rad, &mut scratch, out);
}

/// Forward kinematics of every frame: one point per joint, in metres (f32).
///
/// Point names are the joint names of the skeleton (ASF: the bone whose end
/// point it is; BVH: the joint or End Site).
pub fn forward(motion: &Motion) -> Trajectories {
    let skel = motion.skeleton();
    let names = skel.joints.iter().map(|j| j.name.clone()).collect();
    let n = motion.n_frames();
    let mut tr = Trajectories::zeros(motion.fps(), names, n);
    let plan = FkPlan::new(skel);
    let nj = skel.joints.len();
    let mut scratch = FkScratch::new(&plan);
    let mut pts = vec![DVec3::ZERO; nj];
    let to_rad = motion.angle_unit().to_radians();
    let scale = skel.metres_per_unit;
    {
        // One track per (point, axis), in point order: x, y, z of point 0, …
        let mut tracks: Vec<&mut [f32]> = tr.tracks_mut().collect();
        for t in 0..n {
            plan.pose(motion.frame(t), to_rad, &mut scratch, &mut pts);
            for (xyz, p) in tracks.chunks_exact_mut(3).zip(&pts) {
                xyz[0][t] = (p.x * scale) as f32;
                xyz[1][t] = (p.y * scale) as f32;
                xyz[2][t] = (p.z * scale) as f32;
            }
        }
    }
    tr
}

/// Forward kinematics of the joints `points` (indices into the skeleton) in
/// metres, `f64`, structure of arrays: `out[(k * 3 + axis) * n_frames + t]`
/// is coordinate `axis` of `points[k]` at frame `t`. [`forward`] stores the
/// same values rounded to `f32`.
pub fn forward_points(motion: &Motion, points: &[usize]) -> Vec<f64> {
    let skel = motion.skeleton();
    let n = motion.n_frames();
    let mut out = vec![0.0; points.len() * 3 * n];
    let plan = FkPlan::new(skel);
    let mut scratch = FkScratch::new(&plan);
    let mut pts = vec![DVec3::ZERO; skel.joints.len()];
    let to_rad = motion.angle_unit().to_radians();
    let scale = skel.metres_per_unit;
    for t in 0..n {
        plan.pose(motion.frame(t), to_rad, &mut scratch, &mut pts);
        for (k, &j) in points.iter().enumerate() {
            let p = pts[j];
            out[(k * 3) * n + t] = p.x * scale;
            out[(k * 3 + 1) * n + t] = p.y * scale;
            out[(k * 3 + 2) * n + t] = p.z * scale;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use crate::mocap::{amc, asf, bvh};

    fn close(a: [f32; 3], b: [f64; 3], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (*x as f64 - y).abs() < tol)
    }

    /// 90° about each axis, and Z·X·Y channel order (first listed outermost).
    #[test]
    fn bvh_hand_built_pose_matches_analytic_positions() {
        let src = "HIERARCHY\nROOT a\n{\n OFFSET 5 5 5\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT b\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Xrotation Yrotation Zrotation\n  End Site\n  {\n   OFFSET 1 0 0\n  }\n }\n}\nMOTION\nFrames: 4\nFrame Time: 0.5\n\
0 0 0 90 0 0 0 0 0\n\
1 2 3 0 90 0 0 0 0\n\
0 0 0 0 0 90 0 0 90\n\
0 0 0 90 90 0 0 0 0\n";
        let m = bvh::parse_bvh(src.as_bytes(), "t.bvh", Some(1.0))
            .unwrap()
            .value;
        assert_eq!(m.fps(), 2.0);
        let tr = m.trajectories();
        let (a, b, e) = (0, 1, 2);
        // Rz 90: (0,1,0) → (−1,0,0), (1,0,0) → (0,1,0). Position channels replace the OFFSET.
        assert!(close(tr.get(0, a), [0.0, 0.0, 0.0], 1e-6));
        assert!(close(tr.get(0, b), [-1.0, 0.0, 0.0], 1e-6));
        assert!(close(tr.get(0, e), [-1.0, 1.0, 0.0], 1e-6));
        // Rx 90: (0,1,0) → (0,0,1).
        assert!(close(tr.get(1, b), [1.0, 2.0, 4.0], 1e-6));
        assert!(close(tr.get(1, e), [2.0, 2.0, 4.0], 1e-6));
        // Ry 90 at the root, Rz 90 at b: end = b + Ry·Rz·(1,0,0) = (0,1,0) + (0,1,0).
        assert!(close(tr.get(2, b), [0.0, 1.0, 0.0], 1e-6));
        assert!(close(tr.get(2, e), [0.0, 2.0, 0.0], 1e-6));
        // Rz·Rx (Z listed first): (0,1,0) → (0,0,1); (1,0,0) → (0,1,0). Rx·Rz would give (−1,0,0).
        assert!(close(tr.get(3, b), [0.0, 0.0, 1.0], 1e-6));
        assert!(close(tr.get(3, e), [0.0, 1.0, 1.0], 1e-6));
    }

    const TINY_ASF: &str = ":units\n length 1\n angle deg\n:root\n order TX TY TZ RX RY RZ\n axis XYZ\n position 0 0 0\n orientation 0 0 0\n:bonedata\n begin\n  name upper\n  direction 0 1 0\n  length 2\n  axis 0 0 90 XYZ\n  dof rx ry rz\n end\n begin\n  name lower\n  direction 1 0 0\n  length 3\n  axis 0 0 0 XYZ\n  dof rx\n end\n:hierarchy\n begin\n  root upper\n  upper lower\n end\n";

    /// L = C·M·C⁻¹ with C = Rz(90°): a dof rx of `upper` turns about world Y.
    #[test]
    fn asf_local_rotation_is_conjugated_by_the_axis_frame() {
        let skel = Arc::new(asf::parse_asf(TINY_ASF.as_bytes(), "t.asf").unwrap().value);
        let amc = "1\nroot 1 0 0 0 0 0\nupper 90 0 0\nlower 0\n2\nroot 0 0 0 0 0 0\nupper 0 0 90\nlower 0\n3\nroot 0 0 0 0 0 0\nupper 0 0 0\nlower 90\n";
        let m = amc::parse_amc(amc.as_bytes(), "t.amc", skel).unwrap().value;
        let tr = m.trajectories();
        let s = 0.0254; // length 1 → inches
        let p = |t, j| {
            let v = tr.get(t, j);
            [v[0] as f64 / s, v[1] as f64 / s, v[2] as f64 / s]
        };
        let near = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
        // Frame 1: Ry(90) about the world: upper end stays (1,2,0); lower = (1,2,0) + Ry90·(3,0,0).
        assert!(near(p(0, 1), [1.0, 2.0, 0.0]), "{:?}", p(0, 1));
        assert!(near(p(0, 2), [1.0, 2.0, -3.0]), "{:?}", p(0, 2));
        // Frame 2: rz commutes with C = Rz: upper end = Rz90·(0,2,0) = (−2,0,0); lower adds Rz90·(3,0,0).
        assert!(near(p(1, 1), [-2.0, 0.0, 0.0]), "{:?}", p(1, 1));
        assert!(near(p(1, 2), [-2.0, 3.0, 0.0]), "{:?}", p(1, 2));
        // Frame 3: lower's own rx spins it about its own direction: its end does not move.
        assert!(near(p(2, 2), [3.0, 2.0, 0.0]), "{:?}", p(2, 2));
    }
}
