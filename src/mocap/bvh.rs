//! Biovision BVH motions (algorithms.md §9.3, corrections 1–2).
//!
//! Any channel layout per joint (`Xposition … Zrotation` in any order and
//! subset), per-joint rotation order (the order the rotation channels are
//! listed in: `Zrotation Xrotation Yrotation` gives Rz·Rx·Ry), position
//! channels on any joint (they *replace* the OFFSET), End Sites (named
//! `<parent>_end`; zero offsets are fine), `Frame Time`. Braces may share a
//! line with other tokens. Frame values may wrap across lines.
//!
//! BVH files carry no length unit. Unless the caller gives one, it is guessed
//! from the size of the rest pose (diagonal of its bounding box D in file
//! units): D < 10 → metres, D < 1000 → centimetres, else millimetres. Inches
//! cannot be told apart from centimetres this way; give the unit explicitly
//! (joint map `unit`, or `--unit`) for such files.

use std::sync::Arc;

use glam::DVec3;

use super::error::{Ctx, ErrorKind, ParseError, Warning};
use super::skeleton::{AngleUnit, Axis, Channel, Joint, Skeleton, SkeletonFormat};
use super::text::{name, number, show, Lines, Tokens};
use super::{Limits, Motion, Parsed};

/// Most channels one joint may declare.
pub const MAX_CHANNELS_PER_JOINT: usize = 16;

/// Splits a line into tokens, with `{` and `}` always tokens of their own.
fn bvh_tokens(line: &[u8]) -> Vec<&[u8]> {
    let mut out = Vec::new();
    for tok in Tokens::new(line) {
        let mut start = 0;
        for (i, &b) in tok.iter().enumerate() {
            if b == b'{' || b == b'}' {
                if i > start {
                    out.push(&tok[start..i]);
                }
                out.push(&tok[i..i + 1]);
                start = i + 1;
            }
        }
        if start < tok.len() {
            out.push(&tok[start..]);
        }
    }
    out
}

fn channel(tok: &[u8]) -> Option<Channel> {
    let t = tok.to_ascii_lowercase();
    Some(match t.as_slice() {
        b"xposition" => Channel::Translation(Axis::X),
        b"yposition" => Channel::Translation(Axis::Y),
        b"zposition" => Channel::Translation(Axis::Z),
        b"xrotation" => Channel::Rotation(Axis::X),
        b"yrotation" => Channel::Rotation(Axis::Y),
        b"zrotation" => Channel::Rotation(Axis::Z),
        _ => return None,
    })
}

/// Guesses metres per file unit from the rest pose (see the module docs).
pub fn guess_metres_per_unit(skel: &Skeleton) -> f64 {
    let pts = skel.rest_points();
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for p in &pts {
        lo = lo.min(*p);
        hi = hi.max(*p);
    }
    let d = (hi - lo).length();
    if d < 10.0 {
        1.0
    } else if d < 1000.0 {
        0.01
    } else {
        0.001
    }
}

/// Parses a BVH file: its skeleton and motion. `metres_per_unit`: the length
/// unit, or `None` to guess it (module docs). Checks the default [`Limits`].
pub fn parse_bvh(
    bytes: &[u8],
    file: &str,
    metres_per_unit: Option<f64>,
) -> Result<Parsed<Motion>, ParseError> {
    parse_bvh_with(bytes, file, metres_per_unit, &Limits::default())
}

/// [`parse_bvh`] checking `limits`: the joint count and nesting depth while
/// the hierarchy is read, the rate 1 / `Frame Time`, the declared `Frames:`
/// (and frames × channels) before anything is reserved, and the values
/// while they are read (reading stops at the limit).
pub fn parse_bvh_with(
    bytes: &[u8],
    file: &str,
    metres_per_unit: Option<f64>,
    limits: &Limits,
) -> Result<Parsed<Motion>, ParseError> {
    let ctx = Ctx { file };
    let mut warnings: Vec<Warning> = Vec::new();
    let mut lines = Lines::new(bytes);
    let mut joints: Vec<Joint> = Vec::new();
    let mut stack: Vec<usize> = Vec::new();
    // A joint declared but whose `{` has not been read yet.
    let mut pending: Option<usize> = None;
    let mut saw_hierarchy = false;
    let mut saw_root = false;
    let mut motion_line = 0;
    let mut names_seen = std::collections::HashSet::new();

    'hier: for (ln, line) in lines.by_ref() {
        let toks = bvh_tokens(line);
        let mut i = 0;
        while i < toks.len() {
            let tok = toks[i];
            let kw = tok.to_ascii_uppercase();
            match kw.as_slice() {
                b"HIERARCHY" => saw_hierarchy = true,
                b"ROOT" | b"JOINT" | b"END" => {
                    if pending.is_some() {
                        return Err(ctx.expected(ln, "\"{\"", format!("\"{}\"", show(tok))));
                    }
                    let is_root = kw == b"ROOT";
                    let is_end = kw == b"END";
                    if is_root {
                        if saw_root {
                            return Err(ctx.invalid(
                                ln,
                                "a second ROOT: only one skeleton per file is supported",
                            ));
                        }
                        saw_root = true;
                    } else if stack.is_empty() {
                        return Err(ctx.expected(
                            ln,
                            "\"ROOT\" before any joint",
                            format!("\"{}\"", show(tok)),
                        ));
                    }
                    limits.check_joints(&ctx, ln, joints.len() + 1)?;
                    // The name: the remaining tokens up to `{`.
                    let mut parts = Vec::new();
                    let mut k = i + 1;
                    while k < toks.len() && toks[k] != b"{" {
                        parts.push(name(toks[k]));
                        k += 1;
                    }
                    i = k;
                    let parent = stack.last().copied();
                    let mut jname = if is_end {
                        if parts.first().map(|p| p.eq_ignore_ascii_case("site")) != Some(true) {
                            return Err(ctx.expected(
                                ln,
                                "\"End Site\"",
                                format!("\"End {}\"", parts.join(" ")),
                            ));
                        }
                        format!("{}_end", joints[parent.expect("checked above")].name)
                    } else {
                        if parts.is_empty() {
                            return Err(ctx.eof(ln, "a joint name"));
                        }
                        parts.join(" ")
                    };
                    if !names_seen.insert(jname.to_ascii_lowercase()) {
                        let base = jname.clone();
                        let mut n = 2;
                        while !names_seen.insert(format!("{base}{n}").to_ascii_lowercase()) {
                            n += 1;
                        }
                        jname = format!("{base}{n}");
                        if !is_end {
                            warnings.push(ctx.warning(
                                ln,
                                format!(
                                    "joint name \"{base}\" repeats; this one is called \"{jname}\""
                                ),
                            ));
                        }
                    }
                    let mut j = Joint::rigid(jname, parent, DVec3::ZERO);
                    j.end_site = is_end;
                    joints.push(j);
                    pending = Some(joints.len() - 1);
                    continue;
                }
                b"{" => {
                    let Some(p) = pending.take() else {
                        return Err(ctx.expected(
                            ln,
                            "a ROOT, JOINT or End Site before \"{\"",
                            "\"{\"",
                        ));
                    };
                    stack.push(p);
                    limits.check_depth(&ctx, ln, &joints[p].name, stack.len())?;
                }
                b"}" => {
                    if pending.is_some() {
                        return Err(ctx.expected(ln, "\"{\"", "\"}\""));
                    }
                    if stack.pop().is_none() {
                        return Err(ctx.expected(ln, "a joint to close", "\"}\""));
                    }
                }
                b"OFFSET" => {
                    let &j = stack
                        .last()
                        .ok_or_else(|| ctx.expected(ln, "OFFSET inside a joint", "OFFSET"))?;
                    let mut v = [0.0; 3];
                    for (a, slot) in v.iter_mut().enumerate() {
                        let t = toks.get(i + 1 + a).ok_or_else(|| {
                            ctx.expected(ln, "3 numbers after \"OFFSET\"", format!("{a}"))
                        })?;
                        *slot = number(&ctx, ln, t, "an OFFSET coordinate")?;
                    }
                    joints[j].offset = DVec3::from_array(v);
                    i += 4;
                    continue;
                }
                b"CHANNELS" => {
                    let &j = stack
                        .last()
                        .ok_or_else(|| ctx.expected(ln, "CHANNELS inside a joint", "CHANNELS"))?;
                    if joints[j].end_site {
                        return Err(ctx.invalid(ln, "an End Site cannot have CHANNELS"));
                    }
                    let nt = toks
                        .get(i + 1)
                        .ok_or_else(|| ctx.eof(ln, "a channel count after \"CHANNELS\""))?;
                    let n: usize = std::str::from_utf8(nt)
                        .ok()
                        .and_then(|s| s.parse().ok())
                        .ok_or_else(|| {
                            ctx.err(
                                ln,
                                ErrorKind::InvalidNumber {
                                    token: show(nt),
                                    expected: "a channel count",
                                },
                            )
                        })?;
                    if n > MAX_CHANNELS_PER_JOINT {
                        return Err(ctx.err(
                            ln,
                            ErrorKind::TooLarge {
                                what: "the channel count",
                                value: n as u64,
                                limit: MAX_CHANNELS_PER_JOINT as u64,
                            },
                        ));
                    }
                    let mut chans = Vec::with_capacity(n);
                    for k in 0..n {
                        let t = toks.get(i + 2 + k).ok_or_else(|| {
                            ctx.expected(ln, format!("{n} channel names"), format!("{k}"))
                        })?;
                        let c = channel(t).ok_or_else(|| {
                            ctx.expected(
                                ln,
                                "a channel such as Xposition or Zrotation",
                                format!("\"{}\"", show(t)),
                            )
                        })?;
                        if chans.contains(&c) {
                            return Err(
                                ctx.invalid(ln, format!("channel \"{}\" appears twice", show(t)))
                            );
                        }
                        chans.push(c);
                    }
                    if !joints[j].channels.is_empty() {
                        return Err(ctx.invalid(
                            ln,
                            format!("joint \"{}\" has a second CHANNELS line", joints[j].name),
                        ));
                    }
                    // Rotations compose in the order listed (first listed outermost).
                    joints[j].rotations = chans
                        .iter()
                        .enumerate()
                        .filter_map(|(k, c)| match c {
                            Channel::Rotation(a) => Some((*a, k)),
                            _ => None,
                        })
                        .collect();
                    joints[j].channels = chans;
                    i += 2 + n;
                    continue;
                }
                b"MOTION" => {
                    if pending.is_some() || !stack.is_empty() {
                        return Err(ctx.expected(
                            ln,
                            "\"}\" closing every joint before MOTION",
                            "MOTION",
                        ));
                    }
                    motion_line = ln;
                    break 'hier;
                }
                _ => {
                    return Err(ctx.expected(
                        ln,
                        "HIERARCHY, ROOT, JOINT, End Site, OFFSET, CHANNELS, braces or MOTION",
                        format!("\"{}\"", show(tok)),
                    ))
                }
            }
            i += 1;
        }
    }
    if !saw_hierarchy && joints.is_empty() {
        return Err(ctx.eof(lines.line().max(1), "a BVH HIERARCHY"));
    }
    if motion_line == 0 {
        return Err(ctx.eof(lines.line().max(1), "MOTION after the hierarchy"));
    }
    if joints.is_empty() {
        return Err(ctx.eof(motion_line, "a ROOT joint before MOTION"));
    }

    // `Frames: N` and `Frame Time: dt`, then the values.
    let mut declared: Option<(usize, u64)> = None;
    let mut frame_time: Option<(usize, f64)> = None;
    let mut data_start_line = 0;
    let mut header_rest: Vec<(usize, Vec<u8>)> = Vec::new();
    for (ln, line) in lines.by_ref() {
        let mut toks = Tokens::new(line);
        let Some(first) = toks.next() else { continue };
        let f = first.to_ascii_lowercase();
        if f == b"frames:" || f == b"frames" {
            let mut t = toks
                .next()
                .ok_or_else(|| ctx.eof(ln, "a frame count after \"Frames:\""))?;
            if t == b":" {
                t = toks
                    .next()
                    .ok_or_else(|| ctx.eof(ln, "a frame count after \"Frames:\""))?;
            }
            let n: u64 = std::str::from_utf8(t)
                .ok()
                .and_then(|s| s.parse().ok())
                .ok_or_else(|| {
                    ctx.err(
                        ln,
                        ErrorKind::InvalidNumber {
                            token: show(t),
                            expected: "a frame count",
                        },
                    )
                })?;
            declared = Some((ln, n));
        } else if f == b"frame" {
            let t1 = toks.next().unwrap_or(b"");
            let mut t = if t1.eq_ignore_ascii_case(b"time:") {
                toks.next()
            } else if t1.eq_ignore_ascii_case(b"time") {
                let n = toks.next();
                if n == Some(b":") {
                    toks.next()
                } else {
                    n
                }
            } else {
                return Err(ctx.expected(ln, "\"Frame Time:\"", format!("\"{}\"", show(line))));
            };
            let tok = t
                .take()
                .ok_or_else(|| ctx.eof(ln, "a frame time after \"Frame Time:\""))?;
            let dt = number(&ctx, ln, tok, "a frame time in seconds")?;
            if dt <= 0.0 {
                return Err(ctx.expected(ln, "a positive frame time", format!("{dt}")));
            }
            limits.check_fps(
                file,
                ln,
                &format!("frame time {} s is", show(tok)),
                1.0 / dt,
            )?;
            frame_time = Some((ln, dt));
            data_start_line = ln;
            if declared.is_some() {
                break;
            }
        } else {
            header_rest.push((ln, line.to_vec()));
            break;
        }
    }
    let Some((frames_line, n_declared)) = declared else {
        return Err(ctx.eof(lines.line(), "\"Frames:\" after MOTION"));
    };
    let Some((dt_line, dt)) = frame_time else {
        return Err(ctx.eof(frames_line, "\"Frame Time:\" after \"Frames:\""));
    };
    if let Some((ln, _)) = header_rest.first() {
        return Err(ctx.expected(
            *ln,
            "\"Frames:\" and \"Frame Time:\" before the values",
            "values",
        ));
    }

    let skel = Skeleton::new(
        name_of(file),
        SkeletonFormat::Bvh,
        joints,
        1.0,
        AngleUnit::Degrees,
    )
    .map_err(|m| ctx.err(motion_line, ErrorKind::Hierarchy { message: m }))?;
    let nc = skel.n_channels();
    // The declared size is checked before anything is reserved, and the
    // values while they are read: no more than `cap` values are ever kept.
    let (cap_frames, cap_key) = limits.frame_cap(nc, skel.n_joints());
    let frames_error =
        |ln: usize, found: &str| limits.frames_error(&ctx, ln, cap_key, found, nc, skel.n_joints());
    if n_declared > cap_frames as u64 {
        return Err(frames_error(
            frames_line,
            &format!("\"Frames:\" declares {n_declared} frames"),
        ));
    }
    let cap = if nc == 0 {
        limits.max_values
    } else {
        cap_frames * nc
    };
    let reserve = (n_declared as usize)
        .saturating_mul(nc)
        .min(lines.remaining() / 2 + nc)
        .min(cap);
    let mut values: Vec<f64> = Vec::with_capacity(reserve);
    let too_many =
        |ln: usize| frames_error(ln, &format!("the file holds more than {cap_frames} frames"));
    let mut last_line = data_start_line;
    for (ln, line) in lines.by_ref() {
        // Fast path: plain decimals; anything else is re-read carefully.
        let mut i = 0;
        loop {
            while i < line.len() && super::text::is_space(line[i]) {
                i += 1;
            }
            if i == line.len() {
                break;
            }
            if values.len() >= cap {
                return Err(too_many(ln));
            }
            match super::text::fast_decimal(line, i) {
                Some((v, end)) => {
                    values.push(v);
                    i = end;
                }
                None => {
                    for tok in Tokens::new(&line[i..]) {
                        if values.len() >= cap {
                            return Err(too_many(ln));
                        }
                        values.push(number(&ctx, ln, tok, "a channel value")?);
                    }
                    break;
                }
            }
        }
        last_line = ln;
    }
    let n_frames = values.len().checked_div(nc).unwrap_or(0);
    if nc > 0 && values.len() % nc != 0 {
        warnings.push(ctx.warning(
            last_line,
            format!(
                "the last frame is truncated ({} of {nc} values); it was dropped",
                values.len() % nc
            ),
        ));
        values.truncate(n_frames * nc);
    }
    if n_frames as u64 != n_declared {
        warnings.push(ctx.warning(
            frames_line,
            format!("\"Frames:\" says {n_declared}, the file holds {n_frames} complete frames"),
        ));
    }
    if n_frames == 0 && nc > 0 {
        return Err(ctx.eof(last_line, "at least one frame of channel values"));
    }
    let mut skel = skel;
    skel.metres_per_unit = match metres_per_unit {
        Some(m) => m,
        None => guess_metres_per_unit(&skel),
    };
    let motion = Motion::new(Arc::new(skel), 1.0 / dt, AngleUnit::Degrees, values)
        .map_err(|m| ctx.invalid(dt_line, m))?;
    Ok(Parsed {
        value: motion,
        warnings,
    })
}

/// Writes an ASF/AMC motion as BVH text (centimetres, Zrotation Xrotation
/// Yrotation channels): one BVH joint per ASF bone, placed at the bone's
/// start, so that every ASF bone end point is a BVH joint (or the End Site
/// `<bone>_end` of a leaf bone) with the same position on every frame.
/// The root keeps its name and carries the six channels.
pub fn write_bvh(motion: &Motion) -> Result<String, String> {
    use std::fmt::Write;
    let skel = motion.skeleton();
    if skel.format != SkeletonFormat::Asf {
        return Err("only ASF/AMC motions can be written as BVH".into());
    }
    let cm = skel.metres_per_unit * 100.0;
    let n = skel.joints.len();
    let mut children = vec![Vec::new(); n];
    for (i, j) in skel.joints.iter().enumerate() {
        if let Some(p) = j.parent {
            children[p].push(i);
        }
    }
    let mut out = String::from("HIERARCHY\n");
    // Depth-first, writing joints in the order their values follow; an
    // explicit stack (no recursion), so any depth is fine. `false` = open
    // the joint, `true` = close it.
    let mut order = Vec::with_capacity(n);
    let mut todo: Vec<(usize, usize, bool)> = vec![(0, 0, false)];
    while let Some((i, depth, close)) = todo.pop() {
        let pad = "  ".repeat(depth);
        let j = &skel.joints[i];
        if close {
            if children[i].is_empty() && j.parent.is_some() {
                let e = j.offset * cm;
                let _ = writeln!(
                    out,
                    "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET {} {} {}\n{pad}  }}",
                    e.x, e.y, e.z
                );
            }
            let _ = writeln!(out, "{pad}}}");
            continue;
        }
        // A BVH joint sits at the start of its ASF bone: the end of the parent bone.
        let off = match j.parent {
            Some(p) if skel.joints[p].parent.is_some() => skel.joints[p].offset * cm,
            _ => DVec3::ZERO,
        };
        order.push(i);
        let kw = if j.parent.is_none() { "ROOT" } else { "JOINT" };
        let _ = writeln!(
            out,
            "{pad}{kw} {}\n{pad}{{\n{pad}  OFFSET {} {} {}",
            j.name, off.x, off.y, off.z
        );
        if j.parent.is_none() {
            let _ = writeln!(
                out,
                "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
            );
        } else {
            let _ = writeln!(out, "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation");
        }
        todo.push((i, depth, true));
        todo.extend(children[i].iter().rev().map(|&c| (c, depth + 1, false)));
    }
    let _ = writeln!(
        out,
        "MOTION\nFrames: {}\nFrame Time: {}",
        motion.n_frames(),
        1.0 / motion.fps()
    );
    let to_rad = motion.angle_unit().to_radians();
    let mut pts = vec![DVec3::ZERO; n];
    let mut line = String::new();
    for t in 0..motion.n_frames() {
        let values = motion.frame(t);
        let rots = super::kinematics::pose_rotations(skel, values, to_rad);
        super::kinematics::pose_points(skel, values, to_rad, &mut pts);
        line.clear();
        for &i in &order {
            let j = &skel.joints[i];
            let local = match j.parent {
                Some(p) => rots[p].conjugate() * rots[i],
                None => {
                    let p = pts[0] * cm;
                    let _ = write!(line, "{} {} {} ", p.x, p.y, p.z);
                    rots[i]
                }
            };
            let (z, x, y) = local.normalize().to_euler(glam::EulerRot::ZXY);
            let _ = write!(
                line,
                "{} {} {} ",
                z.to_degrees(),
                x.to_degrees(),
                y.to_degrees()
            );
        }
        out.push_str(line.trim_end());
        out.push('\n');
    }
    Ok(out)
}

fn name_of(file: &str) -> String {
    std::path::Path::new(file)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| file.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn braces_may_share_lines_and_values_may_wrap() {
        let src = "HIERARCHY\nROOT Hips {\n OFFSET 0 0 0\n CHANNELS 3 Xposition Yposition Zposition\n End Site { OFFSET 0 1 0 }\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n1 2\n3\n4 5 6\n";
        let p = parse_bvh(src.as_bytes(), "w.bvh", Some(1.0)).unwrap();
        assert!(p.warnings.is_empty(), "{:?}", p.warnings);
        let m = p.value;
        assert_eq!(m.n_frames(), 2);
        assert_eq!(m.skeleton().joints[1].name, "Hips_end");
        assert!((m.fps() - 10.0).abs() < 1e-12);
        assert_eq!(m.trajectories().get(1, 1), [4.0, 6.0, 6.0]);
    }

    fn err(src: &str) -> ParseError {
        parse_bvh(src.as_bytes(), "bad.bvh", None).unwrap_err()
    }

    #[test]
    fn malformed_files_give_located_errors() {
        let good = "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Xrotation Yrotation Zrotation\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n1 2 3\n";
        assert!(parse_bvh(good.as_bytes(), "g.bvh", None).is_ok());
        let e = err(&good.replace("Yrotation", "Wrotation"));
        assert_eq!(e.line, 5);
        assert!(e.to_string().contains("\"Wrotation\""), "{e}");
        let e = err(&good.replace("1 2 3", "1 nan 3"));
        assert_eq!(
            (e.line, matches!(e.kind, ErrorKind::NonFinite { .. })),
            (10, true),
            "{e}"
        );
        let e = err(&good.replace("}\nMOTION", "MOTION"));
        assert!(e.to_string().contains("closing every joint"), "{e}");
        let e = err(&good.replace("CHANNELS 3", "CHANNELS 99999999"));
        assert!(matches!(e.kind, ErrorKind::TooLarge { .. }), "{e}");
        let e = err(&good.replace("Frame Time: 0.1", "Frame Time: 0"));
        assert!(e.to_string().contains("positive frame time"), "{e}");
        let e = err(&good.replace("1 2 3\n", ""));
        assert!(e.to_string().contains("at least one frame"), "{e}");
        let e = err(&good.replace("ROOT a\n{", "ROOT a\n{\n}\n}"));
        assert!(e.line > 0, "{e}");
        // Found by tests/fuzz_readers.rs: an empty file gave line 0.
        for src in ["", "\n", "HIERARCHY\n"] {
            let e = err(src);
            assert!(e.line >= 1 && e.to_string().starts_with("bad.bvh:"), "{e}");
        }
        // Truncated data: complete frames are kept, with a warning.
        let p = parse_bvh(
            good.replace("Frames: 1", "Frames: 3")
                .replace("1 2 3\n", "1 2 3\n4 5 6\n7 8\n")
                .as_bytes(),
            "t.bvh",
            None,
        )
        .unwrap();
        assert_eq!(p.value.n_frames(), 2);
        assert_eq!(p.warnings.len(), 2, "{:?}", p.warnings);
    }
}
