//! Marker-to-joint maps: how the 22 standard joints are computed from the
//! labelled markers of a C3D file ([`crate::mocap::c3d::MarkerMotion`]).
//!
//! A map is data (TOML); the built-in ones are `config/markermaps/*.toml`:
//!
//! ```toml
//! name = "plug-in-gait"
//! unit = "mm"   # unit of the lengths below (m, cm, mm, in or metres per unit)
//! up = "z"      # the capture's vertical axis: x, y or z (relmo's is y)
//! [joints.lknee]
//! markers = ["LKNE"]        # the weighted mean of these markers …
//! weights = [1.0]           # … (optional, equal weights by default)
//! [[joints.lknee.offset]]   # … plus offsets, each along a direction:
//! cross = [["LHEE", "LTOE"], ["LANK", "LKNE"]]  # unit(A × B), A and B from→to
//! length = 57               # a length in `unit`, or
//! # fraction = 0.36          # a fraction of a distance:
//! # of = ["RASI", "LASI"]    # from→to (default: the `along` vector itself)
//! # along = ["RASI", "LASI"] # the other kind of direction: unit(to − from)
//! ```
//!
//! Each end of a direction or distance is one marker or a list of markers
//! (their mean). A joint is unknown in a frame when any marker its rule
//! names is missing; its position is then held from the nearest known frame
//! (zero when it is never known), and [`MarkerJoints::known`] says so.

use std::collections::BTreeMap;

use serde::Deserialize;

use super::c3d::MarkerMotion;
use super::jointmap::{OneOrMany, UnitSpec};
use super::{
    standard_names, unit_factor, Error, StandardJoint, StandardTrajectories, Trajectories,
};

/// A set of markers whose mean is a point.
type Set = Vec<String>;

/// An offset's direction.
#[derive(Debug, Clone, PartialEq)]
enum Dir {
    /// unit(mean(to) − mean(from)).
    Along(Set, Set),
    /// unit(A × B) of two from→to vectors.
    Cross([Set; 2], [Set; 2]),
}

/// An offset's magnitude.
#[derive(Debug, Clone, PartialEq)]
enum Mag {
    /// A length in the map's unit.
    Length(f64),
    /// A fraction of the distance between two sets (`None`: the `along`
    /// vector's own length).
    Fraction(f64, Option<[Set; 2]>),
}

#[derive(Debug, Clone, PartialEq)]
struct Offset {
    dir: Dir,
    mag: Mag,
}

/// One joint's rule.
#[derive(Debug, Clone, PartialEq)]
struct Rule {
    markers: Vec<(String, f64)>,
    offsets: Vec<Offset>,
}

/// A marker map: a rule for each of the 22 standard joints.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerMap {
    /// Name for messages and `--marker-map NAME`.
    pub name: String,
    /// Metres per unit of the map's lengths.
    pub metres_per_unit: f64,
    /// The capture's vertical axis (0 = x, 1 = y, 2 = z).
    pub up: usize,
    rules: Vec<Rule>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct MapFile {
    name: String,
    unit: UnitSpec,
    up: Option<String>,
    joints: BTreeMap<String, RuleFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RuleFile {
    markers: Vec<String>,
    weights: Option<Vec<f64>>,
    #[serde(default)]
    offset: Vec<OffsetFile>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct OffsetFile {
    along: Option<[OneOrMany; 2]>,
    cross: Option<[[OneOrMany; 2]; 2]>,
    length: Option<f64>,
    fraction: Option<f64>,
    of: Option<[OneOrMany; 2]>,
}

const PLUG_IN_GAIT: &str = include_str!("../../config/markermaps/plug-in-gait.toml");
const HDM05: &str = include_str!("../../config/markermaps/hdm05.toml");

impl MarkerMap {
    /// The built-in maps, in the order [`MarkerMap::guess`] prefers them on a tie.
    pub fn builtin() -> Vec<MarkerMap> {
        [("plug-in-gait.toml", PLUG_IN_GAIT), ("hdm05.toml", HDM05)]
            .iter()
            .map(|(f, t)| MarkerMap::parse(t, f).expect("built-in marker maps parse"))
            .collect()
    }

    /// The built-in maps' names (an upload's `marker_map` values).
    pub fn builtin_names() -> Vec<String> {
        MarkerMap::builtin().into_iter().map(|m| m.name).collect()
    }

    /// A built-in map by name (case-insensitive).
    pub fn by_name(name: &str) -> Option<MarkerMap> {
        MarkerMap::builtin()
            .into_iter()
            .find(|m| m.name.eq_ignore_ascii_case(name))
    }

    /// Parses a map from TOML; `file` names it in errors.
    pub fn parse(text: &str, file: &str) -> Result<MarkerMap, Error> {
        let err = |message: String| Error::JointMap {
            file: file.to_string(),
            message: format!("marker map: {message}"),
        };
        let f: MapFile = toml::from_str(text).map_err(|e| err(e.to_string()))?;
        let metres_per_unit = match f.unit {
            UnitSpec::Name(u) => {
                unit_factor(&u).ok_or_else(|| err(format!("unknown unit \"{u}\"")))?
            }
            UnitSpec::Factor(v) if v.is_finite() && v > 0.0 => v,
            UnitSpec::Factor(v) => return Err(err(format!("unit {v} is not a positive number"))),
        };
        let up = match f.up.as_deref().map(str::to_ascii_lowercase).as_deref() {
            None | Some("z") => 2,
            Some("y") => 1,
            Some("x") => 0,
            Some(o) => return Err(err(format!("up must be x, y or z, not \"{o}\""))),
        };
        let mut rules: Vec<Option<Rule>> = vec![None; StandardJoint::COUNT];
        for (name, r) in f.joints {
            let j = StandardJoint::from_name(&name)
                .ok_or_else(|| err(format!("\"{name}\" is not a standard joint")))?;
            if r.markers.is_empty() {
                return Err(err(format!("{name}: no markers")));
            }
            let weights = r.weights.unwrap_or_else(|| vec![1.0; r.markers.len()]);
            let sum: f64 = weights.iter().sum();
            if weights.len() != r.markers.len()
                || !(sum.is_finite() && sum > 0.0)
                || weights.iter().any(|w| !w.is_finite())
            {
                return Err(err(format!(
                    "{name}: weights must be finite, one per marker, with a positive sum"
                )));
            }
            let markers = r
                .markers
                .into_iter()
                .zip(weights.iter().map(|w| w / sum))
                .collect();
            let mut offsets = Vec::new();
            for o in r.offset {
                let dir = match (o.along, o.cross) {
                    (Some([a, b]), None) => Dir::Along(a.names(), b.names()),
                    (None, Some([[a, b], [c, d]])) => {
                        Dir::Cross([a.names(), b.names()], [c.names(), d.names()])
                    }
                    _ => {
                        return Err(err(format!(
                            "{name}: an offset needs exactly one of along and cross"
                        )))
                    }
                };
                let finite = |v: f64| {
                    if v.is_finite() {
                        Ok(v)
                    } else {
                        Err(err(format!("{name}: an offset is not finite")))
                    }
                };
                let mag = match (o.length, o.fraction) {
                    (Some(l), None) if o.of.is_none() => Mag::Length(finite(l)?),
                    (None, Some(f)) => {
                        let of = o.of.map(|[a, b]| [a.names(), b.names()]);
                        if of.is_none() && matches!(dir, Dir::Cross(..)) {
                            return Err(err(format!("{name}: a fraction along a cross product needs `of`")));
                        }
                        Mag::Fraction(finite(f)?, of)
                    }
                    _ => return Err(err(format!("{name}: an offset needs exactly one of length and fraction (with `of` only for a fraction)"))),
                };
                offsets.push(Offset { dir, mag });
            }
            rules[j.index()] = Some(Rule { markers, offsets });
        }
        let missing: Vec<&str> = StandardJoint::ALL
            .iter()
            .filter(|j| rules[j.index()].is_none())
            .map(|j| j.name())
            .collect();
        if !missing.is_empty() {
            return Err(err(format!("no rule for {}", missing.join(", "))));
        }
        Ok(MarkerMap {
            name: f.name,
            metres_per_unit,
            up,
            rules: rules.into_iter().flatten().collect(),
        })
    }

    /// Every marker label the map uses, sorted.
    pub fn markers(&self) -> Vec<&str> {
        let mut v: Vec<&str> = StandardJoint::ALL
            .iter()
            .flat_map(|&j| self.joint_markers(j))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The marker labels the rule of joint `j` uses, sorted: the joint is
    /// unknown in a frame where one of them is missing.
    pub fn joint_markers(&self, j: StandardJoint) -> Vec<&str> {
        let r = &self.rules[j.index()];
        let mut v: Vec<&str> = r.markers.iter().map(|(m, _)| m.as_str()).collect();
        for o in &r.offsets {
            let sets: Vec<&Set> = match (&o.dir, &o.mag) {
                (Dir::Along(a, b), Mag::Fraction(_, Some([c, d]))) => vec![a, b, c, d],
                (Dir::Along(a, b), _) => vec![a, b],
                (Dir::Cross([a, b], [c, d]), Mag::Fraction(_, Some([e, f]))) => {
                    vec![a, b, c, d, e, f]
                }
                (Dir::Cross([a, b], [c, d]), _) => vec![a, b, c, d],
            };
            v.extend(sets.into_iter().flatten().map(String::as_str));
        }
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The markers the map uses that `m` lacks.
    pub fn missing(&self, m: &MarkerMotion) -> Vec<String> {
        self.markers()
            .into_iter()
            .filter(|l| m.index_of(l).is_none())
            .map(str::to_string)
            .collect()
    }

    /// The built-in map that fits `m`: of those whose markers are all
    /// present, the one that uses the most; an error listing the missing
    /// markers of each when none fits.
    pub fn guess(m: &MarkerMotion, file: &str) -> Result<MarkerMap, Error> {
        let maps = MarkerMap::builtin();
        let mut best: Option<MarkerMap> = None;
        let mut report = Vec::new();
        for map in maps {
            let missing = map.missing(m);
            if missing.is_empty() {
                if best
                    .as_ref()
                    .is_none_or(|b| map.markers().len() > b.markers().len())
                {
                    best = Some(map);
                }
            } else {
                report.push((map.name, missing));
            }
        }
        best.ok_or_else(|| Error::MissingMarkers {
            file: file.to_string(),
            maps: report,
            guessed: true,
        })
    }

    /// The standard joints of `m`: for each frame each rule, in metres with
    /// y up. `metres_per_unit` is the coordinates' unit (the file's
    /// POINT:UNITS, or an override); an error names the markers `m` lacks.
    pub fn apply(
        &self,
        m: &MarkerMotion,
        metres_per_unit: f64,
        file: &str,
    ) -> Result<MarkerJoints, Error> {
        let missing = self.missing(m);
        if !missing.is_empty() {
            return Err(Error::MissingMarkers {
                file: file.to_string(),
                maps: vec![(self.name.clone(), missing)],
                guessed: false,
            });
        }
        let idx = |s: &Set| -> Vec<usize> { s.iter().filter_map(|l| m.index_of(l)).collect() };
        let length = self.metres_per_unit / metres_per_unit;
        let plans: Vec<Plan> = self
            .rules
            .iter()
            .map(|r| Plan {
                markers: r
                    .markers
                    .iter()
                    .filter_map(|(l, w)| Some((m.index_of(l)?, *w)))
                    .collect(),
                offsets: r
                    .offsets
                    .iter()
                    .map(|o| {
                        let dir = match &o.dir {
                            Dir::Along(a, b) => PDir::Along(idx(a), idx(b)),
                            Dir::Cross([a, b], [c, d]) => {
                                PDir::Cross([idx(a), idx(b)], [idx(c), idx(d)])
                            }
                        };
                        let mag = match &o.mag {
                            Mag::Length(l) => PMag::Length(l * length),
                            Mag::Fraction(f, None) => PMag::Fraction(*f, None),
                            Mag::Fraction(f, Some([a, b])) => {
                                PMag::Fraction(*f, Some([idx(a), idx(b)]))
                            }
                        };
                        (dir, mag)
                    })
                    .collect(),
            })
            .collect();
        let uses: Vec<Vec<usize>> = plans.iter().map(Plan::uses).collect();
        let n = m.n_frames();
        let mut tr = Trajectories::zeros(m.fps(), standard_names(), n);
        let mut known = vec![false; n * StandardJoint::COUNT];
        let scale = metres_per_unit;
        let up = self.up;
        let mut tracks: Vec<&mut [f32]> = tr.tracks_mut().collect();
        for t in 0..n {
            let (pts, valid) = m.frame(t);
            for (j, plan) in plans.iter().enumerate() {
                if !uses[j].iter().all(|&k| valid[k]) {
                    continue;
                }
                known[t * StandardJoint::COUNT + j] = true;
                let q = to_y_up(plan.point(pts), scale, up);
                for a in 0..3 {
                    tracks[j * 3 + a][t] = q[a] as f32;
                }
            }
        }
        hold_unknown(&mut tracks, &known, StandardJoint::COUNT);
        drop(tracks);
        Ok(MarkerJoints {
            map: self.name.clone(),
            trajectories: StandardTrajectories::new(tr).expect("standard names in order"),
            known,
            filled: 0,
        })
    }
}

impl MarkerMap {
    /// Every marker of `m` under its label, in metres with y up as
    /// [`MarkerMap::apply`] turns the joints (the map's vertical axis), and
    /// a present bit per frame and marker (`t * n_markers + k`). A missing
    /// sample holds the nearest present one before it, else after.
    pub fn marker_trajectories(
        &self,
        m: &MarkerMotion,
        metres_per_unit: f64,
    ) -> (Trajectories, Vec<bool>) {
        let (n, k) = (m.n_frames(), m.n_markers());
        let mut tr = Trajectories::zeros(m.fps(), m.labels().to_vec(), n);
        let mut present = vec![false; n * k];
        let mut tracks: Vec<&mut [f32]> = tr.tracks_mut().collect();
        for t in 0..n {
            let (pts, valid) = m.frame(t);
            for j in 0..k {
                if !valid[j] {
                    continue;
                }
                present[t * k + j] = true;
                let p = pts[j];
                let q = to_y_up(
                    [p[0] as f64, p[1] as f64, p[2] as f64],
                    metres_per_unit,
                    self.up,
                );
                for a in 0..3 {
                    tracks[j * 3 + a][t] = q[a] as f32;
                }
            }
        }
        hold_unknown(&mut tracks, &present, k);
        drop(tracks);
        (tr, present)
    }
}

/// A point in file units to metres with y up (`up`: the file's vertical axis).
#[inline]
fn to_y_up(p: [f64; 3], scale: f64, up: usize) -> [f64; 3] {
    let p = [p[0] * scale, p[1] * scale, p[2] * scale];
    match up {
        2 => [p[0], p[2], -p[1]],
        0 => [-p[1], p[0], p[2]],
        _ => p,
    }
}

/// Unknown samples (`known[t * points + j]` false) of each point's three
/// `tracks` hold the nearest known frame before, else after.
fn hold_unknown(tracks: &mut [&mut [f32]], known: &[bool], points: usize) {
    let n = known.len().checked_div(points).unwrap_or(0);
    for j in 0..points {
        let k = |t: usize| known[t * points + j];
        let Some(first) = (0..n).find(|&t| k(t)) else {
            continue;
        };
        for a in 0..3 {
            let track = &mut tracks[j * 3 + a];
            let mut last = track[first];
            for t in 0..n {
                if k(t) {
                    last = track[t];
                } else {
                    track[t] = last;
                }
            }
        }
    }
}

/// A rule resolved to marker indices.
struct Plan {
    markers: Vec<(usize, f64)>,
    offsets: Vec<(PDir, PMag)>,
}

enum PDir {
    Along(Vec<usize>, Vec<usize>),
    Cross([Vec<usize>; 2], [Vec<usize>; 2]),
}

enum PMag {
    Length(f64),
    Fraction(f64, Option<[Vec<usize>; 2]>),
}

fn mean(pts: &[[f32; 3]], s: &[usize]) -> [f64; 3] {
    let mut p = [0.0; 3];
    for &k in s {
        for a in 0..3 {
            p[a] += pts[k][a] as f64;
        }
    }
    let n = s.len().max(1) as f64;
    p.map(|v| v / n)
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

impl Plan {
    fn uses(&self) -> Vec<usize> {
        let mut v: Vec<usize> = self.markers.iter().map(|(k, _)| *k).collect();
        for (d, m) in &self.offsets {
            match d {
                PDir::Along(a, b) => v.extend(a.iter().chain(b)),
                PDir::Cross([a, b], [c, e]) => v.extend(a.iter().chain(b).chain(c).chain(e)),
            }
            if let PMag::Fraction(_, Some([a, b])) = m {
                v.extend(a.iter().chain(b));
            }
        }
        v.sort_unstable();
        v.dedup();
        v
    }

    /// The rule's point in file units (every marker it uses is valid).
    #[inline]
    fn point(&self, pts: &[[f32; 3]]) -> [f64; 3] {
        let mut p = [0.0; 3];
        for &(k, w) in &self.markers {
            for a in 0..3 {
                p[a] += pts[k][a] as f64 * w;
            }
        }
        for (d, m) in &self.offsets {
            let v = match d {
                PDir::Along(a, b) => sub(mean(pts, b), mean(pts, a)),
                PDir::Cross([a, b], [c, e]) => cross(
                    sub(mean(pts, b), mean(pts, a)),
                    sub(mean(pts, e), mean(pts, c)),
                ),
            };
            let len = norm(v);
            // A degenerate direction (coincident markers) adds nothing.
            if !(len > 0.0 && len.is_finite()) {
                continue;
            }
            let size = match m {
                PMag::Length(l) => *l,
                PMag::Fraction(f, None) => f * len,
                PMag::Fraction(f, Some([a, b])) => f * norm(sub(mean(pts, b), mean(pts, a))),
            };
            for a in 0..3 {
                p[a] += v[a] / len * size;
            }
        }
        p
    }
}

/// The standard joints computed from markers, with a known bit per frame
/// and joint.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkerJoints {
    /// The map's name.
    pub map: String,
    /// Positions in metres, y up; unknown samples hold the nearest known one.
    pub trajectories: StandardTrajectories,
    /// `known[t * 22 + j]`: joint `j` (in [`StandardJoint::ALL`] order) was
    /// computed from markers present at frame `t`.
    pub known: Vec<bool>,
    /// Marker samples filled by interpolation before mapping.
    pub filled: usize,
}

impl MarkerJoints {
    /// Whether joint `j` is known at frame `t`.
    pub fn is_known(&self, t: usize, j: StandardJoint) -> bool {
        self.known[t * StandardJoint::COUNT + j.index()]
    }

    /// Number of (frame, joint) samples that are unknown.
    pub fn n_unknown(&self) -> usize {
        self.known.iter().filter(|k| !**k).count()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_maps_parse_and_cover_every_joint() {
        let maps = MarkerMap::builtin();
        assert_eq!(maps.len(), 2);
        assert!(MarkerMap::by_name("Plug-in-Gait").is_some());
        assert!(MarkerMap::by_name("hdm05").is_some());
        for m in maps {
            assert_eq!(m.rules.len(), 22, "{}", m.name);
            assert!(!m.markers().is_empty());
        }
    }

    #[test]
    fn rules_are_means_plus_offsets() {
        let text = r#"
name = "t"
unit = "mm"
up = "y"
[joints.root]
markers = ["A", "B"]
weights = [3, 1]
[[joints.root.offset]]
along = ["A", "B"]
length = 10
[[joints.root.offset]]
cross = [["A", "B"], ["A", "C"]]
fraction = 0.5
of = ["A", ["B", "C"]]
"#;
        let mut text = text.to_string();
        for j in &StandardJoint::ALL[1..] {
            text += &format!("[joints.{}]\nmarkers = [\"A\"]\n", j.name());
        }
        let map = MarkerMap::parse(&text, "t.toml").unwrap();
        let mut m = MarkerMotion::new(100.0, vec!["A".into(), "B".into(), "C".into()], "mm", 2);
        m.set(0, 0, Some([0.0, 0.0, 0.0]));
        m.set(0, 1, Some([100.0, 0.0, 0.0]));
        m.set(0, 2, Some([0.0, 100.0, 0.0]));
        m.set(1, 0, Some([0.0, 0.0, 0.0]));
        let j = map.apply(&m, 0.001, "t.c3d").unwrap();
        // 0.75·A + 0.25·B = (25, 0, 0); + 10 along x; + 0.5·|A→mean(B,C)| = 35.36 along z.
        let p = j.trajectories.get(0, StandardJoint::Root);
        let want = [0.035, 0.0, 0.5 * (50f64.powi(2) * 2.0).sqrt() / 1000.0];
        for a in 0..3 {
            assert!((p[a] as f64 - want[a]).abs() < 1e-6, "{p:?}");
        }
        assert!(j.is_known(0, StandardJoint::Root));
        // Frame 1 lacks B and C: root unknown (held), lhip (A only) known.
        assert!(!j.is_known(1, StandardJoint::Root));
        assert!(j.is_known(1, StandardJoint::LHip));
        assert_eq!(j.trajectories.get(1, StandardJoint::Root), p);
        assert_eq!(j.n_unknown(), 1);
    }

    #[test]
    fn no_fitting_map_lists_what_each_lacks() {
        let m = MarkerMotion::new(100.0, vec!["LASI".into()], "mm", 1);
        let e = MarkerMap::guess(&m, "x.c3d").unwrap_err().to_string();
        assert!(e.starts_with("x.c3d: no built-in marker map fits"), "{e}");
        assert!(
            e.contains("plug-in-gait lacks") && e.contains("hdm05 lacks"),
            "{e}"
        );
        assert!(e.contains("RASI"), "{e}");
    }
}
