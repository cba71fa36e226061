//! Acclaim ASF skeletons (algorithms.md §9.1).
//!
//! Reads `:units` (`length` scale, `angle deg|rad`), `:root` (`order`,
//! `axis`, `position`, `orientation`), `:bonedata` (`direction`, `length`,
//! `axis` with its order, `dof` subsets of `rx ry rz tx ty tz l`, `limits`
//! on one or several lines) and `:hierarchy`. Other sections (`:version`,
//! `:documentation`, `:skin`) are skipped; unknown keywords inside a bone are
//! skipped with a warning. Names are matched case-insensitively.
//!
//! Units: a file length ÷ the `length` scale is inches (CMU), so
//! metres per unit = 0.0254 / length.

use glam::{DMat3, DVec3};

use super::error::{Ctx, ErrorKind, ParseError, Warning};
use super::skeleton::{AngleUnit, Axis, Channel, Joint, Skeleton, SkeletonFormat};
use super::text::{name, numbers, show, trim, Lines, Tokens};
use super::{Limits, Parsed};

#[derive(Debug, Clone, Copy, PartialEq)]
enum Section {
    None,
    Units,
    Root,
    Bonedata,
    Hierarchy,
    Skipped,
}

#[derive(Debug, Default)]
struct BoneDef {
    line: usize,
    name: Option<String>,
    direction: Option<DVec3>,
    length: Option<f64>,
    axis: Option<([f64; 3], Vec<Axis>)>,
    dof: Vec<Channel>,
    limits: Vec<(f64, f64)>,
}

fn axis_letter(b: u8) -> Option<Axis> {
    match b.to_ascii_uppercase() {
        b'X' => Some(Axis::X),
        b'Y' => Some(Axis::Y),
        b'Z' => Some(Axis::Z),
        _ => None,
    }
}

/// Parses an axis order such as `XYZ` (application order, first letter first).
fn axis_order(ctx: &Ctx<'_>, line: usize, tok: &[u8]) -> Result<Vec<Axis>, ParseError> {
    let order: Option<Vec<Axis>> = tok.iter().map(|&b| axis_letter(b)).collect();
    match order {
        Some(o) if o.len() == 3 && o[0] != o[1] && o[1] != o[2] && o[0] != o[2] => Ok(o),
        _ => Err(ctx.expected(
            line,
            "an axis order such as XYZ",
            format!("\"{}\"", show(tok)),
        )),
    }
}

/// C = R(last)·…·R(first) for angles `angles[axis]` applied in `order`.
fn compose(order: &[Axis], angles: [f64; 3], to_rad: f64) -> DMat3 {
    let mut m = DMat3::IDENTITY;
    for &a in order {
        m = a.mat(angles[a.index()] * to_rad) * m;
    }
    m
}

fn dof_channel(tok: &[u8]) -> Option<Channel> {
    let t = tok.to_ascii_lowercase();
    Some(match t.as_slice() {
        b"rx" => Channel::Rotation(Axis::X),
        b"ry" => Channel::Rotation(Axis::Y),
        b"rz" => Channel::Rotation(Axis::Z),
        b"tx" => Channel::Translation(Axis::X),
        b"ty" => Channel::Translation(Axis::Y),
        b"tz" => Channel::Translation(Axis::Z),
        b"l" => Channel::Length,
        _ => return None,
    })
}

/// Reads `(min max)` pairs from limit tokens; `inf` is allowed here.
fn push_limits(
    ctx: &Ctx<'_>,
    line: usize,
    toks: Tokens<'_>,
    out: &mut Vec<(f64, f64)>,
    pending: &mut Option<f64>,
) -> Result<(), ParseError> {
    for tok in toks {
        for part in tok
            .split(|&b| b == b'(' || b == b')')
            .filter(|p| !p.is_empty())
        {
            let v = super::text::parse_f64(part)
                .filter(|v| !v.is_nan())
                .ok_or_else(|| {
                    ctx.err(
                        line,
                        ErrorKind::InvalidNumber {
                            token: show(part),
                            expected: "a limit such as (-160.0 20.0)",
                        },
                    )
                })?;
            match pending.take() {
                None => *pending = Some(v),
                Some(lo) => out.push((lo, v)),
            }
        }
    }
    Ok(())
}

/// Parses an ASF skeleton from bytes. `file` names the input in messages.
/// Checks the default [`Limits`].
pub fn parse_asf(bytes: &[u8], file: &str) -> Result<Parsed<Skeleton>, ParseError> {
    parse_asf_with(bytes, file, &Limits::default())
}

/// [`parse_asf`] checking `limits`: the number of bones (the root counts
/// as a joint) as each `begin` opens one, and the depth of the `:hierarchy`.
pub fn parse_asf_with(
    bytes: &[u8],
    file: &str,
    limits: &Limits,
) -> Result<Parsed<Skeleton>, ParseError> {
    let ctx = Ctx { file };
    let mut warnings: Vec<Warning> = Vec::new();
    let mut section = Section::None;
    let mut skel_name: Option<String> = None;
    let mut length_scale = 1.0f64;
    let mut angle_unit = AngleUnit::Degrees;
    let mut root_order: Option<Vec<Channel>> = None;
    let mut root_axis: Vec<Axis> = vec![Axis::X, Axis::Y, Axis::Z];
    let mut root_position = [0.0; 3];
    let mut root_orientation = [0.0; 3];
    let mut bones: Vec<BoneDef> = Vec::new();
    let mut current: Option<BoneDef> = None;
    let mut in_limits = false;
    let mut pending_limit: Option<f64> = None;
    let mut edges: Vec<(usize, Vec<u8>, Vec<Vec<u8>>)> = Vec::new();
    let mut hierarchy_open = false;
    let mut saw_bonedata = false;
    let mut saw_hierarchy = false;
    let mut hierarchy_line = 0;
    let mut last_line = 1;

    for (ln, raw) in Lines::new(bytes) {
        last_line = ln;
        let line = trim(raw);
        if line.is_empty() || line[0] == b'#' {
            continue;
        }
        if line[0] == b':' {
            if let Some(b) = current.take() {
                return Err(ctx.expected(
                    b.line,
                    "\"end\" closing the bone",
                    format!("section \"{}\"", show(line)),
                ));
            }
            let mut toks = Tokens::new(&line[1..]);
            let kw = toks.next().unwrap_or(b"").to_ascii_lowercase();
            section = match kw.as_slice() {
                b"units" => Section::Units,
                b"root" => Section::Root,
                b"bonedata" => {
                    saw_bonedata = true;
                    Section::Bonedata
                }
                b"hierarchy" => {
                    saw_hierarchy = true;
                    hierarchy_line = ln;
                    Section::Hierarchy
                }
                b"name" => {
                    let rest: Vec<String> = toks.map(name).collect();
                    if !rest.is_empty() {
                        skel_name = Some(rest.join(" "));
                    }
                    Section::Skipped
                }
                _ => Section::Skipped,
            };
            continue;
        }
        let mut toks = Tokens::new(line);
        let Some(first) = toks.next() else { continue };
        let key = first.to_ascii_lowercase();
        match section {
            Section::None | Section::Skipped => {}
            Section::Units => match key.as_slice() {
                b"length" => {
                    let [v] = numbers::<1>(&ctx, ln, &mut toks, "length")?;
                    if v <= 0.0 {
                        return Err(ctx.expected(ln, "a positive length scale", format!("{v}")));
                    }
                    length_scale = v;
                }
                b"angle" => {
                    let u = toks.next().unwrap_or(b"").to_ascii_lowercase();
                    angle_unit = match u.as_slice() {
                        b"deg" | b"degree" | b"degrees" => AngleUnit::Degrees,
                        b"rad" | b"radian" | b"radians" => AngleUnit::Radians,
                        _ => {
                            return Err(ctx.expected(
                                ln,
                                "\"deg\" or \"rad\" after \"angle\"",
                                format!("\"{}\"", show(&u)),
                            ))
                        }
                    };
                }
                _ => {}
            },
            Section::Root => match key.as_slice() {
                b"order" => {
                    let mut order = Vec::new();
                    for tok in toks {
                        let c = dof_channel(tok)
                            .filter(|c| !matches!(c, Channel::Length))
                            .ok_or_else(|| {
                                ctx.expected(
                                    ln,
                                    "root channels TX TY TZ RX RY RZ",
                                    format!("\"{}\"", show(tok)),
                                )
                            })?;
                        if order.contains(&c) {
                            return Err(ctx.invalid(
                                ln,
                                format!("root channel \"{}\" appears twice", show(tok)),
                            ));
                        }
                        order.push(c);
                    }
                    root_order = Some(order);
                }
                b"axis" => {
                    let tok = toks
                        .next()
                        .ok_or_else(|| ctx.eof(ln, "an axis order after \"axis\""))?;
                    root_axis = axis_order(&ctx, ln, tok)?;
                }
                b"position" => root_position = numbers::<3>(&ctx, ln, &mut toks, "position")?,
                b"orientation" => {
                    root_orientation = numbers::<3>(&ctx, ln, &mut toks, "orientation")?
                }
                _ => warnings.push(ctx.warning(
                    ln,
                    format!("unknown root keyword \"{}\" skipped", show(first)),
                )),
            },
            Section::Bonedata => {
                if key == b"begin" {
                    if current.is_some() {
                        return Err(ctx.expected(
                            ln,
                            "\"end\" before the next \"begin\"",
                            "\"begin\"",
                        ));
                    }
                    // The root, the bones read, this one.
                    limits.check_joints(&ctx, ln, bones.len() + 2)?;
                    current = Some(BoneDef {
                        line: ln,
                        ..Default::default()
                    });
                    in_limits = false;
                    continue;
                }
                let Some(bone) = current.as_mut() else {
                    return Err(ctx.expected(
                        ln,
                        "\"begin\" opening a bone",
                        format!("\"{}\"", show(first)),
                    ));
                };
                if first[0] == b'(' && in_limits {
                    push_limits(
                        &ctx,
                        ln,
                        Tokens::new(line),
                        &mut bone.limits,
                        &mut pending_limit,
                    )?;
                    continue;
                }
                in_limits = false;
                match key.as_slice() {
                    b"end" => {
                        let b = current.take().expect("checked above");
                        if pending_limit.take().is_some() {
                            return Err(ctx.expected(
                                ln,
                                "limits as (min max) pairs",
                                "an odd number of values",
                            ));
                        }
                        bones.push(b);
                    }
                    b"id" => {}
                    b"name" => {
                        let n = toks
                            .next()
                            .ok_or_else(|| ctx.eof(ln, "a bone name after \"name\""))?;
                        bone.name = Some(name(n));
                    }
                    b"direction" => {
                        let d = numbers::<3>(&ctx, ln, &mut toks, "direction")?;
                        bone.direction = Some(DVec3::from_array(d));
                    }
                    b"length" => {
                        let [l] = numbers::<1>(&ctx, ln, &mut toks, "length")?;
                        if l < 0.0 {
                            return Err(ctx.expected(ln, "a bone length ≥ 0", format!("{l}")));
                        }
                        bone.length = Some(l);
                    }
                    b"axis" => {
                        let a = numbers::<3>(&ctx, ln, &mut toks, "axis")?;
                        let order = match toks.next() {
                            Some(tok) => axis_order(&ctx, ln, tok)?,
                            None => vec![Axis::X, Axis::Y, Axis::Z],
                        };
                        bone.axis = Some((a, order));
                    }
                    b"dof" => {
                        for tok in toks {
                            let c = dof_channel(tok).ok_or_else(|| {
                                ctx.expected(
                                    ln,
                                    "dof channels among rx ry rz tx ty tz l",
                                    format!("\"{}\"", show(tok)),
                                )
                            })?;
                            if bone.dof.contains(&c) {
                                return Err(
                                    ctx.invalid(ln, format!("dof \"{}\" appears twice", show(tok)))
                                );
                            }
                            bone.dof.push(c);
                        }
                    }
                    b"limits" => {
                        in_limits = true;
                        push_limits(&ctx, ln, toks, &mut bone.limits, &mut pending_limit)?;
                    }
                    b"bodymass" | b"cofmass" => {}
                    _ => warnings.push(ctx.warning(
                        ln,
                        format!("unknown bone keyword \"{}\" skipped", show(first)),
                    )),
                }
            }
            Section::Hierarchy => match key.as_slice() {
                b"begin" => hierarchy_open = true,
                b"end" => hierarchy_open = false,
                _ => {
                    if !hierarchy_open {
                        return Err(ctx.expected(
                            ln,
                            "\"begin\" opening the hierarchy",
                            format!("\"{}\"", show(first)),
                        ));
                    }
                    let children: Vec<Vec<u8>> = toks.map(|t| t.to_ascii_lowercase()).collect();
                    edges.push((ln, first.to_ascii_lowercase(), children));
                }
            },
        }
    }
    if let Some(b) = current {
        return Err(ctx.eof(b.line, "\"end\" closing the bone"));
    }
    if !saw_bonedata {
        return Err(ctx.eof(last_line, "a :bonedata section"));
    }
    if !saw_hierarchy {
        return Err(ctx.eof(last_line, "a :hierarchy section"));
    }
    let to_rad = angle_unit.to_radians();

    // The root: translation and rotation channels in `order`.
    let root_channels = root_order.unwrap_or_else(|| {
        vec![
            Channel::Translation(Axis::X),
            Channel::Translation(Axis::Y),
            Channel::Translation(Axis::Z),
            Channel::Rotation(Axis::X),
            Channel::Rotation(Axis::Y),
            Channel::Rotation(Axis::Z),
        ]
    });
    let mut root = Joint::rigid("root", None, DVec3::from_array(root_position));
    root.axis = compose(&root_axis, root_orientation, to_rad);
    root.rotations = rotations_in_product_order(&root_channels, None);
    root.channels = root_channels;
    let mut joints = vec![root];
    let mut by_name: std::collections::HashMap<Vec<u8>, usize> = std::collections::HashMap::new();
    by_name.insert(b"root".to_vec(), 0);
    for b in bones {
        let bname = b
            .name
            .ok_or_else(|| ctx.eof(b.line, "a \"name\" for the bone"))?;
        let dir = b
            .direction
            .ok_or_else(|| ctx.eof(b.line, format!("a \"direction\" for bone \"{bname}\"")))?;
        let len = b
            .length
            .ok_or_else(|| ctx.eof(b.line, format!("a \"length\" for bone \"{bname}\"")))?;
        if by_name
            .insert(bname.to_ascii_lowercase().into_bytes(), joints.len())
            .is_some()
        {
            return Err(ctx.err(b.line, ErrorKind::DuplicateBone { name: bname }));
        }
        let (angles, order) = b
            .axis
            .unwrap_or(([0.0; 3], vec![Axis::X, Axis::Y, Axis::Z]));
        if !b.limits.is_empty() && b.limits.len() != b.dof.len() {
            warnings.push(ctx.warning(
                b.line,
                format!(
                    "bone \"{bname}\" has {} limits for {} dof",
                    b.limits.len(),
                    b.dof.len()
                ),
            ));
        }
        let mut j = Joint::rigid(bname, None, dir * len);
        j.axis = compose(&order, angles, to_rad);
        j.rotations = rotations_in_product_order(&b.dof, Some(&order));
        j.channels = b.dof;
        j.limits = b.limits;
        joints.push(j);
    }

    // The line that gave each joint its parent, for the depth check.
    let mut parent_line = vec![hierarchy_line; joints.len()];
    for (ln, parent, children) in edges {
        let &p = by_name.get(&parent).ok_or_else(|| {
            ctx.err(
                ln,
                ErrorKind::UnknownBone {
                    name: name(&parent),
                },
            )
        })?;
        for c in children {
            let &ci = by_name
                .get(&c)
                .ok_or_else(|| ctx.err(ln, ErrorKind::UnknownBone { name: name(&c) }))?;
            if ci == 0 {
                return Err(ctx.err(
                    ln,
                    ErrorKind::Hierarchy {
                        message: "the root cannot be a child".into(),
                    },
                ));
            }
            if ci == p {
                return Err(ctx.err(
                    ln,
                    ErrorKind::Hierarchy {
                        message: format!("\"{}\" is its own parent", joints[ci].name),
                    },
                ));
            }
            if let Some(old) = joints[ci].parent {
                return Err(ctx.err(
                    ln,
                    ErrorKind::Hierarchy {
                        message: format!(
                            "\"{}\" has two parents, \"{}\" and \"{}\"",
                            joints[ci].name, joints[old].name, joints[p].name
                        ),
                    },
                ));
            }
            joints[ci].parent = Some(p);
            parent_line[ci] = ln;
        }
    }
    let metres = 0.0254 / length_scale;
    let skel = Skeleton::new(
        skel_name.unwrap_or_else(|| file.to_string()),
        SkeletonFormat::Asf,
        joints,
        metres,
        angle_unit,
    )
    .map_err(|m| ctx.err(hierarchy_line, ErrorKind::Hierarchy { message: m }))?;
    // Depth in joints from the root (1), parents before children.
    let mut depth = vec![0usize; skel.n_joints()];
    for &i in skel.eval_order() {
        depth[i] = skel.joints[i].parent.map_or(1, |p| depth[p] + 1);
        limits.check_depth(&ctx, parent_line[i], &skel.joints[i].name, depth[i])?;
    }
    Ok(Parsed {
        value: skel,
        warnings,
    })
}

/// Rotation channels in matrix-product order: for application order XYZ the
/// product is Rz·Ry·Rx (algorithms.md §9.1–9.2). `order` = the bone's axis
/// order; `None` = the order the channels are listed in (the root's `order`).
fn rotations_in_product_order(channels: &[Channel], order: Option<&[Axis]>) -> Vec<(Axis, usize)> {
    let find = |axis: Axis| channels.iter().position(|c| *c == Channel::Rotation(axis));
    let applied: Vec<(Axis, usize)> = match order {
        Some(order) => order
            .iter()
            .filter_map(|&a| find(a).map(|k| (a, k)))
            .collect(),
        None => channels
            .iter()
            .enumerate()
            .filter_map(|(k, c)| match c {
                Channel::Rotation(a) => Some((*a, k)),
                _ => None,
            })
            .collect(),
    };
    applied.into_iter().rev().collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const TINY: &str = "\
# a tiny hand-written skeleton
:version 1.10
:name tiny
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name Upper
     direction 0 1 0
     length 2
     axis 0 0 90 XYZ
    dof rx ry rz
    limits (-160.0 20.0)
           (-70.0 70.0)
           (-inf inf)
  end
  begin
     id 2
     name lower
     direction 1 0 0
     length 3
     axis 0 0 0 XYZ
    dof rx
    limits (-10.0 170.0)
  end
:hierarchy
  begin
    root upper
    UPPER lower
  end
";

    #[test]
    fn reads_units_root_bones_and_hierarchy() {
        let p = parse_asf(TINY.as_bytes(), "tiny.asf").unwrap();
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        let s = p.value;
        assert_eq!(s.name, "tiny");
        assert_eq!(s.joints.len(), 3);
        assert!((s.metres_per_unit - 0.0254 / 0.45).abs() < 1e-15);
        assert_eq!(s.n_channels(), 6 + 3 + 1);
        assert_eq!(s.joints[1].parent, Some(0));
        assert_eq!(s.joints[2].parent, Some(1));
        assert_eq!(s.joints[1].limits.len(), 3);
        assert!(s.joints[1].limits[2].1.is_infinite());
        assert_eq!(s.joints[2].offset, DVec3::new(3.0, 0.0, 0.0));
        // XYZ application order → product Rz·Ry·Rx.
        let rot: Vec<Axis> = s.joints[1].rotations.iter().map(|r| r.0).collect();
        assert_eq!(rot, vec![Axis::Z, Axis::Y, Axis::X]);
        // C = Rz(90°)
        let c = s.joints[1].axis;
        assert!((c * DVec3::X - DVec3::Y).length() < 1e-12);
    }

    fn err(src: &str) -> ParseError {
        parse_asf(src.as_bytes(), "bad.asf").unwrap_err()
    }

    #[test]
    fn errors_name_file_line_and_expectation() {
        let e = err(&TINY.replace("direction 1 0 0", "direction 1 0"));
        assert_eq!(e.line, 28);
        assert!(
            e.to_string()
                .starts_with("bad.asf:28: expected 3 numbers after \"direction\""),
            "{e}"
        );

        let e = err(&TINY.replace("UPPER lower", "upper nosuch"));
        assert_eq!(
            e.kind,
            ErrorKind::UnknownBone {
                name: "nosuch".into()
            }
        );

        let e = err(&TINY.replace("root upper\n", "root upper\n    lower upper\n"));
        assert!(matches!(e.kind, ErrorKind::Hierarchy { .. }), "{e}");

        // A cycle: upper ↔ lower, neither reachable from the root.
        let e = err(&TINY.replace(
            "root upper\n    UPPER lower",
            "upper lower\n    lower upper",
        ));
        assert!(e.to_string().contains("not connected to the root"), "{e}");

        let e = err(&TINY.replace("length 3", "length nan"));
        assert!(matches!(e.kind, ErrorKind::NonFinite { .. }), "{e}");

        let e = err(&TINY.replace("dof rx\n", "dof rq\n"));
        assert!(e.to_string().contains("rq"), "{e}");

        let e = err(&TINY[..TINY.find(":hierarchy").unwrap()]);
        assert!(e.to_string().contains(":hierarchy"), "{e}");

        let e = err(&TINY.replace("  end\n  begin", "  begin"));
        assert!(e.to_string().contains("\"end\""), "{e}");
    }

    /// Found by tests/fuzz_readers.rs: these errors had line 0, so their
    /// message named no line.
    #[test]
    fn whole_file_errors_still_name_a_line() {
        let cut = &TINY[..TINY.find(":hierarchy").unwrap()];
        let e = err(cut);
        assert_eq!(e.line, cut.lines().count(), "{e}");
        let e = err(":units\n");
        assert!(e.to_string().starts_with("bad.asf:1: "), "{e}");
        let e = err("");
        assert!(e.to_string().starts_with("bad.asf:1: "), "{e}");
        // A cycle: the line of :hierarchy.
        let text = TINY.replace(
            "root upper\n    UPPER lower",
            "upper lower\n    lower upper",
        );
        let e = err(&text);
        let line = text.lines().position(|l| l == ":hierarchy").unwrap() + 1;
        assert_eq!(e.line, line, "{e}");
    }
}
