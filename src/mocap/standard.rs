//! The standard joints the relational features are defined on
//! (algorithms.md §1.1).
//!
//! Features never use a file's own bone or joint names. They use these 22
//! names, which a skeleton provides through a joint map: the ASF bone end
//! points of §1.1, or a BVH joint-name map ([`crate::mocap::JointMap`]).
//! [`StandardTrajectories`] holds exactly these 22 points, in
//! [`StandardJoint::ALL`] order.

use super::Trajectories;

/// One of the 22 standard joints (algorithms.md §1.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[allow(missing_docs)]
pub enum StandardJoint {
    Root,
    LHip,
    RHip,
    LKnee,
    RKnee,
    LAnkle,
    RAnkle,
    LToes,
    RToes,
    Belly,
    Chest,
    Neck,
    Head,
    HeadTop,
    LShoulder,
    RShoulder,
    LElbow,
    RElbow,
    LWrist,
    RWrist,
    LFingers,
    RFingers,
}

impl StandardJoint {
    /// Number of standard joints.
    pub const COUNT: usize = 22;

    /// Every standard joint, in the canonical order (the order of
    /// [`StandardTrajectories`] and of `relmo positions`).
    pub const ALL: [StandardJoint; 22] = [
        StandardJoint::Root,
        StandardJoint::LHip,
        StandardJoint::RHip,
        StandardJoint::LKnee,
        StandardJoint::RKnee,
        StandardJoint::LAnkle,
        StandardJoint::RAnkle,
        StandardJoint::LToes,
        StandardJoint::RToes,
        StandardJoint::Belly,
        StandardJoint::Chest,
        StandardJoint::Neck,
        StandardJoint::Head,
        StandardJoint::HeadTop,
        StandardJoint::LShoulder,
        StandardJoint::RShoulder,
        StandardJoint::LElbow,
        StandardJoint::RElbow,
        StandardJoint::LWrist,
        StandardJoint::RWrist,
        StandardJoint::LFingers,
        StandardJoint::RFingers,
    ];

    /// Position in [`StandardJoint::ALL`].
    #[inline]
    pub fn index(self) -> usize {
        self as usize
    }

    /// The standard (lower-case) name, e.g. `"lshoulder"`.
    pub fn name(self) -> &'static str {
        use StandardJoint::*;
        match self {
            Root => "root",
            LHip => "lhip",
            RHip => "rhip",
            LKnee => "lknee",
            RKnee => "rknee",
            LAnkle => "lankle",
            RAnkle => "rankle",
            LToes => "ltoes",
            RToes => "rtoes",
            Belly => "belly",
            Chest => "chest",
            Neck => "neck",
            Head => "head",
            HeadTop => "headtop",
            LShoulder => "lshoulder",
            RShoulder => "rshoulder",
            LElbow => "lelbow",
            RElbow => "relbow",
            LWrist => "lwrist",
            RWrist => "rwrist",
            LFingers => "lfingers",
            RFingers => "rfingers",
        }
    }

    /// Parses a standard name (case-insensitive).
    pub fn from_name(name: &str) -> Option<StandardJoint> {
        StandardJoint::ALL
            .iter()
            .copied()
            .find(|j| j.name().eq_ignore_ascii_case(name))
    }

    /// The left/right mirror image (`lhip` ↔ `rhip`); central joints map to themselves.
    pub fn mirror(self) -> StandardJoint {
        use StandardJoint::*;
        match self {
            LHip => RHip,
            RHip => LHip,
            LKnee => RKnee,
            RKnee => LKnee,
            LAnkle => RAnkle,
            RAnkle => LAnkle,
            LToes => RToes,
            RToes => LToes,
            LShoulder => RShoulder,
            RShoulder => LShoulder,
            LElbow => RElbow,
            RElbow => LElbow,
            LWrist => RWrist,
            RWrist => LWrist,
            LFingers => RFingers,
            RFingers => LFingers,
            other => other,
        }
    }
}

impl std::fmt::Display for StandardJoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Trajectories of exactly the 22 standard joints, in [`StandardJoint::ALL`] order.
#[derive(Debug, Clone, PartialEq)]
pub struct StandardTrajectories(Trajectories);

impl StandardTrajectories {
    /// Wraps trajectories whose first 22 points are the standard joints in
    /// canonical order, or `None` when they are not.
    pub fn new(tr: Trajectories) -> Option<StandardTrajectories> {
        if tr.n_points() != StandardJoint::COUNT {
            return None;
        }
        let ok = StandardJoint::ALL
            .iter()
            .zip(tr.names())
            .all(|(j, n)| j.name() == n);
        ok.then_some(StandardTrajectories(tr))
    }

    /// Builds standard trajectories from per-frame positions in
    /// [`StandardJoint::ALL`] order (`frames[t][joint index]`).
    pub fn from_frames(fps: f64, frames: &[[[f32; 3]; 22]]) -> StandardTrajectories {
        let mut tr = Trajectories::zeros(fps, standard_names(), frames.len());
        for (t, frame) in frames.iter().enumerate() {
            for (j, p) in frame.iter().enumerate() {
                tr.set(t, j, *p);
            }
        }
        StandardTrajectories(tr)
    }

    /// The x, y and z tracks of one standard joint.
    #[inline]
    pub fn joint(&self, j: StandardJoint) -> [&[f32]; 3] {
        self.0.point_tracks(j.index())
    }

    /// Position of joint `j` at frame `t`.
    #[inline]
    pub fn get(&self, t: usize, j: StandardJoint) -> [f32; 3] {
        self.0.get(t, j.index())
    }

    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        self.0.n_frames()
    }

    /// Sampling rate in frames per second.
    pub fn fps(&self) -> f64 {
        self.0.fps()
    }

    /// The underlying trajectories.
    pub fn as_trajectories(&self) -> &Trajectories {
        &self.0
    }

    /// Unwraps into the underlying trajectories.
    pub fn into_trajectories(self) -> Trajectories {
        self.0
    }

    /// Applies `f` to every position (rigid transforms, scaling, augmentation).
    pub fn map_positions(&mut self, f: impl FnMut([f32; 3]) -> [f32; 3]) {
        self.0.map_positions(f)
    }

    /// The left/right mirror image: x negated (the sagittal plane is x = 0 in
    /// the CMU/HDM05 frame, left = +x) and every left joint swapped with its
    /// right twin.
    pub fn mirrored(&self) -> StandardTrajectories {
        let order: Vec<usize> = StandardJoint::ALL
            .iter()
            .map(|j| j.mirror().index())
            .collect();
        let mut tr = self.0.select(&order, standard_names());
        tr.map_positions(|[x, y, z]| [-x, y, z]);
        StandardTrajectories(tr)
    }

    /// Keeps only frames `start..end` (clamped).
    pub fn slice_frames(&self, start: usize, end: usize) -> StandardTrajectories {
        StandardTrajectories(self.0.slice_frames(start, end))
    }
}

/// The 22 standard names in canonical order.
pub fn standard_names() -> Vec<String> {
    StandardJoint::ALL
        .iter()
        .map(|j| j.name().to_string())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_mirror_is_an_involution() {
        for j in StandardJoint::ALL {
            assert_eq!(StandardJoint::from_name(j.name()), Some(j));
            assert_eq!(StandardJoint::from_name(&j.name().to_uppercase()), Some(j));
            assert_eq!(j.mirror().mirror(), j);
            assert_eq!(StandardJoint::ALL[j.index()], j);
        }
        assert_eq!(StandardJoint::LWrist.mirror(), StandardJoint::RWrist);
        assert_eq!(StandardJoint::Neck.mirror(), StandardJoint::Neck);
    }

    #[test]
    fn mirrored_swaps_sides_and_negates_x() {
        let mut frame = [[0.0f32; 3]; 22];
        frame[StandardJoint::LWrist.index()] = [0.5, 1.0, 0.2];
        frame[StandardJoint::RWrist.index()] = [-0.4, 0.9, 0.1];
        let st = StandardTrajectories::from_frames(120.0, &[frame]);
        let m = st.mirrored();
        assert_eq!(m.get(0, StandardJoint::RWrist), [-0.5, 1.0, 0.2]);
        assert_eq!(m.get(0, StandardJoint::LWrist), [0.4, 0.9, 0.1]);
        assert!(StandardTrajectories::new(m.into_trajectories()).is_some());
    }
}
