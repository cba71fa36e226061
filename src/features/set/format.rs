//! The TOML form of a feature set: a documented format that defines boolean
//! relational features from the generic quantities of
//! [`crate::features::generic`] (issue 3, item 4), and its validation.
//!
//! # Format
//!
//! ```toml
//! name = "my-set"                   # optional
//! description = "what it is for"    # optional
//!
//! [[feature]]
//! id = 3                            # 1..=64; bit id−1 of the feature matrix; unique
//! name = "rhand_above_neck"         # free text
//! description = "…"                 # optional
//! sub_index = "upper"               # upper | lower | mix
//! mirror = 4                        # optional: the left/right partner's id (default: itself)
//! kind = "nplane"                   # which generic quantity, see below
//! normal = ["chest", "neck"]        # the kind's joints, by standard name
//! point = "rwrist"
//! origin = "neck"
//! test = ">="                       # > | >= | < | <= | in
//! on = 0.2                          # strict threshold: switches the feature on
//! stay = 0.0                        # lax threshold: keeps it on (§4 hysteresis)
//! unit = "cl"                       # threshold unit, see below
//! ```
//!
//! With `test = "in"`, `on` and `stay` are ranges `[lo, hi]` (inclusive) and
//! the stay range must contain the on range. Otherwise they are numbers, and
//! the on test must imply the stay test (`on ≥ stay` for `>`/`>=`, `on ≤ stay`
//! for `<`/`<=`), else the set is rejected as an inverted hysteresis pair.
//!
//! **Units** (algorithms.md §1.3, measured on frame 0 of the motion): `hl`,
//! `hlL`, `sw`, `hw`, `cl`, `bl`, `fl`, `abs` (the motion's own length unit),
//! each also per second (`hl/s`, …) for velocities, and `deg` for angles.
//! The unit must fit the kind (a length, a speed or an angle).
//!
//! **Kinds** and their fields (joints are standard names, see
//! [`crate::mocap::StandardJoint::name`]; `window_ms` is the §2 smoothing
//! window, 0 for none):
//!
//! | kind | fields | quantity |
//! |---|---|---|
//! | `plane` | `plane = [a, b, c]`, `point`, `origin` (default c) | unit((a−c)×(b−c))·(point−origin) |
//! | `nplane` | `normal = [from, to]`, `point`, `origin`, `abs` (default false) | unit(to−from)·(point−origin), or its absolute value |
//! | `angle` | `s1 = [head, tail]`, `s2 = [head, tail]` | angle between s1 and s2, degrees |
//! | `angle_to_vector` | `segment = [head, tail]`, `vector = [x, y, z]` | angle between the segment and a fixed direction |
//! | `move` | `plane`, `point`, `origin` (default c), `window_ms` | velocity of point−origin along the plane's normal |
//! | `nmove` | `normal`, `point`, `origin`, `window_ms` | velocity of point−origin along unit(to−from) |
//! | `fast` | `joints = [..]`, `window_ms` | the smallest speed among the joints |
//! | `touch` | `a = [j]` or `[j, k]`, `b = [..]` | distance between two joints/segments |
//! | `height_above_lowest` | `joint`, `exclude = [..]` (optional) | y(joint) − Ymin over the other joints |
//! | `y_extent` | `exclude` (optional) | Ymax − Ymin |
//! | `xz_diameter` | `joints` | largest XZ distance between the joints |
//!
//! The standard 39-feature set, `config/features/table1.toml`, is written in
//! this format.

use std::collections::HashMap;

use serde::Deserialize;

use super::{FeatureDef, FeatureSet, FeatureSetError};
use crate::features::generic::{JointSet, Part, Quantity, Vec3};
use crate::features::hysteresis::Test;
use crate::features::matrix::{MirrorPermutation, SubIndex};
use crate::features::units::Unit;
use crate::mocap::StandardJoint;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSet {
    name: Option<String>,
    description: Option<String>,
    #[serde(default)]
    feature: Vec<RawFeature>,
}

#[derive(Deserialize, Clone, Debug)]
#[serde(untagged)]
enum RawThreshold {
    One(f64),
    Range(Vec<f64>),
}

impl std::fmt::Display for RawThreshold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RawThreshold::One(v) => write!(f, "{v}"),
            RawThreshold::Range(v) => write!(f, "{v:?}"),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawFeature {
    id: i64,
    name: String,
    description: Option<String>,
    sub_index: String,
    mirror: Option<i64>,
    kind: String,
    test: String,
    on: RawThreshold,
    stay: RawThreshold,
    unit: String,
    // kind-specific fields
    plane: Option<Vec<String>>,
    normal: Option<Vec<String>>,
    point: Option<String>,
    origin: Option<String>,
    abs: Option<bool>,
    s1: Option<Vec<String>>,
    s2: Option<Vec<String>>,
    segment: Option<Vec<String>>,
    vector: Option<Vec<f64>>,
    joints: Option<Vec<String>>,
    joint: Option<String>,
    exclude: Option<Vec<String>>,
    a: Option<Vec<String>>,
    b: Option<Vec<String>>,
    window_ms: Option<f64>,
}

/// Pulls kind-specific fields out of a [`RawFeature`], remembering which were used.
struct Fields<'a> {
    raw: &'a RawFeature,
    id: u8,
    used: Vec<&'static str>,
}

impl Fields<'_> {
    fn missing(&self, field: &'static str) -> FeatureSetError {
        FeatureSetError::MissingField {
            feature: self.id,
            kind: self.raw.kind.clone(),
            field,
        }
    }

    fn joint_name(
        &self,
        field: &'static str,
        name: &str,
    ) -> Result<StandardJoint, FeatureSetError> {
        StandardJoint::from_name(name).ok_or_else(|| FeatureSetError::UnknownJoint {
            feature: self.id,
            field,
            name: name.to_string(),
        })
    }

    fn list(&mut self, field: &'static str) -> Option<&Vec<String>> {
        self.used.push(field);
        let r = self.raw;
        match field {
            "plane" => r.plane.as_ref(),
            "normal" => r.normal.as_ref(),
            "s1" => r.s1.as_ref(),
            "s2" => r.s2.as_ref(),
            "segment" => r.segment.as_ref(),
            "joints" => r.joints.as_ref(),
            "exclude" => r.exclude.as_ref(),
            "a" => r.a.as_ref(),
            "b" => r.b.as_ref(),
            _ => None,
        }
    }

    fn joints_exact<const N: usize>(
        &mut self,
        field: &'static str,
        expected: &'static str,
    ) -> Result<[StandardJoint; N], FeatureSetError> {
        let Some(list) = self.list(field).cloned() else {
            return Err(self.missing(field));
        };
        if list.len() != N {
            return Err(FeatureSetError::WrongJointCount {
                feature: self.id,
                field,
                expected,
                got: list.len(),
            });
        }
        let mut out = [StandardJoint::Root; N];
        for (o, name) in out.iter_mut().zip(&list) {
            *o = self.joint_name(field, name)?;
        }
        Ok(out)
    }

    fn joint_list(
        &mut self,
        field: &'static str,
        min: usize,
        max: usize,
        expected: &'static str,
        required: bool,
    ) -> Result<Vec<StandardJoint>, FeatureSetError> {
        let list = match self.list(field) {
            Some(l) => l.clone(),
            None if required => return Err(self.missing(field)),
            None => Vec::new(),
        };
        if list.len() < min || list.len() > max {
            return Err(FeatureSetError::WrongJointCount {
                feature: self.id,
                field,
                expected,
                got: list.len(),
            });
        }
        list.iter().map(|n| self.joint_name(field, n)).collect()
    }

    fn single(&mut self, field: &'static str) -> Result<Option<StandardJoint>, FeatureSetError> {
        self.used.push(field);
        let name = match field {
            "point" => self.raw.point.as_ref(),
            "origin" => self.raw.origin.as_ref(),
            "joint" => self.raw.joint.as_ref(),
            _ => None,
        };
        name.map(|n| self.joint_name(field, n)).transpose()
    }

    fn required(&mut self, field: &'static str) -> Result<StandardJoint, FeatureSetError> {
        self.single(field)?.ok_or_else(|| self.missing(field))
    }

    fn window_ms(&mut self) -> Result<f64, FeatureSetError> {
        self.used.push("window_ms");
        let w = self
            .raw
            .window_ms
            .ok_or_else(|| self.missing("window_ms"))?;
        if !w.is_finite() || w < 0.0 {
            return Err(FeatureSetError::InvalidNumber {
                feature: self.id,
                field: "window_ms",
                value: w.to_string(),
            });
        }
        Ok(w)
    }

    fn part(&mut self, field: &'static str) -> Result<Part, FeatureSetError> {
        let j = self.joint_list(field, 1, 2, "1 or 2", true)?;
        Ok(match j.as_slice() {
            [a] => Part::Joint(*a),
            [a, b] => Part::Segment(*a, *b),
            _ => unreachable!("length checked"),
        })
    }

    /// Errors on any kind-specific field that is set but was not used.
    fn check_unused(&self) -> Result<(), FeatureSetError> {
        let r = self.raw;
        let present: [(&'static str, bool); 15] = [
            ("plane", r.plane.is_some()),
            ("normal", r.normal.is_some()),
            ("point", r.point.is_some()),
            ("origin", r.origin.is_some()),
            ("abs", r.abs.is_some()),
            ("s1", r.s1.is_some()),
            ("s2", r.s2.is_some()),
            ("segment", r.segment.is_some()),
            ("vector", r.vector.is_some()),
            ("joints", r.joints.is_some()),
            ("joint", r.joint.is_some()),
            ("exclude", r.exclude.is_some()),
            ("a", r.a.is_some()),
            ("b", r.b.is_some()),
            ("window_ms", r.window_ms.is_some()),
        ];
        for (field, set) in present {
            if set && !self.used.contains(&field) {
                return Err(FeatureSetError::UnusedField {
                    feature: self.id,
                    kind: r.kind.clone(),
                    field,
                });
            }
        }
        Ok(())
    }
}

fn quantity(f: &mut Fields<'_>) -> Result<Quantity, FeatureSetError> {
    let kind = f.raw.kind.as_str();
    let q = match kind {
        "plane" | "move" => {
            let plane = f.joints_exact::<3>("plane", "3")?;
            let point = f.required("point")?;
            let origin = f.single("origin")?.unwrap_or(plane[2]);
            if kind == "plane" {
                Quantity::Plane {
                    plane,
                    point,
                    origin,
                }
            } else {
                let window_ms = f.window_ms()?;
                Quantity::Move {
                    plane,
                    point,
                    origin,
                    window_ms,
                }
            }
        }
        "nplane" | "nmove" => {
            let normal = f.joints_exact::<2>("normal", "2")?;
            let point = f.required("point")?;
            let origin = f.required("origin")?;
            if kind == "nplane" {
                f.used.push("abs");
                let abs = f.raw.abs.unwrap_or(false);
                Quantity::NormalPlane {
                    normal,
                    point,
                    origin,
                    abs,
                }
            } else {
                let window_ms = f.window_ms()?;
                Quantity::NormalMove {
                    normal,
                    point,
                    origin,
                    window_ms,
                }
            }
        }
        "angle" => Quantity::Angle {
            s1: f.joints_exact::<2>("s1", "2")?,
            s2: f.joints_exact::<2>("s2", "2")?,
        },
        "angle_to_vector" => {
            let segment = f.joints_exact::<2>("segment", "2")?;
            f.used.push("vector");
            let v = f.raw.vector.clone().ok_or_else(|| f.missing("vector"))?;
            let bad = || FeatureSetError::InvalidNumber {
                feature: f.id,
                field: "vector",
                value: format!("{v:?}"),
            };
            if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
                return Err(bad());
            }
            let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if n == 0.0 {
                return Err(bad());
            }
            let vector: Vec3 = [v[0] / n, v[1] / n, v[2] / n];
            Quantity::AngleToVector { segment, vector }
        }
        "fast" => Quantity::Fast {
            joints: f.joint_list("joints", 1, 22, "at least 1", true)?,
            window_ms: f.window_ms()?,
        },
        "touch" => Quantity::Touch {
            a: f.part("a")?,
            b: f.part("b")?,
        },
        "height_above_lowest" => Quantity::HeightAboveLowest {
            joint: f.required("joint")?,
            exclude: JointSet::of(&f.joint_list("exclude", 0, 21, "at most 21", false)?),
        },
        "y_extent" => Quantity::YExtent {
            exclude: JointSet::of(&f.joint_list("exclude", 0, 21, "at most 21", false)?),
        },
        "xz_diameter" => Quantity::XzDiameter {
            joints: f.joint_list("joints", 2, 22, "at least 2", true)?,
        },
        other => {
            return Err(FeatureSetError::UnknownKind {
                feature: f.id,
                kind: other.to_string(),
            })
        }
    };
    f.check_unused()?;
    Ok(q)
}

fn thresholds(raw: &RawFeature, id: u8) -> Result<(Test, Test), FeatureSetError> {
    let shape = |field: &'static str, expected: &'static str| FeatureSetError::ThresholdShape {
        feature: id,
        field,
        test: raw.test.clone(),
        expected,
    };
    let invalid = |field: &'static str, t: &RawThreshold| FeatureSetError::InvalidNumber {
        feature: id,
        field,
        value: t.to_string(),
    };
    let inverted = || FeatureSetError::InvertedHysteresis {
        feature: id,
        test: raw.test.clone(),
        on: raw.on.to_string(),
        stay: raw.stay.to_string(),
    };
    let number = |field: &'static str, t: &RawThreshold| match t {
        RawThreshold::One(v) if v.is_finite() => Ok(*v),
        RawThreshold::One(_) => Err(invalid(field, t)),
        RawThreshold::Range(_) => Err(shape(field, "a number")),
    };
    let range = |field: &'static str, t: &RawThreshold| match t {
        RawThreshold::Range(v) if v.len() == 2 => {
            if v[0].is_finite() && v[1].is_finite() && v[0] <= v[1] {
                Ok((v[0], v[1]))
            } else {
                Err(invalid(field, t))
            }
        }
        _ => Err(shape(field, "a range [lo, hi]")),
    };
    let (on, stay) = match raw.test.as_str() {
        "in" => {
            let (a, b) = range("on", &raw.on)?;
            let (c, d) = range("stay", &raw.stay)?;
            if c > a || d < b {
                return Err(inverted());
            }
            (Test::Within(a, b), Test::Within(c, d))
        }
        t @ (">" | ">=" | "<" | "<=") => {
            let on = number("on", &raw.on)?;
            let stay = number("stay", &raw.stay)?;
            let upward = t.starts_with('>');
            if (upward && on < stay) || (!upward && on > stay) {
                return Err(inverted());
            }
            match t {
                ">" => (Test::Gt(on), Test::Gt(stay)),
                ">=" => (Test::Ge(on), Test::Ge(stay)),
                "<" => (Test::Lt(on), Test::Lt(stay)),
                _ => (Test::Le(on), Test::Le(stay)),
            }
        }
        other => {
            return Err(FeatureSetError::UnknownTest {
                feature: id,
                test: other.to_string(),
            })
        }
    };
    Ok((on, stay))
}

fn feature(raw: &RawFeature, id: u8) -> Result<FeatureDef, FeatureSetError> {
    let sub_index =
        SubIndex::from_name(&raw.sub_index).ok_or_else(|| FeatureSetError::UnknownSubIndex {
            feature: id,
            name: raw.sub_index.clone(),
        })?;
    let mut fields = Fields {
        raw,
        id,
        used: Vec::new(),
    };
    let quantity = quantity(&mut fields)?;
    let unit = Unit::parse(&raw.unit).ok_or_else(|| FeatureSetError::UnknownUnit {
        feature: id,
        unit: raw.unit.clone(),
    })?;
    if unit.dimension() != quantity.dimension() {
        return Err(FeatureSetError::UnitMismatch {
            feature: id,
            unit: raw.unit.clone(),
            kind: raw.kind.clone(),
            dimension: quantity.dimension(),
        });
    }
    let (on, stay) = thresholds(raw, id)?;
    Ok(FeatureDef {
        id,
        name: raw.name.clone(),
        description: raw.description.clone().unwrap_or_default(),
        sub_index,
        mirror: id, // resolved by the caller
        kind: raw.kind.clone(),
        quantity,
        on,
        stay,
        unit,
    })
}

impl FeatureSet {
    /// Parses and validates a feature set in the TOML format of the module docs.
    /// Never panics on bad input; every problem is a [`FeatureSetError`].
    pub fn from_toml(text: &str) -> Result<FeatureSet, FeatureSetError> {
        let raw: RawSet = toml::from_str(text).map_err(|e| {
            FeatureSetError::Syntax(e.to_string().trim_end().replace('\n', " ").to_lowercase())
        })?;
        if raw.feature.is_empty() {
            return Err(FeatureSetError::Empty);
        }
        let mut features = Vec::with_capacity(raw.feature.len());
        let mut seen = HashMap::new();
        for rf in &raw.feature {
            if !(1..=64).contains(&rf.id) {
                return Err(FeatureSetError::IdOutOfRange { id: rf.id });
            }
            let id = rf.id as u8;
            if seen.insert(id, rf.mirror).is_some() {
                return Err(FeatureSetError::DuplicateId { id });
            }
            features.push(feature(rf, id)?);
        }
        // mirror partners: must exist and be mutual
        for (f, rf) in features.iter_mut().zip(&raw.feature) {
            let Some(partner) = rf.mirror else { continue };
            let p = u8::try_from(partner).ok().filter(|p| seen.contains_key(p));
            let Some(p) = p else {
                return Err(FeatureSetError::MirrorMissing {
                    feature: f.id,
                    partner,
                });
            };
            let back = seen[&p].unwrap_or(p as i64);
            if back != f.id as i64 {
                return Err(FeatureSetError::MirrorNotMutual {
                    feature: f.id,
                    partner: p,
                    back: back.clamp(0, 255) as u8,
                });
            }
            f.mirror = p;
        }
        features.sort_by_key(|f| f.id);
        let pairs: Vec<(u8, u8)> = features.iter().map(|f| (f.id, f.mirror)).collect();
        Ok(FeatureSet {
            name: raw.name.unwrap_or_default(),
            description: raw.description.unwrap_or_default(),
            features,
            mirror: MirrorPermutation::from_pairs(&pairs),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
        name = "tiny"
        [[feature]]
        id = 1
        name = "rhand_above_neck"
        sub_index = "upper"
        mirror = 2
        kind = "nplane"
        normal = ["chest", "neck"]
        point = "rwrist"
        origin = "neck"
        test = ">="
        on = 0.2
        stay = 0
        unit = "cl"

        [[feature]]
        id = 2
        name = "lhand_above_neck"
        sub_index = "upper"
        mirror = 1
        kind = "nplane"
        normal = ["chest", "neck"]
        point = "lwrist"
        origin = "neck"
        test = ">="
        on = 0.2
        stay = 0
        unit = "cl"
    "#;

    fn with(find: &str, replace: &str) -> Result<FeatureSet, FeatureSetError> {
        assert!(GOOD.contains(find), "{find}");
        FeatureSet::from_toml(&GOOD.replacen(find, replace, 1))
    }

    #[test]
    fn a_good_set_parses() {
        let s = FeatureSet::from_toml(GOOD).unwrap();
        assert_eq!(s.len(), 2);
        assert_eq!(s.mask(), 0b11);
        assert_eq!(s.mirror_permutation().apply(0b01), 0b10);
        assert_eq!(s.feature(1).unwrap().on, Test::Ge(0.2));
        assert_eq!(s.sub_index_mask(SubIndex::Upper), 0b11);
    }

    #[test]
    fn each_validation_error() {
        use FeatureSetError as E;
        type Case = (
            Result<FeatureSet, FeatureSetError>,
            fn(&FeatureSetError) -> bool,
        );
        let cases: Vec<Case> = vec![
            (
                with("\"rwrist\"", "\"rwirst\""),
                |e| matches!(e, E::UnknownJoint { name, .. } if name == "rwirst"),
            ),
            (
                with("\"cl\"", "\"furlong\""),
                |e| matches!(e, E::UnknownUnit { unit, .. } if unit == "furlong"),
            ),
            (with("\"cl\"", "\"deg\""), |e| {
                matches!(e, E::UnitMismatch { .. })
            }),
            (with("\"cl\"", "\"cl/s\""), |e| {
                matches!(e, E::UnitMismatch { .. })
            }),
            (with("on = 0.2", "on = -0.1"), |e| {
                matches!(e, E::InvertedHysteresis { feature: 1, .. })
            }),
            (with("id = 2", "id = 1"), |e| {
                matches!(e, E::DuplicateId { id: 1 })
            }),
            (with("id = 2", "id = 65"), |e| {
                matches!(e, E::IdOutOfRange { id: 65 })
            }),
            (with("\"nplane\"", "\"nplan\""), |e| {
                matches!(e, E::UnknownKind { .. })
            }),
            (with("\">=\"", "\"=>\""), |e| {
                matches!(e, E::UnknownTest { .. })
            }),
            (with("\"upper\"", "\"uper\""), |e| {
                matches!(e, E::UnknownSubIndex { .. })
            }),
            (with("point = \"rwrist\"", ""), |e| {
                matches!(e, E::MissingField { field: "point", .. })
            }),
            (
                with("point = \"rwrist\"", "point = \"rwrist\"\nwindow_ms = 100"),
                |e| {
                    matches!(
                        e,
                        E::UnusedField {
                            field: "window_ms",
                            ..
                        }
                    )
                },
            ),
            (with("[\"chest\", \"neck\"]", "[\"chest\"]"), |e| {
                matches!(e, E::WrongJointCount { got: 1, .. })
            }),
            (with("on = 0.2", "on = [0.2, 1]"), |e| {
                matches!(e, E::ThresholdShape { .. })
            }),
            (with("mirror = 2", "mirror = 7"), |e| {
                matches!(e, E::MirrorMissing { partner: 7, .. })
            }),
            (with("mirror = 1", "mirror = 2"), |e| {
                matches!(e, E::MirrorNotMutual { .. })
            }),
            (with("kind", "knid"), |e| matches!(e, E::Syntax(_))),
        ];
        for (i, (got, ok)) in cases.into_iter().enumerate() {
            let e = got.expect_err(&format!("case {i} should fail"));
            assert!(ok(&e), "case {i}: unexpected error {e:?}");
            let msg = e.to_string();
            assert!(!msg.ends_with('.'), "{msg}");
        }
        assert_eq!(FeatureSet::from_toml("name = \"x\"").unwrap_err(), E::Empty);
        assert_eq!(FeatureSet::from_toml("").unwrap_err(), E::Empty);
    }

    #[test]
    fn range_tests_and_messages() {
        let in_set = GOOD
            .replacen("kind = \"nplane\"\n        normal = [\"chest\", \"neck\"]\n        point = \"rwrist\"\n        origin = \"neck\"", "kind = \"angle\"\n        s1 = [\"rshoulder\", \"relbow\"]\n        s2 = [\"rwrist\", \"relbow\"]", 1)
            .replacen("test = \">=\"\n        on = 0.2\n        stay = 0\n        unit = \"cl\"", "test = \"in\"\n        on = [0, 110]\n        stay = [0, 120]\n        unit = \"deg\"", 1);
        let s = FeatureSet::from_toml(&in_set).unwrap();
        assert_eq!(s.feature(1).unwrap().on, Test::Within(0.0, 110.0));
        let bad = in_set.replacen("stay = [0, 120]", "stay = [0, 100]", 1);
        let e = FeatureSet::from_toml(&bad).unwrap_err();
        assert!(
            matches!(e, FeatureSetError::InvertedHysteresis { .. }),
            "{e:?}"
        );
        assert!(e.to_string().contains("[0.0, 100.0]"), "{e}");
        let bad = in_set.replacen("on = [0, 110]", "on = [120, 110]", 1);
        assert!(matches!(
            FeatureSet::from_toml(&bad),
            Err(FeatureSetError::InvalidNumber { .. })
        ));
        let e = with("\"rwrist\"", "\"rwirst\"").unwrap_err();
        assert_eq!(
            e.to_string(),
            "feature 1: unknown joint \"rwirst\" in `point`"
        );
    }
}
