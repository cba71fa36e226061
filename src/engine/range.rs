//! A range of a motion's frames as a request gives it — native frames or
//! seconds — resolved and checked in one place ([`FrameRange::resolve`]),
//! with one set of messages: examples of queries and templates, classified
//! ranges, negatives, and pictures all use it.
//!
//! Seconds map to native frames as hits report them: frame f covers
//! `[f / fps, (f + 1) / fps)`, so `from_s` is the frame under that time
//! (`⌊from_s · fps⌋`) and `to_s` the last frame that starts before it
//! (`⌈to_s · fps⌉ − 1`). A hit's `start_s`/`end_s` given back as
//! `from_s`/`to_s` select exactly its frames.

use super::{Error, Reason};

/// A frame range: frames, or seconds, or neither (the whole motion).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameRange {
    /// First native frame.
    pub from_frame: Option<usize>,
    /// Last native frame, inclusive.
    pub to_frame: Option<usize>,
    /// Or the start in seconds.
    pub from_s: Option<f64>,
    /// Or the end in seconds.
    pub to_s: Option<f64>,
}

fn invalid(message: String) -> Error {
    Error::BadRequest {
        reason: Reason::InvalidField,
        message,
    }
}

impl FrameRange {
    /// A range of native frames (`None`: from the first, to the last).
    pub fn frames(from_frame: Option<usize>, to_frame: Option<usize>) -> FrameRange {
        FrameRange {
            from_frame,
            to_frame,
            ..FrameRange::default()
        }
    }

    /// The native frames `(first, last)` (inclusive) this range selects in
    /// `what` (e.g. `motion m…`), which has `n` frames at `fps`.
    ///
    /// Refused (422 `invalid_field`): a bound given both as a frame and in
    /// seconds; a time that is negative or not finite; a reversed range; a
    /// range reaching beyond the motion; a motion without frames.
    pub fn resolve(&self, what: &str, n: usize, fps: f64) -> Result<(usize, usize), Error> {
        if self.from_frame.is_some() && self.from_s.is_some() {
            return Err(invalid(
                "give the start as from_frame or as from_s, not both".into(),
            ));
        }
        if self.to_frame.is_some() && self.to_s.is_some() {
            return Err(invalid(
                "give the end as to_frame or as to_s, not both".into(),
            ));
        }
        for (name, v) in [("from_s", self.from_s), ("to_s", self.to_s)] {
            if let Some(s) = v {
                if !(s.is_finite() && s >= 0.0) {
                    return Err(invalid(format!("{name} {s} is not a time ≥ 0 s")));
                }
            }
        }
        if n == 0 {
            return Err(invalid(format!("{what} has no frames")));
        }
        let last = n - 1;
        // seconds beyond the motion saturate here and are refused below
        let from = match (self.from_frame, self.from_s) {
            (Some(f), _) => f,
            (None, Some(s)) => (s * fps).floor() as usize,
            (None, None) => 0,
        };
        let to = match (self.to_frame, self.to_s) {
            (Some(t), _) => t,
            (None, Some(s)) => ((s * fps).ceil() as usize).saturating_sub(1),
            (None, None) => last,
        };
        if self.to_s == Some(0.0) {
            return Err(invalid(
                "to_s 0 ends the range before its first frame".into(),
            ));
        }
        if from > last || to > last {
            return Err(invalid(format!(
                "frames {from}..={to} reach beyond {what}, whose last frame is {last} \
                 ({n} frames at {fps} Hz)"
            )));
        }
        if from > to {
            return Err(invalid(format!(
                "the range is reversed: it starts at frame {from}, after its end at frame {to}"
            )));
        }
        Ok((from, to))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(r: Result<(usize, usize), Error>) -> String {
        match r {
            Err(Error::BadRequest { reason, message }) => {
                assert_eq!(reason, Reason::InvalidField);
                message
            }
            other => panic!("expected a refusal, got {other:?}"),
        }
    }

    #[test]
    fn frames_and_seconds_resolve_to_the_frames_hits_report() {
        let all = FrameRange::default();
        assert_eq!(all.resolve("m", 240, 120.0).unwrap(), (0, 239));
        assert_eq!(
            FrameRange::frames(Some(10), Some(20))
                .resolve("m", 240, 120.0)
                .unwrap(),
            (10, 20)
        );
        // a hit of frames 12..=35 at 120 Hz reports 0.1 s .. 0.3 s
        let secs = FrameRange {
            from_s: Some(12.0 / 120.0),
            to_s: Some(36.0 / 120.0),
            ..FrameRange::default()
        };
        assert_eq!(secs.resolve("m", 240, 120.0).unwrap(), (12, 35));
        // the last frame, by time
        let end = FrameRange {
            to_s: Some(2.0),
            ..FrameRange::default()
        };
        assert_eq!(end.resolve("m", 240, 120.0).unwrap(), (0, 239));
    }

    #[test]
    fn each_mistake_has_its_own_message() {
        let m = message(FrameRange::frames(Some(20), Some(10)).resolve("motion a", 100, 30.0));
        assert!(m.contains("reversed"), "{m}");
        let m = message(FrameRange::frames(Some(20), Some(100)).resolve("motion a", 100, 30.0));
        assert!(
            m.contains("beyond motion a") && m.contains("last frame is 99"),
            "{m}"
        );
        let both = FrameRange {
            from_frame: Some(1),
            from_s: Some(0.5),
            ..FrameRange::default()
        };
        assert!(message(both.resolve("m", 100, 30.0)).contains("not both"));
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let r = FrameRange {
                from_s: Some(bad),
                ..FrameRange::default()
            };
            assert!(
                message(r.resolve("m", 100, 30.0)).contains("not a time"),
                "{bad}"
            );
        }
        let zero = FrameRange {
            to_s: Some(0.0),
            ..FrameRange::default()
        };
        assert!(message(zero.resolve("m", 100, 30.0)).contains("before its first frame"));
        assert!(message(FrameRange::default().resolve("motion z", 0, 30.0)).contains("no frames"));
        // seconds beyond the motion
        let late = FrameRange {
            from_s: Some(1e30),
            ..FrameRange::default()
        };
        assert!(message(late.resolve("m", 100, 30.0)).contains("beyond"));
    }
}
