//! Pictures of features, templates, distance curves and query hits, as PNG
//! or SVG (issue: pictures). Pure: no IO, no HTTP, no store.
//!
//! # Brief overview
//!
//! * [`feature_matrix`]: a motion's [`FeatureMatrix`] as features × time,
//!   black = on, rows grouped by sub-index (upper, lower, mix) and labelled
//!   `F<id> <name>`, with a time axis in seconds.
//! * [`template`]: a [`MotionTemplate`] like the paper's Fig. 21: the real
//!   values in grey levels (black = 1) and, beside it, the quantised MT
//!   (white 0, black 1, mid-grey "don't care").
//! * [`curves`]: Δ curves of several classes like Fig. 23, one coloured line
//!   per class ([`CLASS_COLOURS`]), a dashed τ line, each hit marked by a
//!   shaded span, a dot at its end frame and a bar in its class's lane.
//! * [`hits_timeline`]: query hits on a timeline, one row per document,
//!   opacity by score, `#rank` labels.
//!
//! Each returns a [`Picture`] (a display list with its [`Layout`]) that
//! encodes to [`ImageFormat::Png`] or [`ImageFormat::Svg`]. Rendering goes through
//! plotters with the embedded DejaVu Sans, so output is byte-for-byte
//! deterministic and needs no system font library.
//!
//! ```
//! use relmo::features::{FeatureMatrix, FeatureSet};
//! use relmo::render::{feature_matrix, Options};
//! let set = FeatureSet::standard();
//! let m = FeatureMatrix::from_rows(30.0, vec![1 << 16; 60], set.mask(), set.mirror_permutation());
//! let pic = feature_matrix(&m, set, &Options::default()).unwrap();
//! assert_eq!(pic.width(), 1000);
//! assert!(pic.to_png().unwrap().starts_with(b"\x89PNG"));
//! ```

mod charts;
mod matrix;
mod picture;

pub use charts::{
    curves, hits_timeline, CurveChart, CurveHit, CurveSeries, TimelineHit, TimelineRow,
};
pub use matrix::{feature_matrix, feature_matrix_from, template};
pub use picture::{Layout, Picture, PixelRect, Rgba};

pub use crate::features::FeatureMatrix;
pub use crate::templates::MotionTemplate;

/// A picture format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageFormat {
    /// PNG, 8-bit RGB.
    Png,
    /// SVG 1.1 (text as text).
    Svg,
}

impl ImageFormat {
    /// `"png"` or `"svg"`.
    pub fn name(self) -> &'static str {
        match self {
            ImageFormat::Png => "png",
            ImageFormat::Svg => "svg",
        }
    }

    /// Parses `png` or `svg` (any case).
    pub fn from_name(name: &str) -> Option<ImageFormat> {
        match name.to_ascii_lowercase().as_str() {
            "png" => Some(ImageFormat::Png),
            "svg" => Some(ImageFormat::Svg),
            _ => None,
        }
    }

    /// The format of a file name by its extension (`.png`, `.svg`).
    pub fn from_path(path: &std::path::Path) -> Option<ImageFormat> {
        path.extension()
            .and_then(|e| e.to_str())
            .and_then(ImageFormat::from_name)
    }

    /// The media type: `image/png` or `image/svg+xml`.
    pub fn content_type(self) -> &'static str {
        match self {
            ImageFormat::Png => "image/png",
            ImageFormat::Svg => "image/svg+xml",
        }
    }
}

/// Smallest accepted [`Options::width`].
pub const MIN_WIDTH: u32 = 400;
/// Largest accepted [`Options::width`].
pub const MAX_WIDTH: u32 = 4000;

/// Options shared by every picture.
#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    /// Width in pixels, [`MIN_WIDTH`]..=[`MAX_WIDTH`] (default 1000); the
    /// height follows from the content.
    pub width: u32,
    /// Title line at the top (default: one describing the content).
    pub title: Option<String>,
}

impl Default for Options {
    fn default() -> Options {
        Options {
            width: 1000,
            title: None,
        }
    }
}

impl Options {
    fn check(&self) -> Result<(), RenderError> {
        if !(MIN_WIDTH..=MAX_WIDTH).contains(&self.width) {
            return Err(RenderError::Invalid(format!(
                "width {} is outside {MIN_WIDTH}..={MAX_WIDTH} pixels",
                self.width
            )));
        }
        Ok(())
    }
}

/// Why a picture could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// The inputs or options are out of range (the message says which).
    #[error("picture: {0}")]
    Invalid(String),
    /// The embedded font could not be loaded (a build problem).
    #[error("picture: the embedded font could not be loaded")]
    Font,
    /// The drawing backend failed.
    #[error("picture: drawing failed: {0}")]
    Draw(String),
    /// PNG encoding failed.
    #[error("picture: png encoding failed: {0}")]
    Encode(String),
}

/// The colour of class `i` in [`curves`] (cycled after ten): the Tableau 10
/// palette, distinguishable in print and for most colour-vision deficiencies.
pub const CLASS_COLOURS: [Rgba; 10] = [
    Rgba::rgb(0x1f, 0x77, 0xb4),
    Rgba::rgb(0xff, 0x7f, 0x0e),
    Rgba::rgb(0x2c, 0xa0, 0x2c),
    Rgba::rgb(0xd6, 0x27, 0x28),
    Rgba::rgb(0x94, 0x67, 0xbd),
    Rgba::rgb(0x8c, 0x56, 0x4b),
    Rgba::rgb(0xe3, 0x77, 0xc2),
    Rgba::rgb(0x7f, 0x7f, 0x7f),
    Rgba::rgb(0xbc, 0xbd, 0x22),
    Rgba::rgb(0x17, 0xbe, 0xcf),
];

// ---------------------------------------------------------------------------
// shared layout helpers

pub(crate) const TEXT: Rgba = Rgba::grey(0x20);
pub(crate) const MUTED: Rgba = Rgba::grey(0x60);
pub(crate) const AXIS: Rgba = Rgba::grey(0x40);
pub(crate) const TITLE_SIZE: f64 = 17.0;
pub(crate) const LABEL_SIZE: f64 = 13.0;
pub(crate) const SMALL_SIZE: f64 = 11.5;

/// About `max` "nice" tick values (1, 2 or 5 × 10^k apart) in `lo..=hi`,
/// and the step.
pub(crate) fn ticks(lo: f64, hi: f64, max: usize) -> (Vec<f64>, f64) {
    let span = hi - lo;
    if !(span.is_finite() && span > 0.0) || max == 0 {
        return (vec![lo], 1.0);
    }
    let raw = span / max as f64;
    let mag = 10f64.powf(raw.log10().floor());
    let step = [1.0, 2.0, 5.0, 10.0]
        .iter()
        .map(|m| m * mag)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * mag);
    let first = (lo / step).ceil() as i64;
    let last = (hi / step + 1e-9).floor() as i64;
    let ts = (first..=last).map(|i| i as f64 * step).collect();
    (ts, step)
}

/// A tick label with as many decimals as the step needs.
pub(crate) fn tick_label(v: f64, step: f64) -> String {
    let decimals = if step >= 1.0 {
        0
    } else {
        (-step.log10()).ceil().clamp(0.0, 6.0) as usize
    };
    let s = format!("{v:.decimals$}");
    if s.starts_with('-') && s.trim_start_matches(['-', '0', '.']).is_empty() {
        s[1..].to_string()
    } else {
        s
    }
}

/// Maps `lo..=hi` onto pixels `p0..=p1`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Scale {
    lo: f64,
    hi: f64,
    p0: i32,
    p1: i32,
}

impl Scale {
    pub(crate) fn new(lo: f64, hi: f64, p0: i32, p1: i32) -> Scale {
        let hi = if hi > lo { hi } else { lo + 1.0 };
        Scale { lo, hi, p0, p1 }
    }

    pub(crate) fn px(&self, v: f64) -> i32 {
        let f = (v - self.lo) / (self.hi - self.lo);
        (self.p0 as f64 + f * (self.p1 - self.p0) as f64).round() as i32
    }
}

/// Draws a horizontal axis under a plot: ticks, labels and a caption.
pub(crate) fn x_axis(pic: &mut Picture, scale: Scale, y: i32, caption: &str, integer: bool) {
    let x0 = scale.p0.min(scale.p1);
    let x1 = scale.p0.max(scale.p1);
    pic.line(vec![(x0, y), (x1, y)], AXIS, 1);
    let n = ((x1 - x0) / 90).max(2) as usize;
    let (ts, mut step) = ticks(scale.lo, scale.hi, n);
    let ts: Vec<f64> = if integer && step < 1.0 {
        step = 1.0;
        ticks(scale.lo, scale.hi, n)
            .0
            .into_iter()
            .filter(|t| t.fract() == 0.0)
            .collect()
    } else {
        ts
    };
    for t in ts {
        let x = scale.px(t);
        pic.line(vec![(x, y), (x, y + 5)], AXIS, 1);
        pic.text(
            x,
            y + 14,
            tick_label(t, step),
            SMALL_SIZE,
            TEXT,
            picture::Align::Center,
        );
    }
    pic.text(
        (x0 + x1) / 2,
        y + 32,
        caption,
        LABEL_SIZE,
        MUTED,
        picture::Align::Center,
    );
}

/// `"1 hit"`, `"2 hits"`: `n` and `word`, plural unless `n` is 1.
pub fn count_noun(n: usize, word: &str) -> String {
    if n == 1 {
        format!("1 {word}")
    } else {
        format!("{n} {word}s")
    }
}

/// Left margin of every chart (titles, legends, row labels).
pub(crate) const LEFT_MARGIN: i32 = 10;

/// Draws a chart's title at the top left: the caller's
/// [`Options::title`], else `default()`, shortened to 120 characters.
pub(crate) fn draw_title(pic: &mut Picture, opts: &Options, default: impl FnOnce() -> String) {
    let t = opts.title.clone().unwrap_or_else(default);
    pic.text(
        LEFT_MARGIN,
        16,
        ellipsize(&t, 120),
        TITLE_SIZE,
        TEXT,
        picture::Align::Left,
    );
}

/// Shortens `s` to at most `max` characters (with an ellipsis).
pub(crate) fn ellipsize(s: &str, max: usize) -> String {
    if s.chars().count() <= max {
        s.to_string()
    } else {
        let keep: String = s.chars().take(max.saturating_sub(1)).collect();
        format!("{keep}…")
    }
}

pub(crate) fn check_fps(fps: f64) -> Result<(), RenderError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(RenderError::Invalid(format!(
            "frame rate {fps} is not a positive number"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ticks_are_round_and_inside() {
        let (t, s) = ticks(0.0, 10.0, 5);
        assert_eq!(s, 2.0);
        assert_eq!(t, vec![0.0, 2.0, 4.0, 6.0, 8.0, 10.0]);
        let (t, s) = ticks(0.3, 1.0, 4);
        assert_eq!(s, 0.2);
        assert_eq!(t.len(), 4, "0.4, 0.6, 0.8, 1.0: {t:?}");
        assert!((t[0] - 0.4).abs() < 1e-12 && (t[3] - 1.0).abs() < 1e-12);
        assert_eq!(tick_label(0.4, 0.2), "0.4");
        assert_eq!(tick_label(12.0, 5.0), "12");
        assert_eq!(tick_label(-0.0, 0.1), "0.0");
    }

    #[test]
    fn formats_parse_names_and_extensions() {
        assert_eq!(ImageFormat::from_name("PNG"), Some(ImageFormat::Png));
        assert_eq!(ImageFormat::from_name("gif"), None);
        assert_eq!(
            ImageFormat::from_path(std::path::Path::new("/tmp/a.svg")),
            Some(ImageFormat::Svg)
        );
        assert_eq!(ImageFormat::from_path(std::path::Path::new("a")), None);
        assert_eq!(ImageFormat::Svg.content_type(), "image/svg+xml");
    }

    #[test]
    fn ellipsize_counts_characters() {
        assert_eq!(ellipsize("abcdef", 4), "abc…");
        assert_eq!(ellipsize("Δτ", 4), "Δτ");
    }
}
