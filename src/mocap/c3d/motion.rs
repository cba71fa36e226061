//! [`MarkerMotion`]: labelled markers over time, with a validity bit per sample.

use super::Processor;

/// Markers over time, as read from a C3D file: coordinates in the file's
/// units ([`MarkerMotion::units`]) and axes, a validity bit per sample.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerMotion {
    pub(super) fps: f64,
    pub(super) labels: Vec<String>,
    pub(super) units: String,
    pub(super) first_frame: u64,
    pub(super) n_frames: usize,
    /// `points[t * n_markers + m]`.
    pub(super) points: Vec<[f32; 3]>,
    /// `valid[t * n_markers + m]`.
    pub(super) valid: Vec<bool>,
    /// How the file stored its numbers (`None` for motions not read from a file).
    pub processor: Option<Processor>,
    /// Whether the file's point data were 16-bit integers (scale > 0).
    pub integer: bool,
    /// Analog words per frame the reader skipped.
    pub analog_per_frame: usize,
}

impl MarkerMotion {
    /// A motion of `n_frames` frames whose samples are all gaps; the caller
    /// checks the size (`labels.len() × n_frames`) against its limits.
    pub fn new(fps: f64, labels: Vec<String>, units: &str, n_frames: usize) -> MarkerMotion {
        let n = labels.len() * n_frames;
        MarkerMotion {
            fps,
            labels,
            units: units.to_string(),
            first_frame: 1,
            n_frames,
            points: vec![[0.0; 3]; n],
            valid: vec![false; n],
            processor: None,
            integer: false,
            analog_per_frame: 0,
        }
    }

    /// Frames per second (POINT:RATE).
    pub fn fps(&self) -> f64 {
        self.fps
    }

    /// Replaces the frame rate (an override, checked by the caller).
    pub fn set_fps(&mut self, fps: f64) {
        self.fps = fps;
    }

    /// Number of frames.
    pub fn n_frames(&self) -> usize {
        self.n_frames
    }

    /// Number of markers.
    pub fn n_markers(&self) -> usize {
        self.labels.len()
    }

    /// Marker labels as written (trailing blanks removed).
    pub fn labels(&self) -> &[String] {
        &self.labels
    }

    /// The length unit of the coordinates (POINT:UNITS, e.g. `mm`).
    pub fn units(&self) -> &str {
        &self.units
    }

    /// Metres per unit of [`MarkerMotion::units`] ([`crate::mocap::unit_factor`]),
    /// or `None` for a unit it does not know.
    pub fn metres_per_unit(&self) -> Option<f64> {
        crate::mocap::unit_factor(self.units.trim())
    }

    /// The first frame's number in the capture (header or TRIAL field).
    pub fn first_frame(&self) -> u64 {
        self.first_frame
    }

    /// Position of marker `m` at frame `t`, or `None` in a gap.
    #[inline]
    pub fn get(&self, t: usize, m: usize) -> Option<[f32; 3]> {
        let i = t * self.labels.len() + m;
        self.valid[i].then(|| self.points[i])
    }

    /// Sets (or, with `None`, clears) marker `m` at frame `t`.
    #[inline]
    pub fn set(&mut self, t: usize, m: usize, p: Option<[f32; 3]>) {
        let i = t * self.labels.len() + m;
        self.valid[i] = p.is_some();
        self.points[i] = p.unwrap_or([0.0; 3]);
    }

    /// Every marker's position at frame `t` (gaps hold zeros) and validity.
    #[inline]
    pub fn frame(&self, t: usize) -> (&[[f32; 3]], &[bool]) {
        let n = self.labels.len();
        (
            &self.points[t * n..(t + 1) * n],
            &self.valid[t * n..(t + 1) * n],
        )
    }

    /// The index of the marker labelled `label`: an exact match, else the
    /// first whose label without a `Subject:` prefix equals it
    /// (case-insensitively).
    pub fn index_of(&self, label: &str) -> Option<usize> {
        self.labels.iter().position(|l| l == label).or_else(|| {
            self.labels
                .iter()
                .position(|l| bare_label(l).eq_ignore_ascii_case(label))
        })
    }

    /// Number of samples that are gaps.
    pub fn n_gaps(&self) -> usize {
        self.valid.iter().filter(|v| !**v).count()
    }

    /// Fills every gap of at most `max_len` frames that has a valid sample
    /// on both sides by linear interpolation, marker by marker; returns the
    /// number of samples filled. Gaps at the start or end stay gaps.
    pub fn fill_gaps(&mut self, max_len: usize) -> usize {
        let n = self.labels.len();
        let mut filled = 0;
        if max_len == 0 {
            return 0;
        }
        for m in 0..n {
            let mut last_valid: Option<usize> = None;
            for t in 0..self.n_frames {
                if !self.valid[t * n + m] {
                    continue;
                }
                if let Some(a) = last_valid {
                    let len = t - a - 1;
                    if len > 0 && len <= max_len {
                        let pa = self.points[a * n + m];
                        let pb = self.points[t * n + m];
                        for k in a + 1..t {
                            let w = (k - a) as f64 / (t - a) as f64;
                            let p = std::array::from_fn(|i| {
                                (pa[i] as f64 + (pb[i] as f64 - pa[i] as f64) * w) as f32
                            });
                            self.points[k * n + m] = p;
                            self.valid[k * n + m] = true;
                        }
                        filled += len;
                    }
                }
                last_valid = Some(t);
            }
        }
        filled
    }
}

/// A label without the `Subject:` prefix Vicon Nexus writes.
pub fn bare_label(l: &str) -> &str {
    l.rsplit(':').next().unwrap_or(l).trim()
}
