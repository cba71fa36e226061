//! Joint trajectories: the output of forward kinematics.
//!
//! [`Trajectories`] holds T × J world positions in metres, Y up, as
//! structure-of-arrays `f32`: for every point j and axis a (0 = x, 1 = y,
//! 2 = z) one contiguous run of T values. Relational features read one
//! joint over time at a time, so this layout keeps their inner loops on
//! contiguous memory.

use serde::ser::{SerializeSeq, SerializeStruct};
use serde::{Serialize, Serializer};

/// World positions of named points over time (metres, Y up, f32, SoA).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectories {
    fps: f64,
    names: Vec<String>,
    n_frames: usize,
    /// `data[(j * 3 + axis) * n_frames + t]`.
    data: Vec<f32>,
}

impl Trajectories {
    /// All-zero trajectories for `names.len()` points over `n_frames` frames.
    pub fn zeros(fps: f64, names: Vec<String>, n_frames: usize) -> Self {
        let data = vec![0.0; names.len() * 3 * n_frames];
        Trajectories {
            fps,
            names,
            n_frames,
            data,
        }
    }

    /// Trajectories from their structure-of-arrays data
    /// (`data[(j * 3 + axis) * n_frames + t]`).
    pub(crate) fn from_soa(fps: f64, names: Vec<String>, n_frames: usize, data: Vec<f32>) -> Self {
        assert_eq!(data.len(), names.len() * 3 * n_frames);
        Trajectories {
            fps,
            names,
            n_frames,
            data,
        }
    }

    /// Builds trajectories from per-frame, per-point positions
    /// (`frames[t][j] = [x, y, z]`). Every frame must have `names.len()` points.
    ///
    /// # Panics
    /// When a frame has the wrong number of points (a programming error).
    pub fn from_frames(fps: f64, names: Vec<String>, frames: &[Vec<[f32; 3]>]) -> Self {
        let mut out = Trajectories::zeros(fps, names, frames.len());
        for (t, frame) in frames.iter().enumerate() {
            assert_eq!(
                frame.len(),
                out.n_points(),
                "frame {t} has the wrong number of points"
            );
            for (j, p) in frame.iter().enumerate() {
                out.set(t, j, *p);
            }
        }
        out
    }

    /// Sampling rate in frames per second.
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Number of frames T.
    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Number of points J.
    pub fn n_points(&self) -> usize {
        self.names.len()
    }

    /// Point names, in point order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Index of the point called `name` (exact match).
    pub fn index_of(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// The T values of one coordinate (`axis` 0 = x, 1 = y, 2 = z) of point `j`.
    #[inline]
    pub fn axis(&self, j: usize, axis: usize) -> &[f32] {
        let start = (j * 3 + axis) * self.n_frames;
        &self.data[start..start + self.n_frames]
    }

    /// Mutable access to one coordinate track of point `j`.
    #[inline]
    pub fn axis_mut(&mut self, j: usize, axis: usize) -> &mut [f32] {
        let start = (j * 3 + axis) * self.n_frames;
        &mut self.data[start..start + self.n_frames]
    }

    /// Every coordinate track, mutable, in storage order (x, y, z of point
    /// 0, then of point 1, …), for writers that fill all points at once.
    pub(crate) fn tracks_mut(&mut self) -> std::slice::ChunksExactMut<'_, f32> {
        self.data.chunks_exact_mut(self.n_frames.max(1))
    }

    /// The three coordinate tracks `[x, y, z]` of point `j`.
    #[inline]
    pub fn point_tracks(&self, j: usize) -> [&[f32]; 3] {
        [self.axis(j, 0), self.axis(j, 1), self.axis(j, 2)]
    }

    /// Position of point `j` at frame `t`.
    #[inline]
    pub fn get(&self, t: usize, j: usize) -> [f32; 3] {
        let n = self.n_frames;
        let base = j * 3 * n + t;
        [
            self.data[base],
            self.data[base + n],
            self.data[base + 2 * n],
        ]
    }

    /// Sets the position of point `j` at frame `t`.
    #[inline]
    pub fn set(&mut self, t: usize, j: usize, p: [f32; 3]) {
        let n = self.n_frames;
        let base = j * 3 * n + t;
        self.data[base] = p[0];
        self.data[base + n] = p[1];
        self.data[base + 2 * n] = p[2];
    }

    /// A new `Trajectories` holding the points `indices` (in that order) under `names`.
    ///
    /// # Panics
    /// When `indices` and `names` differ in length or an index is out of range.
    pub fn select(&self, indices: &[usize], names: Vec<String>) -> Trajectories {
        assert_eq!(indices.len(), names.len());
        let mut data = Vec::with_capacity(indices.len() * 3 * self.n_frames);
        for &j in indices {
            for a in 0..3 {
                data.extend_from_slice(self.axis(j, a));
            }
        }
        Trajectories {
            fps: self.fps,
            names,
            n_frames: self.n_frames,
            data,
        }
    }

    /// Appends the points of `other` (same frame count) after this one's.
    ///
    /// # Panics
    /// When the frame counts differ.
    pub fn append_points(&mut self, other: &Trajectories) {
        assert_eq!(self.n_frames, other.n_frames);
        self.names.extend(other.names.iter().cloned());
        self.data.extend_from_slice(&other.data);
    }

    /// Keeps only the frames `range` (clamped to the motion).
    pub fn slice_frames(&self, start: usize, end: usize) -> Trajectories {
        let end = end.min(self.n_frames);
        let start = start.min(end);
        let n = end - start;
        let mut data = Vec::with_capacity(self.n_points() * 3 * n);
        for j in 0..self.n_points() {
            for a in 0..3 {
                data.extend_from_slice(&self.axis(j, a)[start..end]);
            }
        }
        Trajectories {
            fps: self.fps,
            names: self.names.clone(),
            n_frames: n,
            data,
        }
    }

    /// Applies `f` to every position (useful for rigid transforms in tests
    /// and for data augmentation).
    pub fn map_positions(&mut self, mut f: impl FnMut([f32; 3]) -> [f32; 3]) {
        for j in 0..self.n_points() {
            for t in 0..self.n_frames {
                let p = f(self.get(t, j));
                self.set(t, j, p);
            }
        }
    }
}

/// Serialises as `{"fps": f, "joints": [names], "positions": [[[x, y, z] per joint] per frame]}`,
/// the JSON form of `relmo positions`.
impl Serialize for Trajectories {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        struct Frames<'a>(&'a Trajectories);
        struct Frame<'a>(&'a Trajectories, usize);
        impl Serialize for Frames<'_> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut seq = s.serialize_seq(Some(self.0.n_frames))?;
                for t in 0..self.0.n_frames {
                    seq.serialize_element(&Frame(self.0, t))?;
                }
                seq.end()
            }
        }
        impl Serialize for Frame<'_> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut seq = s.serialize_seq(Some(self.0.n_points()))?;
                for j in 0..self.0.n_points() {
                    seq.serialize_element(&self.0.get(self.1, j))?;
                }
                seq.end()
            }
        }
        let mut st = serializer.serialize_struct("Trajectories", 3)?;
        st.serialize_field("fps", &self.fps)?;
        st.serialize_field("joints", &self.names)?;
        st.serialize_field("positions", &Frames(self))?;
        st.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soa_layout_round_trips_and_serialises_frame_major() {
        let names = vec!["a".to_string(), "b".to_string()];
        let frames = vec![
            vec![[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
            vec![[7.0, 8.0, 9.0], [10.0, 11.0, 12.0]],
        ];
        let tr = Trajectories::from_frames(30.0, names, &frames);
        assert_eq!(tr.axis(1, 1), &[5.0, 11.0]);
        assert_eq!(tr.get(1, 0), [7.0, 8.0, 9.0]);
        let json = serde_json::to_string(&tr).unwrap();
        assert_eq!(
            json,
            r#"{"fps":30.0,"joints":["a","b"],"positions":[[[1.0,2.0,3.0],[4.0,5.0,6.0]],[[7.0,8.0,9.0],[10.0,11.0,12.0]]]}"#
        );
        let sel = tr.select(&[1], vec!["b".into()]);
        assert_eq!(sel.get(0, 0), [4.0, 5.0, 6.0]);
        let sl = tr.slice_frames(1, 5);
        assert_eq!(sl.n_frames(), 1);
        assert_eq!(sl.get(0, 1), [10.0, 11.0, 12.0]);
    }
}
