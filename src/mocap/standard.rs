//! The standard joints the relational features are defined on
//! (algorithms.md §1.1).
//!
//! Features never use a file's own bone or joint names. They use these 22
//! names, which a skeleton provides through a joint map: the ASF bone end
//! points of §1.1, or a BVH joint-name map ([`crate::mocap::JointMap`]).
//! [`StandardTrajectories`] holds exactly these 22 points, in
//! [`StandardJoint::ALL`] order.

use std::sync::Arc;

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
///
/// The positions are stored as `f32` ([`Trajectories`]). Those computed by
/// forward kinematics ([`crate::mocap::load::standard_trajectories`]) also
/// keep the `f64` positions the `f32` ones were rounded from
/// ([`StandardTrajectories::exact`]), and the features are computed from
/// those, so a motion's positions go from kinematics to the features
/// without an `f64` → `f32` → `f64` round trip (issue 20). Positions read
/// from `f32` sources (C3D markers, a positions JSON, [`Self::from_frames`])
/// have no `f64` copy; the features widen their `f32` values.
#[derive(Debug, Clone, PartialEq)]
pub struct StandardTrajectories {
    tr: Trajectories,
    /// `exact[(j * 3 + axis) * n_frames + t]`, rounded to `f32` in `tr`.
    exact: Option<Arc<[f64]>>,
}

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
        ok.then_some(StandardTrajectories { tr, exact: None })
    }

    /// Standard trajectories from `f64` positions
    /// (`exact[(j * 3 + axis) * n_frames + t]`), stored as `f32` and kept
    /// as they are for the features.
    pub(crate) fn from_exact(fps: f64, n_frames: usize, exact: Vec<f64>) -> StandardTrajectories {
        assert_eq!(exact.len(), StandardJoint::COUNT * 3 * n_frames);
        let data = exact.iter().map(|&v| v as f32).collect();
        StandardTrajectories {
            tr: Trajectories::from_soa(fps, standard_names(), n_frames, data),
            exact: Some(exact.into()),
        }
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
        StandardTrajectories { tr, exact: None }
    }

    /// The `f64` positions the stored `f32` ones were rounded from, in the
    /// same layout (`[(j * 3 + axis) * n_frames + t]`), when kinematics
    /// computed them; `None` for positions read as `f32`.
    pub fn exact(&self) -> Option<&[f64]> {
        self.exact.as_deref()
    }

    /// The x, y and z tracks of one standard joint.
    #[inline]
    pub fn joint(&self, j: StandardJoint) -> [&[f32]; 3] {
        self.tr.point_tracks(j.index())
    }

    /// Position of joint `j` at frame `t`.
    #[inline]
    pub fn get(&self, t: usize, j: StandardJoint) -> [f32; 3] {
        self.tr.get(t, j.index())
    }

    /// Position of joint `j` at frame `t` in `f64`: the exact value when
    /// there is one ([`Self::exact`]), else the `f32` one widened.
    #[inline]
    pub fn get_f64(&self, t: usize, j: StandardJoint) -> [f64; 3] {
        match &self.exact {
            Some(x) => {
                let n = self.tr.n_frames();
                let base = j.index() * 3 * n + t;
                [x[base], x[base + n], x[base + 2 * n]]
            }
            None => self.get(t, j).map(f64::from),
        }
    }

    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        self.tr.n_frames()
    }

    /// Sampling rate in frames per second.
    pub fn fps(&self) -> f64 {
        self.tr.fps()
    }

    /// The underlying trajectories.
    pub fn as_trajectories(&self) -> &Trajectories {
        &self.tr
    }

    /// Unwraps into the underlying trajectories.
    pub fn into_trajectories(self) -> Trajectories {
        self.tr
    }

    /// Applies `f` to every position (rigid transforms, scaling,
    /// augmentation). The result has no `f64` copy ([`Self::exact`]): its
    /// features come from the mapped `f32` positions.
    pub fn map_positions(&mut self, f: impl FnMut([f32; 3]) -> [f32; 3]) {
        self.exact = None;
        self.tr.map_positions(f)
    }

    /// The left/right mirror image: x negated (the sagittal plane is x = 0 in
    /// the CMU/HDM05 frame, left = +x) and every left joint swapped with its
    /// right twin (the `f64` copy too, when there is one).
    pub fn mirrored(&self) -> StandardTrajectories {
        let order: Vec<usize> = StandardJoint::ALL
            .iter()
            .map(|j| j.mirror().index())
            .collect();
        let mut tr = self.tr.select(&order, standard_names());
        tr.map_positions(|[x, y, z]| [-x, y, z]);
        let n = self.n_frames();
        let exact = self.exact.as_ref().map(|x| {
            let mut out = Vec::with_capacity(x.len());
            for &j in &order {
                for a in 0..3 {
                    let track = &x[(j * 3 + a) * n..(j * 3 + a + 1) * n];
                    if a == 0 {
                        out.extend(track.iter().map(|v| -v));
                    } else {
                        out.extend_from_slice(track);
                    }
                }
            }
            out.into()
        });
        StandardTrajectories { tr, exact }
    }

    /// Keeps only frames `start..end` (clamped).
    pub fn slice_frames(&self, start: usize, end: usize) -> StandardTrajectories {
        let tr = self.tr.slice_frames(start, end);
        let n = self.n_frames();
        let end = end.min(n);
        let start = start.min(end);
        let exact = self.exact.as_ref().map(|x| {
            x.chunks_exact(n.max(1))
                .flat_map(|track| &track[start..end])
                .copied()
                .collect::<Vec<f64>>()
                .into()
        });
        StandardTrajectories { tr, exact }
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
