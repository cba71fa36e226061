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
    pre: DQuat,
    rot: Vec<(super::skeleton::Axis, usize)>,
    base: DVec3,
    trans: [Option<usize>; 3],
    length: Option<usize>,
    stretch: DVec3,
    place: Place,
}

/// Precomputed, frame-independent part of forward kinematics.
#[derive(Debug, Clone)]
pub(crate) struct FkPlan {
    joints: Vec<JointPlan>,
    n_joints: usize,
}

fn quat_of(m: DMat3) -> DQuat {
    DQuat::from_mat3(&m).normalize()
}

impl FkPlan {
    pub fn new(skel: &Skeleton) -> FkPlan {
        let mut joints = Vec::with_capacity(skel.joints.len());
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
            let rot = j.rotations.iter().map(|&(a, k)| (a, j.first_channel + k)).collect();
            let plan = match (skel.format, j.parent) {
                (SkeletonFormat::Asf, None) => JointPlan {
                    joint: i,
                    parent: None,
                    pre: quat_of(j.axis),
                    rot,
                    base: j.offset,
                    trans,
                    length: None,
                    stretch: DVec3::ZERO,
                    place: Place::Root,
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
                        pre: quat_of(c_parent.transpose() * j.axis),
                        rot,
                        base: ct * j.offset,
                        trans,
                        length,
                        stretch: ct * dir,
                        place: Place::Own,
                    }
                }
                (SkeletonFormat::Bvh, parent) => JointPlan {
                    joint: i,
                    parent,
                    pre: DQuat::IDENTITY,
                    rot,
                    base: j.offset,
                    trans,
                    length: None,
                    stretch: DVec3::ZERO,
                    place: Place::Parent,
                },
            };
            joints.push(plan);
        }
        FkPlan {
            joints,
            n_joints: skel.joints.len(),
        }
    }

    /// Points of one frame in file units. `q` is scratch of `n_joints` quaternions.
    #[inline]
    pub fn pose(&self, values: &[f64], to_rad: f64, q: &mut [DQuat], out: &mut [DVec3]) {
        debug_assert_eq!(q.len(), self.n_joints);
        debug_assert_eq!(out.len(), self.n_joints);
        for jp in &self.joints {
            let mut rot = match jp.parent {
                Some(p) => q[p] * jp.pre,
                None => jp.pre,
            };
            for &(axis, ch) in &jp.rot {
                rot = rot * axis.quat(values[ch] * to_rad);
            }
            let mut v = jp.base;
            match jp.place {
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

/// Points of one pose (channel values `values`, angles × `to_rad` = radians)
/// in file units.
pub(crate) fn pose_points(skel: &Skeleton, values: &[f64], to_rad: f64, out: &mut [DVec3]) {
    let plan = FkPlan::new(skel);
    let mut q = vec![DQuat::IDENTITY; skel.joints.len()];
    plan.pose(values, to_rad, &mut q, out);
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
    let mut q = vec![DQuat::IDENTITY; nj];
    let mut pts = vec![DVec3::ZERO; nj];
    let to_rad = motion.angle_unit().to_radians();
    let scale = skel.metres_per_unit;
    for t in 0..n {
        plan.pose(motion.frame(t), to_rad, &mut q, &mut pts);
        for (j, p) in pts.iter().enumerate() {
            tr.set(
                t,
                j,
                [(p.x * scale) as f32, (p.y * scale) as f32, (p.z * scale) as f32],
            );
        }
    }
    tr
}
