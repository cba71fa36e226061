//! Acclaim AMC motions (algorithms.md §9.2).
//!
//! Header keywords `:FULLY-SPECIFIED`, `:DEGREES` / `:RADIANS` and an
//! optional `:SAMPLES-PER-SECOND n` (default 120 Hz, the CMU and HDM05 rate).
//! Then frames: a frame-number line followed by one line per animated bone,
//! `name v1 … vk`, values in the order of the bone's `dof` (the root's in its
//! `order`). Bones may come in any order; names are case-insensitive; LF and
//! CRLF may be mixed.
//!
//! Our choices where the format is silent (documented here and in the
//! README): a frame that lacks an animated bone is an error, except the
//! **last** frame of the file, which is dropped with a warning (a truncated
//! file, algorithms.md correction 11). A bone listed twice in a frame is an
//! error. Frame numbers that do not count up by one are read in file order
//! with a warning.

use std::collections::HashMap;
use std::sync::Arc;

use super::error::{Ctx, ErrorKind, ParseError, Warning};
use super::skeleton::{AngleUnit, Skeleton};
use super::text::{name, number, show, trim, Lines, Tokens};
use super::{Limits, Motion, Parsed};

/// The AMC default frame rate (CMU and HDM05 record at 120 Hz).
pub const DEFAULT_FPS: f64 = 120.0;

/// Parses an AMC motion for `skeleton`. `file` names the input in messages.
/// Checks the default [`Limits`].
pub fn parse_amc(
    bytes: &[u8],
    file: &str,
    skeleton: Arc<Skeleton>,
) -> Result<Parsed<Motion>, ParseError> {
    parse_amc_with(bytes, file, skeleton, &Limits::default())
}

/// [`parse_amc`] checking `limits`: the rate of `:SAMPLES-PER-SECOND`, and
/// the number of frames (and frames × channels) as each frame opens, so a
/// file holding more stops at the limit. (The skeleton's own size was
/// checked when it was read.)
pub fn parse_amc_with(
    bytes: &[u8],
    file: &str,
    skeleton: Arc<Skeleton>,
    limits: &Limits,
) -> Result<Parsed<Motion>, ParseError> {
    let ctx = Ctx { file };
    let skel = &*skeleton;
    let nc = skel.n_channels();
    let (cap_frames, cap_key) = limits.frame_cap(nc, skel.n_joints());
    let mut warnings: Vec<Warning> = Vec::new();
    let mut by_name: HashMap<Vec<u8>, usize> = HashMap::with_capacity(skel.joints.len());
    for (i, j) in skel.joints.iter().enumerate() {
        by_name.insert(j.name.to_ascii_lowercase().into_bytes(), i);
    }
    let animated: Vec<usize> = (0..skel.joints.len())
        .filter(|&i| !skel.joints[i].channels.is_empty())
        .collect();

    let mut fps = DEFAULT_FPS;
    let mut angle_unit = skel.angle_unit;
    // Bytes per frame are at least ~10 per channel; reserve from the file
    // size, never more than the limits allow.
    let mut values: Vec<f64> =
        Vec::with_capacity((bytes.len() / 8).min(cap_frames.saturating_mul(nc)));
    let mut frame_buf = vec![0.0f64; nc];
    let mut stamp = vec![0u32; skel.joints.len()];
    let mut frame_no: u32 = 0; // frames opened so far
    let mut frame_line = 0usize;
    let mut frame_label: i64 = 0;
    let mut n_seen = 0usize;
    let mut order: Vec<usize> = Vec::new();
    let mut pred = 0usize;
    let mut warned_numbering = false;
    let mut lower = Vec::with_capacity(32);

    let finish = |n_seen: usize, stamp: &[u32], frame_no: u32| -> Option<String> {
        if n_seen == animated.len() {
            return None;
        }
        let missing: Vec<String> = animated
            .iter()
            .filter(|&&i| stamp[i] != frame_no)
            .take(8)
            .map(|&i| format!("\"{}\"", skel.joints[i].name))
            .collect();
        let more = animated.len() - n_seen;
        let mut s = missing.join(", ");
        if more > missing.len() {
            s.push_str(&format!(" and {} more", more - missing.len()));
        }
        Some(s)
    };

    let mut lines = Lines::new(bytes);
    let mut cut_mid_line = false;
    loop {
        // Fast path: the bone the first frame had at this position, with plain
        // values and a newline; anything else goes through the general path.
        if frame_no > 1 {
            if let Some(&ji) = order.get(pred) {
                if stamp[ji] != frame_no {
                    let j = &skel.joints[ji];
                    let dst = &mut frame_buf[j.first_channel..j.first_channel + j.channels.len()];
                    if let Some(used) = fast_bone_line(lines.rest(), j.name.as_bytes(), dst) {
                        lines.skip_line(used);
                        stamp[ji] = frame_no;
                        pred += 1;
                        n_seen += usize::from(!j.channels.is_empty());
                        continue;
                    }
                }
            }
        }
        let Some((ln, raw)) = lines.next() else { break };
        let line = trim(raw);
        if line.is_empty() || line[0] == b'#' {
            continue;
        }
        if line[0] == b':' {
            if frame_no > 0 {
                return Err(ctx.expected(
                    ln,
                    "a frame number or a bone line",
                    format!("header keyword \"{}\"", show(line)),
                ));
            }
            let mut toks = Tokens::new(&line[1..]);
            let kw = toks.next().unwrap_or(b"").to_ascii_uppercase();
            match kw.as_slice() {
                b"FULLY-SPECIFIED" => {}
                b"DEGREES" => angle_unit = AngleUnit::Degrees,
                b"RADIANS" => angle_unit = AngleUnit::Radians,
                b"SAMPLES-PER-SECOND" => {
                    let tok = toks
                        .next()
                        .ok_or_else(|| ctx.eof(ln, "a rate after :SAMPLES-PER-SECOND"))?;
                    let v = number(&ctx, ln, tok, "a frame rate")?;
                    if v <= 0.0 {
                        return Err(ctx.expected(ln, "a positive frame rate", format!("{v}")));
                    }
                    limits.check_fps(file, ln, ":SAMPLES-PER-SECOND", v)?;
                    fps = v;
                }
                _ => warnings.push(ctx.warning(
                    ln,
                    format!("unknown header keyword \"{}\" skipped", show(line)),
                )),
            }
            continue;
        }
        let mut toks = Tokens::new(line);
        let first = toks.next().expect("line is not empty");
        if first.iter().all(|b| b.is_ascii_digit()) {
            if toks.next().is_some() {
                return Err(ctx.expected(
                    ln,
                    "a frame number alone on its line",
                    format!("\"{}\"", show(line)),
                ));
            }
            // Close the previous frame.
            if frame_no > 0 {
                if let Some(missing) = finish(n_seen, &stamp, frame_no) {
                    return Err(ctx.err(
                        frame_line,
                        ErrorKind::IncompleteFrame {
                            frame: frame_label,
                            missing,
                        },
                    ));
                }
                values.extend_from_slice(&frame_buf);
            }
            let label: i64 = std::str::from_utf8(first)
                .ok()
                .and_then(|s| s.parse().ok())
                .unwrap_or(i64::MAX);
            if frame_no > 0 && label != frame_label.saturating_add(1) && !warned_numbering {
                warnings.push(ctx.warning(
                    ln,
                    format!(
                        "frame {label} follows frame {frame_label}; frames are read in file order"
                    ),
                ));
                warned_numbering = true;
            }
            if frame_no as usize >= cap_frames {
                return Err(limits.frames_error(
                    &ctx,
                    ln,
                    cap_key,
                    &format!("the file holds more than {cap_frames} frames"),
                    nc,
                    skel.n_joints(),
                ));
            }
            frame_no = frame_no.checked_add(1).ok_or_else(|| {
                ctx.err(
                    ln,
                    ErrorKind::TooLarge {
                        what: "the number of frames",
                        value: u32::MAX as u64,
                        limit: u32::MAX as u64 - 1,
                    },
                )
            })?;
            frame_label = label;
            frame_line = ln;
            n_seen = 0;
            pred = 0;
            continue;
        }
        if frame_no == 0 {
            return Err(ctx.expected(
                ln,
                "a frame number before the first bone line",
                format!("\"{}\"", show(first)),
            ));
        }
        // Which bone? Try the order of the first frame, then the name table.
        let ji = match order.get(pred) {
            Some(&i)
                if {
                    let n = skel.joints[i].name.as_bytes();
                    n.len() == first.len() && (n == first || n.eq_ignore_ascii_case(first))
                } =>
            {
                i
            }
            _ => {
                lower.clear();
                lower.extend(first.iter().map(|b| b.to_ascii_lowercase()));
                match by_name.get(&lower) {
                    Some(&i) => i,
                    None => return Err(ctx.err(ln, ErrorKind::UnknownBone { name: name(first) })),
                }
            }
        };
        pred += 1;
        if frame_no == 1 {
            order.push(ji);
        }
        if stamp[ji] == frame_no {
            return Err(ctx.err(
                ln,
                ErrorKind::DuplicateBone {
                    name: skel.joints[ji].name.clone(),
                },
            ));
        }
        stamp[ji] = frame_no;
        let j = &skel.joints[ji];
        let k = j.channels.len();
        let dst = &mut frame_buf[j.first_channel..j.first_channel + k];
        if fast_values(toks.rest(), dst) {
            if k > 0 {
                n_seen += 1;
            }
            continue;
        }
        let mut found = 0;
        let mut bad: Option<ParseError> = None;
        for tok in toks.by_ref() {
            if found < k {
                match number(&ctx, ln, tok, "a number") {
                    Ok(v) => dst[found] = v,
                    Err(e) => {
                        bad = Some(e);
                        break;
                    }
                }
            }
            found += 1;
        }
        if bad.is_none() && found != k {
            bad = Some(ctx.err(
                ln,
                ErrorKind::WrongValueCount {
                    bone: j.name.clone(),
                    expected: k,
                    found,
                },
            ));
        }
        if let Some(e) = bad {
            // A file cut in the middle of its last line: treat as a truncated last frame.
            if lines.remaining() == 0 && !bytes.ends_with(b"\n") {
                cut_mid_line = true;
                break;
            }
            return Err(e);
        }
        if k > 0 {
            n_seen += 1;
        }
    }
    if cut_mid_line {
        warnings.push(ctx.warning(
            frame_line,
            format!("the file ends inside the last frame ({frame_label}); that frame was dropped"),
        ));
    } else if frame_no > 0 {
        match finish(n_seen, &stamp, frame_no) {
            None => values.extend_from_slice(&frame_buf),
            Some(missing) => warnings.push(ctx.warning(
                frame_line,
                format!("the last frame ({frame_label}) is truncated (it lacks {missing}); it was dropped"),
            )),
        }
    }
    if values.is_empty() || nc == 0 {
        return Err(ctx.eof(lines.line().max(1), "at least one complete frame"));
    }
    let motion = Motion::new(skeleton.clone(), fps, angle_unit, values)
        .map_err(|m| ctx.invalid(lines.line().max(1), m))?;
    Ok(Parsed {
        value: motion,
        warnings,
    })
}

/// The fast path for a bone line's values: exactly `dst.len()` plain
/// decimals separated by blanks, each read exactly as `str::parse::<f64>`
/// would ([`super::text::fast_decimal`]). Returns false on anything else,
/// and the caller re-reads the line carefully to say what is wrong.
#[inline]
fn fast_values(rest: &[u8], dst: &mut [f64]) -> bool {
    let n = rest.len();
    let mut i = 0;
    let mut k = 0;
    loop {
        while i < n && matches!(rest[i], b' ' | b'\t' | b'\r') {
            i += 1;
        }
        if i == n {
            return k == dst.len();
        }
        if k == dst.len() {
            return false;
        }
        match super::text::fast_decimal(rest, i) {
            Some((v, end)) => {
                dst[k] = v;
                i = end;
            }
            None => return false,
        }
        k += 1;
    }
}

/// A whole bone line on the fast path: `name` exactly as the skeleton
/// spells it, then exactly `dst.len()` plain decimals, then blanks and a
/// newline. Returns the bytes used (newline included), or `None` for
/// anything else, which the caller then reads on the general path.
#[inline]
fn fast_bone_line(rest: &[u8], name: &[u8], dst: &mut [f64]) -> Option<usize> {
    let n = rest.len();
    let mut i = name.len();
    if n <= i || &rest[..i] != name || !matches!(rest[i], b' ' | b'\t') {
        return None;
    }
    for slot in dst.iter_mut() {
        while i < n && matches!(rest[i], b' ' | b'\t') {
            i += 1;
        }
        let (v, end) = super::text::fast_decimal(rest, i)?;
        *slot = v;
        i = end;
    }
    while i < n && matches!(rest[i], b' ' | b'\t' | b'\r') {
        i += 1;
    }
    (i < n && rest[i] == b'\n').then_some(i + 1)
}
