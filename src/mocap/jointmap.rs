//! Joint maps: which point of a skeleton each standard joint is.
//!
//! ASF skeletons use the bone end points of algorithms.md §1.1, matched by
//! CMU bone name ([`JointMap::asf`]). BVH skeletons need a map from standard
//! names to joint names: built in for the Bandai Namco skeletons of the
//! shared corpus and for two common exporters, or supplied by the user as
//! TOML or JSON:
//!
//! ```toml
//! name = "my-exporter"     # optional, for messages
//! unit = "cm"              # optional: m, cm, mm, in, or metres per unit as a number
//! [joints]
//! root = "Hips"
//! lhip = "LeftUpLeg"
//! ltoes = ["LeftToe_End", "LeftToeBase"]   # candidates, first present wins
//! # … all 22 standard names: root lhip rhip lknee rknee lankle rankle ltoes
//! # rtoes belly chest neck head headtop lshoulder rshoulder lelbow relbow
//! # lwrist rwrist lfingers rfingers
//! ```
//!
//! Names match ASCII case-insensitively and ignore a namespace prefix such as
//! `mixamorig:`. End Sites are called `<parent>_end`.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::skeleton::{Skeleton, SkeletonFormat};
use super::{Error, StandardJoint};

/// Candidate point names for each standard joint.
#[derive(Debug, Clone, PartialEq)]
pub struct JointMap {
    /// Name for messages.
    pub name: String,
    /// Metres per file unit, if the map states it.
    pub metres_per_unit: Option<f64>,
    /// Candidate names per standard joint, in [`StandardJoint::ALL`] order.
    pub candidates: Vec<Vec<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    name: Option<String>,
    unit: Option<UnitSpec>,
    joints: BTreeMap<String, OneOrMany>,
}

/// A unit in a map file: a name or metres per unit (also [`super::MarkerMap`]'s).
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum UnitSpec {
    Name(String),
    Factor(f64),
}

/// One name or a list of names (also [`super::MarkerMap`]'s).
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum OneOrMany {
    One(String),
    Many(Vec<String>),
}

impl OneOrMany {
    /// The names, in order.
    pub(super) fn names(self) -> Vec<String> {
        match self {
            OneOrMany::One(s) => vec![s],
            OneOrMany::Many(v) => v,
        }
    }
}

/// The 1-based line where `key` first appears in `text` (1 when it cannot
/// be found as written, e.g. a JSON key spelt with escapes).
fn key_line(text: &str, key: &str) -> usize {
    if key.is_empty() {
        return 1;
    }
    text.lines()
        .position(|l| l.contains(key))
        .map_or(1, |i| i + 1)
}

/// Metres per unit for a unit name (`m`, `cm`, `mm`, `in`, `ft`).
pub fn unit_factor(unit: &str) -> Option<f64> {
    Some(match unit.to_ascii_lowercase().as_str() {
        "m" | "metre" | "metres" | "meter" | "meters" => 1.0,
        "dm" => 0.1,
        "cm" | "centimetre" | "centimetres" | "centimeter" | "centimeters" => 0.01,
        "mm" | "millimetre" | "millimetres" | "millimeter" | "millimeters" => 0.001,
        "in" | "inch" | "inches" => 0.0254,
        "ft" | "foot" | "feet" => 0.3048,
        _ => return None,
    })
}

fn strip_namespace(name: &str) -> &str {
    name.rsplit(':').next().unwrap_or(name)
}

impl JointMap {
    fn from_table(name: &str, table: &[(StandardJoint, &[&str])]) -> JointMap {
        let mut candidates = vec![Vec::new(); StandardJoint::COUNT];
        for (j, names) in table {
            candidates[j.index()] = names.iter().map(|s| s.to_string()).collect();
        }
        JointMap {
            name: name.to_string(),
            metres_per_unit: None,
            candidates,
        }
    }

    /// The ASF map of algorithms.md §1.1: each standard joint is the end
    /// point of a CMU/HDM05 bone (`root` is the root position).
    pub fn asf() -> JointMap {
        use StandardJoint::*;
        JointMap::from_table(
            "asf",
            &[
                (Root, &["root"]),
                (LHip, &["lhipjoint"]),
                (RHip, &["rhipjoint"]),
                (LKnee, &["lfemur"]),
                (RKnee, &["rfemur"]),
                (LAnkle, &["ltibia"]),
                (RAnkle, &["rtibia"]),
                (LToes, &["ltoes"]),
                (RToes, &["rtoes"]),
                (Belly, &["lowerback"]),
                (Chest, &["upperback"]),
                (Neck, &["thorax"]),
                (Head, &["upperneck"]),
                (HeadTop, &["head"]),
                (LShoulder, &["lclavicle"]),
                (RShoulder, &["rclavicle"]),
                (LElbow, &["lhumerus"]),
                (RElbow, &["rhumerus"]),
                (LWrist, &["lwrist"]),
                (RWrist, &["rwrist"]),
                (LFingers, &["lfingers"]),
                (RFingers, &["rfingers"]),
            ],
        )
    }

    /// The built-in BVH maps, tried in this order when the user gives none.
    ///
    /// - `bandai-namco`: the Bandai Namco Research Motion Dataset 1 and 2
    ///   skeletons (`Hips`, `UpperLeg_L`, `Toes_L` …; toes, head top and
    ///   fingers are the zero-length End Sites, correction 2).
    /// - `cmu-bvh`: the widespread BVH conversion of the CMU database
    ///   (`LHipJoint`, `LeftUpLeg`, `LeftFingerBase` …), mapped so that each
    ///   point is the same bone end as in the ASF map.
    /// - `mixamo`: Mixamo / many game rigs (`Hips`, `LeftUpLeg`, `Spine2`,
    ///   `HeadTop_End` …, namespace prefixes ignored).
    pub fn builtin_bvh() -> Vec<JointMap> {
        use StandardJoint::*;
        vec![
            JointMap::from_table(
                "bandai-namco",
                &[
                    (Root, &["Hips"]),
                    (LHip, &["UpperLeg_L"]),
                    (RHip, &["UpperLeg_R"]),
                    (LKnee, &["LowerLeg_L"]),
                    (RKnee, &["LowerLeg_R"]),
                    (LAnkle, &["Foot_L"]),
                    (RAnkle, &["Foot_R"]),
                    (LToes, &["Toes_L_end", "Toes_L"]),
                    (RToes, &["Toes_R_end", "Toes_R"]),
                    (Belly, &["Spine"]),
                    (Chest, &["Chest"]),
                    (Neck, &["Neck"]),
                    (Head, &["Head"]),
                    (HeadTop, &["Head_end"]),
                    (LShoulder, &["UpperArm_L"]),
                    (RShoulder, &["UpperArm_R"]),
                    (LElbow, &["LowerArm_L"]),
                    (RElbow, &["LowerArm_R"]),
                    (LWrist, &["Hand_L"]),
                    (RWrist, &["Hand_R"]),
                    (LFingers, &["Hand_L_end"]),
                    (RFingers, &["Hand_R_end"]),
                ],
            ),
            JointMap::from_table(
                "cmu-bvh",
                &[
                    (Root, &["Hips"]),
                    (LHip, &["LeftUpLeg"]),
                    (RHip, &["RightUpLeg"]),
                    (LKnee, &["LeftLeg"]),
                    (RKnee, &["RightLeg"]),
                    (LAnkle, &["LeftFoot"]),
                    (RAnkle, &["RightFoot"]),
                    (LToes, &["LeftToeBase_end"]),
                    (RToes, &["RightToeBase_end"]),
                    (Belly, &["Spine"]),
                    (Chest, &["Spine1"]),
                    (Neck, &["Neck"]),
                    (Head, &["Head"]),
                    (HeadTop, &["Head_end"]),
                    (LShoulder, &["LeftArm"]),
                    (RShoulder, &["RightArm"]),
                    (LElbow, &["LeftForeArm"]),
                    (RElbow, &["RightForeArm"]),
                    (LWrist, &["LeftFingerBase"]),
                    (RWrist, &["RightFingerBase"]),
                    (
                        LFingers,
                        &["LeftHandIndex1_end", "LFingers_end", "LeftHandIndex1"],
                    ),
                    (
                        RFingers,
                        &["RightHandIndex1_end", "RFingers_end", "RightHandIndex1"],
                    ),
                ],
            ),
            JointMap::from_table(
                "mixamo",
                &[
                    (Root, &["Hips"]),
                    (LHip, &["LeftUpLeg"]),
                    (RHip, &["RightUpLeg"]),
                    (LKnee, &["LeftLeg"]),
                    (RKnee, &["RightLeg"]),
                    (LAnkle, &["LeftFoot"]),
                    (RAnkle, &["RightFoot"]),
                    (LToes, &["LeftToe_End", "LeftToeBase_end", "LeftToeBase"]),
                    (RToes, &["RightToe_End", "RightToeBase_end", "RightToeBase"]),
                    (Belly, &["Spine"]),
                    (Chest, &["Spine2", "Spine1", "Chest"]),
                    (Neck, &["Neck"]),
                    (Head, &["Head"]),
                    (HeadTop, &["HeadTop_End", "Head_end"]),
                    (LShoulder, &["LeftArm"]),
                    (RShoulder, &["RightArm"]),
                    (LElbow, &["LeftForeArm"]),
                    (RElbow, &["RightForeArm"]),
                    (LWrist, &["LeftHand"]),
                    (RWrist, &["RightHand"]),
                    (
                        LFingers,
                        &["LeftHandMiddle1", "LeftHandIndex1", "LeftHand_end"],
                    ),
                    (
                        RFingers,
                        &["RightHandMiddle1", "RightHandIndex1", "RightHand_end"],
                    ),
                ],
            ),
        ]
    }

    /// Reads a user joint map, TOML or JSON (a JSON file starts with `{`).
    pub fn parse(text: &str, file: &str) -> Result<JointMap, Error> {
        let err = |message: String| Error::JointMap {
            file: file.to_string(),
            message,
        };
        let raw: MapFile = if text.trim_start().starts_with('{') {
            serde_json::from_str(text).map_err(|e| err(e.to_string()))?
        } else {
            toml::from_str(text).map_err(|e| err(e.to_string().trim_end().to_string()))?
        };
        // Serde's errors say where; ours name the line of the key.
        let at =
            |key: &str, message: String| err(format!("line {}: {message}", key_line(text, key)));
        let metres_per_unit = match raw.unit {
            None => None,
            Some(UnitSpec::Factor(f)) if f.is_finite() && f > 0.0 => Some(f),
            Some(UnitSpec::Factor(f)) => {
                return Err(at(
                    "unit",
                    format!("unit factor {f} is not a positive number"),
                ))
            }
            Some(UnitSpec::Name(n)) => Some(unit_factor(&n).ok_or_else(|| {
                at(
                    "unit",
                    format!("unknown unit \"{n}\" (expected m, cm, mm, in, ft or a number)"),
                )
            })?),
        };
        let mut candidates = vec![Vec::new(); StandardJoint::COUNT];
        for (k, v) in raw.joints {
            let j = StandardJoint::from_name(&k).ok_or_else(|| {
                at(
                    &k,
                    format!(
                        "unknown standard joint \"{k}\" (expected one of {})",
                        StandardJoint::ALL.map(|j| j.name()).join(", ")
                    ),
                )
            })?;
            let names = v.names();
            if names.is_empty() || names.iter().any(|n| n.trim().is_empty()) {
                return Err(at(&k, format!("standard joint \"{k}\" has an empty name")));
            }
            candidates[j.index()] = names;
        }
        Ok(JointMap {
            name: raw.name.unwrap_or_else(|| file.to_string()),
            metres_per_unit,
            candidates,
        })
    }

    /// Point index of each standard joint in `skel`, or the names that are missing.
    pub fn resolve(
        &self,
        skel: &Skeleton,
    ) -> Result<[usize; StandardJoint::COUNT], Vec<StandardJoint>> {
        let mut out = [0usize; StandardJoint::COUNT];
        let mut missing = Vec::new();
        for j in StandardJoint::ALL {
            let found = self.candidates[j.index()].iter().find_map(|cand| {
                let want = strip_namespace(cand);
                skel.joints
                    .iter()
                    .position(|p| strip_namespace(&p.name).eq_ignore_ascii_case(want))
            });
            match found {
                Some(i) => out[j.index()] = i,
                None => missing.push(j),
            }
        }
        if missing.is_empty() {
            Ok(out)
        } else {
            Err(missing)
        }
    }
}

/// Resolves the standard joints of `skel`: with `user` if given, else the
/// ASF map or the first built-in BVH map that covers every joint. The error
/// names the missing joints of the closest map.
pub fn resolve_standard(
    skel: &Skeleton,
    user: Option<&JointMap>,
) -> Result<([usize; StandardJoint::COUNT], String), Error> {
    let maps = match (user, skel.format) {
        (Some(m), _) => vec![m.clone()],
        (None, SkeletonFormat::Asf) => vec![JointMap::asf()],
        (None, SkeletonFormat::Bvh) => JointMap::builtin_bvh(),
    };
    let mut best: Option<(String, Vec<StandardJoint>)> = None;
    for m in &maps {
        match m.resolve(skel) {
            Ok(idx) => return Ok((idx, m.name.clone())),
            Err(missing) => {
                if best.as_ref().is_none_or(|(_, b)| missing.len() < b.len()) {
                    best = Some((m.name.clone(), missing));
                }
            }
        }
    }
    let (map, missing) = best.expect("at least one map");
    Err(Error::MissingJoints {
        file: skel.name.clone(),
        map,
        missing: missing
            .iter()
            .map(|j| j.name())
            .collect::<Vec<_>>()
            .join(", "),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_toml_and_json_maps_with_candidates_and_units() {
        let t = JointMap::parse(
            "name = \"x\"\nunit = \"cm\"\n[joints]\nroot = \"Hips\"\nltoes = [\"A\", \"B\"]\n",
            "m.toml",
        )
        .unwrap();
        assert_eq!(t.name, "x");
        assert_eq!(t.metres_per_unit, Some(0.01));
        assert_eq!(t.candidates[StandardJoint::LToes.index()], vec!["A", "B"]);
        let j = JointMap::parse(r#"{"unit": 0.5, "joints": {"Root": "Hips"}}"#, "m.json").unwrap();
        assert_eq!(j.metres_per_unit, Some(0.5));
        assert_eq!(j.candidates[0], vec!["Hips"]);
    }

    #[test]
    fn rejects_unknown_joints_and_units() {
        let e = JointMap::parse("[joints]\nknee = \"K\"\n", "m.toml").unwrap_err();
        assert!(
            e.to_string()
                .starts_with("m.toml: joint map: line 2: unknown standard joint \"knee\""),
            "{e}"
        );
        let e = JointMap::parse("unit = \"furlong\"\n[joints]\n", "m.toml").unwrap_err();
        assert!(e.to_string().contains("unknown unit \"furlong\""), "{e}");
        let e = JointMap::parse("[joints]\nroot = []\n", "m.toml").unwrap_err();
        assert!(e.to_string().contains("empty"), "{e}");
    }
}
