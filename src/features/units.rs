//! Body-size units and threshold units (algorithms.md §1.3).
//!
//! Every threshold of Table 1 is a multiple of a body-relative length
//! measured on the motion itself, so the features do not depend on the
//! actor's size or on the file's length unit (metres, centimetres, inches).
//! [`BodyUnits`] holds those lengths; [`Unit`] names one of them (or an
//! absolute unit) in a feature definition.

use crate::mocap::{StandardJoint, StandardTrajectories};

/// Body-size lengths of one motion, in the motion's own length unit
/// (algorithms.md §1.3).
///
/// **Our choice** (§1.3 leaves it open): like the toolbox, every unit is
/// measured on the **first frame** (frame 0 here, "frame 1" in the toolbox's
/// 1-based numbering), not on the skeleton's rest pose, so ASF and BVH
/// motions are treated alike. A motion without frames has all units `NaN`
/// (no feature can switch on).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyUnits {
    /// Humerus length ‖relbow − rshoulder‖ (right arm), the default unit.
    pub hl: f64,
    /// Left humerus length ‖lshoulder − lelbow‖, used by F1, F2, F5, F6, F35, F36.
    pub hl_left: f64,
    /// Shoulder width ‖rshoulder − lshoulder‖ (F9).
    pub sw: f64,
    /// Hip width ‖rhip − lhip‖ (F22).
    pub hw: f64,
    /// "Chest length" ‖neck − chest‖ (F3/F4).
    pub cl: f64,
    /// Body length: ‖rankle−rknee‖ + ‖rknee−rhip‖ + ‖root−belly‖ + ‖belly−chest‖
    /// + ‖chest−neck‖ + ‖neck−head‖ + ‖head−headtop‖ (F37).
    pub bl: f64,
    /// Femur length ‖rknee − rhip‖ (right leg; the "fl" of the 2005 set,
    /// algorithms.md Appendix A). Not used by Table 1.
    pub fl: f64,
}

impl BodyUnits {
    /// Measures the units on frame 0 of `motion` (see the type's docs).
    pub fn measure(motion: &StandardTrajectories) -> BodyUnits {
        if motion.n_frames() == 0 {
            return BodyUnits {
                hl: f64::NAN,
                hl_left: f64::NAN,
                sw: f64::NAN,
                hw: f64::NAN,
                cl: f64::NAN,
                bl: f64::NAN,
                fl: f64::NAN,
            };
        }
        let d = |a: StandardJoint, b: StandardJoint| {
            let p = motion.get_f64(0, a);
            let q = motion.get_f64(0, b);
            let dx = p[0] - q[0];
            let dy = p[1] - q[1];
            let dz = p[2] - q[2];
            (dx * dx + dy * dy + dz * dz).sqrt()
        };
        use StandardJoint::*;
        BodyUnits {
            hl: d(RElbow, RShoulder),
            hl_left: d(LShoulder, LElbow),
            sw: d(RShoulder, LShoulder),
            hw: d(RHip, LHip),
            cl: d(Neck, Chest),
            bl: d(RAnkle, RKnee)
                + d(RKnee, RHip)
                + d(Root, Belly)
                + d(Belly, Chest)
                + d(Chest, Neck)
                + d(Neck, Head)
                + d(Head, HeadTop),
            fl: d(RKnee, RHip),
        }
    }
}

impl BodyUnits {
    /// The units [`BodyUnits::measure`] finds on the left/right mirrored
    /// motion: `hl` (right humerus) and `hlL` (left humerus) swap; `fl`
    /// (right femur) is kept, as the left femur is not measured; the
    /// symmetric units are unchanged.
    ///
    /// Because `hl` names the *right* arm, a motion and its mirror image only
    /// have mirrored features (§3) when both use the **same** units, the
    /// original's: pass them to [`FeatureSet::compute_with_units`](super::FeatureSet::compute_with_units).
    pub fn mirrored(&self) -> BodyUnits {
        BodyUnits {
            hl: self.hl_left,
            hl_left: self.hl,
            ..*self
        }
    }
}

/// What a real-valued quantity measures, to check that a threshold's unit fits it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dimension {
    /// A length (distances, heights, extents).
    Length,
    /// A speed or signed velocity (length per second).
    Speed,
    /// An angle in degrees.
    Angle,
}

impl std::fmt::Display for Dimension {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Dimension::Length => "a length",
            Dimension::Speed => "a speed",
            Dimension::Angle => "an angle",
        })
    }
}

/// The unit a threshold is written in: a body-size length of §1.3, the
/// motion's own length unit, or degrees; the length units also per second.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Unit {
    /// Multiple of a body length (`hl`, `hlL`, `sw`, …); `per_second` for speeds (`hl/s`).
    Body {
        /// Which body length.
        length: BodyLength,
        /// `true` for `…/s`.
        per_second: bool,
    },
    /// The motion's own length unit (`abs`, metres for ASF; `abs/s` per second).
    Absolute {
        /// `true` for `abs/s`.
        per_second: bool,
    },
    /// Degrees (`deg`), for angles.
    Degrees,
}

/// One of the body-size lengths of [`BodyUnits`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BodyLength {
    /// `hl`, [`BodyUnits::hl`].
    Hl,
    /// `hlL`, [`BodyUnits::hl_left`].
    HlLeft,
    /// `sw`, [`BodyUnits::sw`].
    Sw,
    /// `hw`, [`BodyUnits::hw`].
    Hw,
    /// `cl`, [`BodyUnits::cl`].
    Cl,
    /// `bl`, [`BodyUnits::bl`].
    Bl,
    /// `fl`, [`BodyUnits::fl`].
    Fl,
}

impl BodyLength {
    const ALL: [(BodyLength, &'static str); 7] = [
        (BodyLength::Hl, "hl"),
        (BodyLength::HlLeft, "hlL"),
        (BodyLength::Sw, "sw"),
        (BodyLength::Hw, "hw"),
        (BodyLength::Cl, "cl"),
        (BodyLength::Bl, "bl"),
        (BodyLength::Fl, "fl"),
    ];

    /// The length's value in `units`.
    pub fn value(self, units: &BodyUnits) -> f64 {
        match self {
            BodyLength::Hl => units.hl,
            BodyLength::HlLeft => units.hl_left,
            BodyLength::Sw => units.sw,
            BodyLength::Hw => units.hw,
            BodyLength::Cl => units.cl,
            BodyLength::Bl => units.bl,
            BodyLength::Fl => units.fl,
        }
    }

    /// The name used in feature-set files (`"hlL"`).
    pub fn name(self) -> &'static str {
        BodyLength::ALL
            .iter()
            .find(|(l, _)| *l == self)
            .map(|(_, n)| *n)
            .unwrap_or("?")
    }
}

impl Unit {
    /// Every accepted unit name, for error messages.
    pub const NAMES: &'static str = "hl, hlL, sw, hw, cl, bl, fl, abs (each also with /s) or deg";

    /// Parses a unit name: `hl`, `hlL`, `sw`, `hw`, `cl`, `bl`, `fl`, `abs`,
    /// each optionally followed by `/s`, or `deg`. Names are case-sensitive
    /// (`hl` and `hlL` differ only by case).
    pub fn parse(name: &str) -> Option<Unit> {
        if name == "deg" {
            return Some(Unit::Degrees);
        }
        let (base, per_second) = match name.strip_suffix("/s") {
            Some(b) => (b, true),
            None => (name, false),
        };
        if base == "abs" {
            return Some(Unit::Absolute { per_second });
        }
        BodyLength::ALL
            .iter()
            .find(|(_, n)| *n == base)
            .map(|(length, _)| Unit::Body {
                length: *length,
                per_second,
            })
    }

    /// The dimension a quantity must have to be compared in this unit.
    pub fn dimension(self) -> Dimension {
        match self {
            Unit::Body { per_second, .. } | Unit::Absolute { per_second } => {
                if per_second {
                    Dimension::Speed
                } else {
                    Dimension::Length
                }
            }
            Unit::Degrees => Dimension::Angle,
        }
    }

    /// The size of one unit in the motion's own units (1 for `abs` and `deg`).
    pub fn scale(self, units: &BodyUnits) -> f64 {
        match self {
            Unit::Body { length, .. } => length.value(units),
            Unit::Absolute { .. } | Unit::Degrees => 1.0,
        }
    }
}

impl std::fmt::Display for Unit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unit::Body { length, per_second } => {
                write!(
                    f,
                    "{}{}",
                    length.name(),
                    if *per_second { "/s" } else { "" }
                )
            }
            Unit::Absolute { per_second } => {
                write!(f, "abs{}", if *per_second { "/s" } else { "" })
            }
            Unit::Degrees => f.write_str("deg"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_names_round_trip() {
        for name in [
            "hl", "hlL", "sw", "hw", "cl", "bl", "fl", "abs", "hl/s", "hlL/s", "abs/s", "deg",
        ] {
            let u = Unit::parse(name).unwrap_or_else(|| panic!("{name} should parse"));
            assert_eq!(u.to_string(), name);
        }
        assert_eq!(Unit::parse("HL"), None);
        assert_eq!(Unit::parse("deg/s"), None);
        assert_eq!(Unit::parse("hl/s").unwrap().dimension(), Dimension::Speed);
        assert_eq!(Unit::parse("cl").unwrap().dimension(), Dimension::Length);
        assert_eq!(Unit::parse("deg").unwrap().dimension(), Dimension::Angle);
    }

    #[test]
    fn empty_motion_has_nan_units() {
        let m = StandardTrajectories::from_frames(120.0, &[]);
        assert!(BodyUnits::measure(&m).hl.is_nan());
    }
}
