//! The skeleton model shared by ASF and BVH.
//!
//! A [`Skeleton`] is a tree of [`Joint`]s. Each joint yields one point of the
//! trajectories: for ASF the **end point** of the bone (the movable joint sits
//! at the bone's end, algorithms.md §9.1), for BVH the joint's **origin**
//! (§9.3; End Sites are leaf joints without channels). Per frame, a motion
//! holds one value per channel, laid out joint after joint in file order.

use glam::{DMat3, DQuat, DVec3};

/// Which file convention a skeleton follows; it decides how forward
/// kinematics places points (algorithms.md §9).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SkeletonFormat {
    /// Acclaim ASF: points are bone end points; a bone's own rotation moves
    /// its own end; local rotation C·M·C⁻¹ with directions in world axes.
    Asf,
    /// BVH: points are joint origins; a joint's rotation moves its children;
    /// position channels replace the OFFSET.
    Bvh,
}

/// A coordinate axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// x
    X,
    /// y
    Y,
    /// z
    Z,
}

impl Axis {
    /// 0, 1 or 2.
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// The elementary rotation about this axis by `angle` radians.
    #[inline]
    pub fn quat(self, angle: f64) -> DQuat {
        let (s, c) = super::trig::sin_cos(angle * 0.5);
        match self {
            Axis::X => DQuat::from_xyzw(s, 0.0, 0.0, c),
            Axis::Y => DQuat::from_xyzw(0.0, s, 0.0, c),
            Axis::Z => DQuat::from_xyzw(0.0, 0.0, s, c),
        }
    }

    /// `q · R(angle)` for the elementary rotation about this axis, in 8
    /// multiplications instead of a general quaternion product's 16.
    #[inline]
    pub fn post_rotate(self, q: DQuat, angle: f64) -> DQuat {
        let (s, c) = super::trig::sin_cos(angle * 0.5);
        self.post_rotate_sc(q, s, c)
    }

    /// [`Axis::post_rotate`] given s = sin(angle/2) and c = cos(angle/2).
    #[inline]
    pub(crate) fn post_rotate_sc(self, q: DQuat, s: f64, c: f64) -> DQuat {
        let (x, y, z, w) = (q.x, q.y, q.z, q.w);
        match self {
            Axis::X => DQuat::from_xyzw(w * s + x * c, y * c + z * s, z * c - y * s, w * c - x * s),
            Axis::Y => DQuat::from_xyzw(x * c - z * s, w * s + y * c, x * s + z * c, w * c - y * s),
            Axis::Z => DQuat::from_xyzw(x * c + y * s, y * c - x * s, w * s + z * c, w * c - z * s),
        }
    }

    /// The elementary rotation matrix about this axis (column vectors).
    pub fn mat(self, angle: f64) -> DMat3 {
        match self {
            Axis::X => DMat3::from_rotation_x(angle),
            Axis::Y => DMat3::from_rotation_y(angle),
            Axis::Z => DMat3::from_rotation_z(angle),
        }
    }
}

/// One animated degree of freedom of a joint.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Translation along an axis (length units of the file).
    Translation(Axis),
    /// Rotation about an axis (angle units of the motion).
    Rotation(Axis),
    /// ASF `l`: stretch along the bone direction (length units).
    Length,
}

impl Channel {
    /// The ASF/BVH style name (`rx`, `ty`, `l`).
    pub fn name(self) -> &'static str {
        match self {
            Channel::Translation(Axis::X) => "tx",
            Channel::Translation(Axis::Y) => "ty",
            Channel::Translation(Axis::Z) => "tz",
            Channel::Rotation(Axis::X) => "rx",
            Channel::Rotation(Axis::Y) => "ry",
            Channel::Rotation(Axis::Z) => "rz",
            Channel::Length => "l",
        }
    }
}

/// Angle unit of rotation values.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum AngleUnit {
    /// Degrees.
    Degrees,
    /// Radians.
    Radians,
}

impl AngleUnit {
    /// Factor that turns a value in this unit into radians.
    pub fn to_radians(self) -> f64 {
        match self {
            AngleUnit::Degrees => std::f64::consts::PI / 180.0,
            AngleUnit::Radians => 1.0,
        }
    }
}

/// One joint (ASF bone, BVH joint or End Site).
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Name as written in the file.
    pub name: String,
    /// Parent joint index; `None` for the root.
    pub parent: Option<usize>,
    /// Rest offset in file length units. ASF: direction·length in world axes
    /// (for the root: the `position` preset). BVH: the OFFSET in the parent's frame.
    pub offset: DVec3,
    /// ASF: the bone's `axis` frame C (for the root: the `orientation`
    /// preset). Identity for BVH.
    pub axis: DMat3,
    /// Channels in the order their values appear in a frame.
    pub channels: Vec<Channel>,
    /// Index of this joint's first value in a frame.
    pub first_channel: usize,
    /// Rotations in matrix-product order, left to right: the local rotation is
    /// `R(rotations[0]) · R(rotations[1]) · …`, each entry (axis, channel
    /// index within [`Joint::channels`]).
    pub rotations: Vec<(Axis, usize)>,
    /// ASF `limits`, one (min, max) per channel, in the file's units (may be infinite).
    pub limits: Vec<(f64, f64)>,
    /// BVH End Site (no channels, a leaf).
    pub end_site: bool,
}

impl Joint {
    /// A joint with no channels.
    pub fn rigid(name: impl Into<String>, parent: Option<usize>, offset: DVec3) -> Joint {
        Joint {
            name: name.into(),
            parent,
            offset,
            axis: DMat3::IDENTITY,
            channels: Vec::new(),
            first_channel: 0,
            rotations: Vec::new(),
            limits: Vec::new(),
            end_site: false,
        }
    }
}

/// A skeleton: named joints with parents, rest offsets, axes, channels and units.
#[derive(Debug, Clone, PartialEq)]
pub struct Skeleton {
    /// Display name (the file name, or the ASF `:name`).
    pub name: String,
    /// File convention.
    pub format: SkeletonFormat,
    /// Joints in file order (index 0 is the root).
    pub joints: Vec<Joint>,
    /// Metres per file length unit.
    pub metres_per_unit: f64,
    /// ASF `angle` unit (of `axis`, `orientation` and `limits`), and the
    /// default unit of motion values.
    pub angle_unit: AngleUnit,
    /// Joint indices with every parent before its children.
    eval_order: Vec<usize>,
    n_channels: usize,
}

impl Skeleton {
    /// Assembles a skeleton, checking that the parents form a tree rooted at
    /// joint 0, and lays out the channels in joint order.
    pub fn new(
        name: impl Into<String>,
        format: SkeletonFormat,
        mut joints: Vec<Joint>,
        metres_per_unit: f64,
        angle_unit: AngleUnit,
    ) -> Result<Skeleton, String> {
        if joints.is_empty() {
            return Err("the skeleton has no joints".into());
        }
        if joints[0].parent.is_some() {
            return Err(format!("the root \"{}\" has a parent", joints[0].name));
        }
        let n = joints.len();
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (i, j) in joints.iter().enumerate().skip(1) {
            match j.parent {
                None => return Err(format!("\"{}\" has no parent and is not the root", j.name)),
                Some(p) if p >= n => return Err(format!("\"{}\" has an invalid parent", j.name)),
                Some(p) => children[p].push(i),
            }
        }
        // Depth-first from the root; a joint never reached lies on a cycle.
        let mut eval_order = Vec::with_capacity(n);
        let mut stack = vec![0usize];
        while let Some(i) = stack.pop() {
            eval_order.push(i);
            stack.extend(children[i].iter().rev());
        }
        if eval_order.len() != n {
            let mut seen = vec![false; n];
            for &i in &eval_order {
                seen[i] = true;
            }
            let lost: Vec<&str> = (0..n)
                .filter(|&i| !seen[i])
                .map(|i| joints[i].name.as_str())
                .collect();
            return Err(format!(
                "{} not connected to the root (a cycle in the hierarchy?)",
                lost.iter()
                    .map(|s| format!("\"{s}\""))
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        let mut next = 0;
        for j in joints.iter_mut() {
            j.first_channel = next;
            next += j.channels.len();
        }
        Ok(Skeleton {
            name: name.into(),
            format,
            joints,
            metres_per_unit,
            angle_unit,
            eval_order,
            n_channels: next,
        })
    }

    /// Total number of channel values per frame.
    pub fn n_channels(&self) -> usize {
        self.n_channels
    }

    /// Number of joints (= points of the trajectories).
    pub fn n_joints(&self) -> usize {
        self.joints.len()
    }

    /// Joint indices, parents before children.
    pub fn eval_order(&self) -> &[usize] {
        &self.eval_order
    }

    /// Index of the joint called `name` (ASCII case-insensitive).
    pub fn find(&self, name: &str) -> Option<usize> {
        self.joints
            .iter()
            .position(|j| j.name.eq_ignore_ascii_case(name))
    }

    /// Rest-pose point positions in file units: rotations zero, BVH
    /// position channels equal to the OFFSET they replace, ASF translations zero.
    pub fn rest_points(&self) -> Vec<DVec3> {
        let mut zeros = vec![0.0; self.n_channels];
        if self.format == SkeletonFormat::Bvh {
            for j in &self.joints {
                for (k, c) in j.channels.iter().enumerate() {
                    if let Channel::Translation(a) = c {
                        zeros[j.first_channel + k] = j.offset[a.index()];
                    }
                }
            }
        }
        let mut out = vec![DVec3::ZERO; self.joints.len()];
        crate::mocap::kinematics::pose_points(self, &zeros, 1.0, &mut out);
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn post_rotate_equals_the_general_product() {
        let q = DQuat::from_xyzw(0.3, -0.5, 0.1, 0.8).normalize();
        for axis in [Axis::X, Axis::Y, Axis::Z] {
            for angle in [-3.0, -0.7, 0.0, 0.4, 1.9, 2.5] {
                let want = q * axis.quat(angle);
                let got = axis.post_rotate(q, angle);
                assert!((want - got).length() < 1e-15, "{axis:?} {angle}");
                // And the quaternion agrees with the matrix.
                let m = axis.mat(angle);
                let v = DVec3::new(0.2, -1.0, 0.7);
                assert!((DQuat::from_mat3(&m) * v - m * v).length() < 1e-14);
            }
        }
    }
}
