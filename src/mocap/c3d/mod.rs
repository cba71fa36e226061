//! C3D marker files: the reader ([`parse_c3d`]), the loaded markers
//! ([`MarkerMotion`]) and a writer ([`mod@write`]) for tests, benchmarks and export.
//!
//! The format follows *The C3D File Format User Guide* (Motion Lab Systems,
//! 2008; c3d.org), cross-checked against ezc3d (PyPI) and the `c3d` Python
//! package:
//! - block 1 (512 bytes) is the header: byte 0 the first parameter block,
//!   byte 1 the key 0x50, then 16-bit words: points, analog measurements per
//!   frame, first and last frame, the maximum interpolation gap, the point
//!   scale (a float over words 7–8: negative = float data), the first data
//!   block, analog samples per frame and the frame rate (words 11–12);
//! - the parameter section starts with 4 bytes, the 4th the processor type
//!   (84 Intel, 85 DEC, 86 SGI/MIPS), which decides how every integer and
//!   float of the file is stored, the header's too: Intel is little-endian
//!   IEEE, SGI big-endian IEEE, DEC little-endian integers and VAX F floats
//!   ([`dec_to_f32`]);
//! - then groups (negative id) and parameters (positive id = their group),
//!   each a name, a signed 16-bit offset to the next record, and, for a
//!   parameter, a type (−1 char, 1 byte, 2 int16, 4 float), dimensions and data;
//! - the data: frame after frame, every point as X, Y, Z and a residual word
//!   (int16 scaled by POINT:SCALE, or float), then the frame's analog words,
//!   which this reader skips.
//!
//! What is read: POINT:USED, POINT:SCALE, POINT:RATE, POINT:UNITS,
//! POINT:LABELS (and LABELS2, LABELS3, … beyond 255 points),
//! TRIAL:ACTUAL_START_FIELD / ACTUAL_END_FIELD (frame numbers past 65535,
//! preferred over the header's 16-bit first and last frame when present).
//! The header's values stand in for missing parameters.
//!
//! A sample is a gap when its residual word is negative (bit 15 set: the
//! guide's "invalid" marker, −1 in practice), when any coordinate is not
//! finite, and — our choice, as several exporters write missing markers so —
//! when its three raw coordinates are exactly 0.
//!
//! Every size the file declares (points, frames, the parameter section, each
//! parameter's data) is checked against [`Limits`] and against the bytes
//! present before anything is allocated; every error names the file and the
//! byte offset ([`crate::mocap::ErrorKind::AtByte`], or a
//! [`crate::mocap::ErrorKind::Limit`] whose message starts with the offset).
//!
//! ## Why not `c3dio`
//! `c3dio` 0.8.0 (crates.io) reads all three processor formats, but (read
//! from its source, and a mutation run on the shared Qualisys file: 2 000
//! mutations of the header and parameter blocks gave 12 panics in a debug
//! build — `attempt to multiply with overflow` in the TRIAL field
//! arithmetic, `unwrap()` on a missing FORCE_PLATFORM:CHANNEL — and 2 in
//! release): it can panic on hostile input (`last_frame - first_frame`
//! and `data_start_block - 1` unchecked, `unwrap()`s in the force-plate
//! code), it has no limits of its own (parameter dimensions multiply up to
//! 255⁷ elements), its errors carry no byte offset, it reads analog data and
//! force plates that relmo does not need, and it copies the data section.
//! The subset relmo needs is small, so relmo reads C3D itself.

mod motion;
mod params;
pub mod write;

pub use motion::{bare_label, MarkerMotion};
use params::{read_params, Reader};

use super::error::{Ctx, ParseError, Warning};
use super::limits::{limit_error, MAX_C3D_PARAMETER_BYTES_KEY, MAX_C3D_POINTS_KEY};
use super::{Limits, Parsed};

/// The key byte 1 of every C3D file holds.
pub const C3D_KEY: u8 = 0x50;

/// Whether `bytes` look like a C3D file (byte 1 is the key 0x50).
pub fn is_c3d(bytes: &[u8]) -> bool {
    bytes.len() >= 2 && bytes[1] == C3D_KEY
}

/// The processor type of a C3D file: how its numbers are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Processor {
    /// Little-endian integers, IEEE floats (code 84).
    Intel,
    /// Little-endian integers, VAX F floats (code 85).
    Dec,
    /// Big-endian integers and IEEE floats (SGI/MIPS, code 86).
    Sgi,
}

impl Processor {
    /// The code in the 4th byte of the parameter section.
    pub fn code(self) -> u8 {
        match self {
            Processor::Intel => 84,
            Processor::Dec => 85,
            Processor::Sgi => 86,
        }
    }

    fn from_code(c: u8) -> Option<Processor> {
        match c {
            84 => Some(Processor::Intel),
            85 => Some(Processor::Dec),
            86 => Some(Processor::Sgi),
            _ => None,
        }
    }

    #[inline]
    fn i16(self, b: [u8; 2]) -> i16 {
        match self {
            Processor::Sgi => i16::from_be_bytes(b),
            _ => i16::from_le_bytes(b),
        }
    }

    #[inline]
    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Processor::Intel => f32::from_le_bytes(b),
            Processor::Sgi => f32::from_be_bytes(b),
            Processor::Dec => dec_to_f32(b),
        }
    }

    /// The bytes of `v` in this processor's 16-bit integer format.
    pub fn i16_bytes(self, v: i16) -> [u8; 2] {
        match self {
            Processor::Sgi => v.to_be_bytes(),
            _ => v.to_le_bytes(),
        }
    }

    /// The bytes of `v` in this processor's float format.
    pub fn f32_bytes(self, v: f32) -> [u8; 4] {
        match self {
            Processor::Intel => v.to_le_bytes(),
            Processor::Sgi => v.to_be_bytes(),
            Processor::Dec => f32_to_dec(v),
        }
    }
}

/// A VAX F float as stored by DEC processors (two little-endian 16-bit
/// words, the one with sign and exponent first) to IEEE.
///
/// VAX F: sign, 8-bit exponent with bias 128, 23-bit fraction with a hidden
/// leading bit after the binary point, so the value is
/// (−1)^s · (1 + f/2²³) · 2^(e − 129) (VAX-11 Architecture Reference
/// Manual; ezc3d swaps the words and divides by 4, which is the same for
/// every normal number). Exponent 0 is zero (the reserved operand, sign 1
/// with exponent 0, is read as NaN).
pub fn dec_to_f32(b: [u8; 4]) -> f32 {
    let bits = u32::from_le_bytes([b[2], b[3], b[0], b[1]]);
    let sign = bits >> 31;
    let e = ((bits >> 23) & 0xff) as i32;
    let f = bits & 0x7f_ffff;
    if e == 0 {
        return if sign == 0 { 0.0 } else { f32::NAN };
    }
    let v = (1.0 + f as f64 / 8_388_608.0) * 2f64.powi(e - 129);
    (if sign == 1 { -v } else { v }) as f32
}

/// IEEE to a VAX F float's bytes ([`dec_to_f32`]'s inverse on every value
/// VAX F can hold). Zero, subnormals and NaN give zero; values beyond VAX
/// F's range (|v| ≥ 2¹²⁷) the largest VAX F of their sign.
pub fn f32_to_dec(v: f32) -> [u8; 4] {
    let bits = v.to_bits();
    let sign = bits & 0x8000_0000;
    let e = (bits >> 23) & 0xff;
    let f = bits & 0x7f_ffff;
    if e == 0 || v.is_nan() {
        return [0; 4];
    }
    let (e, f) = if e + 2 > 255 {
        (255, 0x7f_ffff)
    } else {
        (e + 2, f)
    };
    let vax = sign | (e << 23) | f;
    let le = vax.to_le_bytes();
    [le[2], le[3], le[0], le[1]]
}

/// Reads a C3D file with the default [`Limits`].
pub fn parse_c3d(bytes: &[u8], file: &str) -> Result<Parsed<MarkerMotion>, ParseError> {
    parse_c3d_with(bytes, file, &Limits::default())
}

/// Reads a C3D file, checking every declared size against `limits` before
/// allocating. Frames the data section lacks are dropped with a warning.
pub fn parse_c3d_with(
    bytes: &[u8],
    file: &str,
    limits: &Limits,
) -> Result<Parsed<MarkerMotion>, ParseError> {
    let ctx = Ctx { file };
    let mut warnings: Vec<Warning> = Vec::new();
    let mut r = Reader {
        b: bytes,
        p: Processor::Intel,
        ctx,
    };
    if bytes.len() < 512 {
        return Err(r.at(
            bytes.len(),
            "a 512-byte C3D header",
            format!("a file of {} bytes", bytes.len()),
        ));
    }
    if bytes[1] != C3D_KEY {
        return Err(r.at(1, "the C3D key 0x50", format!("0x{:02x}", bytes[1])));
    }
    let pblock = bytes[0] as usize;
    if pblock == 0 {
        return Err(r.at(0, "the parameter section's block (1-based)", "0"));
    }
    let poff = (pblock - 1) * 512;
    let code = r.u8(poff + 3, "the parameter section's processor type")?;
    r.p = Processor::from_code(code).ok_or_else(|| {
        r.at(
            poff + 3,
            "a processor type 84 (Intel), 85 (DEC) or 86 (SGI)",
            code.to_string(),
        )
    })?;

    // Header words (in the processor's format).
    let n_points = r.u16(2, "the number of points")? as usize;
    let analog = r.u16(4, "the analog measurements per frame")? as usize;
    let first = r.u16(6, "the first frame")? as u64;
    let last = r.u16(8, "the last frame")? as u64;
    let header_scale = r.f32(12, "the point scale")?;
    let dblock = r.u16(16, "the first data block")? as usize;
    let header_rate = r.f32(20, "the frame rate")?;

    if n_points > limits.max_c3d_points {
        return Err(limit_error(
            &ctx,
            0,
            MAX_C3D_POINTS_KEY,
            format!(
                "byte 2: the header declares {n_points} points, above {MAX_C3D_POINTS_KEY} = {}",
                limits.max_c3d_points
            ),
        ));
    }
    if dblock <= pblock {
        return Err(r.at(
            16,
            format!("a first data block after the parameter block {pblock}"),
            dblock.to_string(),
        ));
    }
    let doff = (dblock - 1) * 512;
    if doff > bytes.len() {
        return Err(r.at(
            16,
            format!("a first data block within the file's {} bytes", bytes.len()),
            format!("block {dblock} (byte {doff})"),
        ));
    }
    if doff - poff > limits.max_c3d_parameter_bytes {
        return Err(limit_error(
            &ctx,
            0,
            MAX_C3D_PARAMETER_BYTES_KEY,
            format!(
                "byte 16: the parameter section is {} bytes, above {MAX_C3D_PARAMETER_BYTES_KEY} = {}",
                doff - poff,
                limits.max_c3d_parameter_bytes
            ),
        ));
    }
    let params = read_params(&r, poff, doff)?;

    if let Some((used, at)) = params.get("POINT", "USED").and_then(|p| p.count_u16(&r, 0)) {
        if used as usize != n_points {
            warnings.push(ctx.warning(
                0,
                format!("byte {at}: POINT:USED is {used}, the header says {n_points} points; the header's count is used"),
            ));
        }
    }

    // Scale: its sign decides the data format.
    let (scale, scale_at) = params
        .get("POINT", "SCALE")
        .and_then(|p| p.number(&r, 0))
        .unwrap_or((header_scale as f64, 12));
    if !(scale.is_finite() && scale != 0.0) {
        return Err(r.at(scale_at, "a finite, nonzero point scale", scale.to_string()));
    }
    let integer = scale > 0.0;

    let (fps, rate_at) = params
        .get("POINT", "RATE")
        .and_then(|p| p.number(&r, 0))
        .unwrap_or((header_rate as f64, 20));
    if !fps.is_finite() {
        return Err(r.at(rate_at, "a frame rate", fps.to_string()));
    }
    limits.check_fps(file, 0, &format!("byte {rate_at}: the frame rate"), fps)?;

    // Frames: TRIAL fields (32-bit) when present, else the header's.
    let field = |name: &str| -> Option<u64> {
        let p = params.get("TRIAL", name)?;
        let lo = p.count_u16(&r, 0)?.0 as u64;
        let hi = p.count_u16(&r, 1)?.0 as u64;
        Some(lo + (hi << 16))
    };
    let (first, declared, frames_at) =
        match (field("ACTUAL_START_FIELD"), field("ACTUAL_END_FIELD")) {
            (Some(s), Some(e)) if e >= s => (
                s,
                e - s + 1,
                params.get("TRIAL", "ACTUAL_END_FIELD").map_or(8, |p| p.at),
            ),
            _ if last >= first => (first, last - first + 1, 8),
            _ => {
                return Err(r.at(
                    8,
                    format!("a last frame at or after the first frame {first}"),
                    last.to_string(),
                ));
            }
        };
    let (cap, key) = limits.frame_cap(n_points.saturating_mul(3), 0);
    if declared > cap as u64 {
        return Err(limits.frames_error(
            &ctx,
            0,
            key,
            &format!("byte {frames_at}: the file declares {declared} frames of {n_points} points"),
            n_points * 3,
            0,
        ));
    }
    let declared = declared as usize;
    let word = if integer { 2 } else { 4 };
    let point_bytes = 4 * word;
    let frame_bytes = n_points * point_bytes + analog * word;
    // no point and no analog word: frames take no bytes, the header's count stands
    let n_frames = match (bytes.len() - doff).checked_div(frame_bytes) {
        None => declared,
        Some(avail) => {
            if avail < declared {
                warnings.push(ctx.warning(
                    0,
                    format!(
                    "byte {}: the file ends after {avail} of its {declared} frames; {avail} kept",
                    doff + avail * frame_bytes
                ),
                ));
            }
            avail.min(declared)
        }
    };

    // Labels.
    let mut labels: Vec<String> = Vec::with_capacity(n_points);
    for k in 1.. {
        if labels.len() >= n_points {
            break;
        }
        let name = if k == 1 {
            "LABELS".to_string()
        } else {
            format!("LABELS{k}")
        };
        match params.get("POINT", &name) {
            Some(p) => {
                let s = p.strings(n_points - labels.len());
                if s.is_empty() {
                    break;
                }
                labels.extend(s);
            }
            None => break,
        }
    }
    for i in labels.len()..n_points {
        labels.push(format!("M{:03}", i + 1));
    }
    let units = params
        .get("POINT", "UNITS")
        .and_then(|p| p.strings(1).into_iter().next())
        .filter(|u| !u.is_empty())
        .unwrap_or_else(|| "mm".to_string());

    let mut m = MarkerMotion::new(fps, labels, &units, n_frames);
    m.first_frame = first;
    m.processor = Some(r.p);
    m.integer = integer;
    m.analog_per_frame = analog;
    let data = &bytes[doff..doff + n_frames * frame_bytes];
    let s = scale.abs() as f32;
    let nonfinite = match (r.p, integer) {
        (Processor::Intel, true) => {
            decode(&mut m, data, frame_bytes, int_point(s, i16::from_le_bytes))
        }
        (Processor::Dec, true) => {
            decode(&mut m, data, frame_bytes, int_point(s, i16::from_le_bytes))
        }
        (Processor::Sgi, true) => {
            decode(&mut m, data, frame_bytes, int_point(s, i16::from_be_bytes))
        }
        (Processor::Intel, false) => {
            decode(&mut m, data, frame_bytes, float_point(f32::from_le_bytes))
        }
        (Processor::Sgi, false) => {
            decode(&mut m, data, frame_bytes, float_point(f32::from_be_bytes))
        }
        (Processor::Dec, false) => decode(&mut m, data, frame_bytes, float_point(dec_to_f32)),
    };
    if nonfinite > 0 {
        warnings.push(ctx.warning(
            0,
            format!(
                "{nonfinite} samples have coordinates that are not finite numbers; read as gaps"
            ),
        ));
    }
    Ok(Parsed { value: m, warnings })
}

/// A decoder of one integer point (8 bytes): coordinates × `scale`, and
/// the residual word.
#[inline]
fn int_point(scale: f32, i16_of: fn([u8; 2]) -> i16) -> impl Fn(&[u8]) -> ([f32; 3], i32) {
    move |b: &[u8]| {
        let w = |k: usize| i16_of([b[2 * k], b[2 * k + 1]]);
        (
            [
                w(0) as f32 * scale,
                w(1) as f32 * scale,
                w(2) as f32 * scale,
            ],
            w(3) as i32,
        )
    }
}

/// A decoder of one float point (16 bytes): coordinates, and the residual
/// word (the 4th float as an integer; NaN as −1).
#[inline]
fn float_point(f32_of: fn([u8; 4]) -> f32) -> impl Fn(&[u8]) -> ([f32; 3], i32) {
    move |b: &[u8]| {
        let w = |k: usize| f32_of([b[4 * k], b[4 * k + 1], b[4 * k + 2], b[4 * k + 3]]);
        let r = w(3);
        let r = if r.is_nan() { -1 } else { r as i32 };
        ([w(0), w(1), w(2)], r)
    }
}

/// Decodes every point of every frame into `m`; returns the number of
/// samples with non-finite coordinates (read as gaps).
fn decode(
    m: &mut MarkerMotion,
    data: &[u8],
    frame_bytes: usize,
    point: impl Fn(&[u8]) -> ([f32; 3], i32),
) -> usize {
    let n = m.labels.len();
    if n == 0 || frame_bytes == 0 {
        return 0;
    }
    let point_bytes = if m.integer { 8 } else { 16 };
    let mut nonfinite = 0;
    for ((frame, pts), val) in data
        .chunks_exact(frame_bytes)
        .zip(m.points.chunks_exact_mut(n))
        .zip(m.valid.chunks_exact_mut(n))
    {
        for ((b, p), v) in frame
            .chunks_exact(point_bytes)
            .zip(pts.iter_mut())
            .zip(val.iter_mut())
        {
            let (xyz, res) = point(b);
            let finite = xyz.iter().all(|c| c.is_finite());
            nonfinite += usize::from(!finite);
            let ok = finite && res >= 0 && res & 0x8000 == 0 && xyz != [0.0; 3];
            *v = ok;
            *p = if ok { xyz } else { [0.0; 3] };
        }
    }
    nonfinite
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dec_floats_decode_known_values_and_round_trip() {
        // 1.0 in VAX F is 0x4080 0000 (sign/exponent word first).
        assert_eq!(dec_to_f32([0x80, 0x40, 0, 0]), 1.0);
        assert_eq!(dec_to_f32([0x80, 0xc0, 0, 0]), -1.0);
        assert_eq!(dec_to_f32([0, 0, 0, 0]), 0.0);
        for v in [1.0f32, -2.5, 1234.5678, 1e-30, -3e30, 0.1, 200.0] {
            assert_eq!(dec_to_f32(f32_to_dec(v)), v, "{v}");
        }
    }

    #[test]
    fn gaps_are_filled_only_when_short_and_bounded() {
        let mut m = MarkerMotion::new(100.0, vec!["A".into()], "mm", 10);
        for t in [0, 3, 4, 9] {
            m.set(t, 0, Some([t as f32, 0.0, 0.0]));
        }
        // Gap 1..3 (2 frames) is filled; 5..9 (4 frames) is not with max 3.
        assert_eq!(m.fill_gaps(3), 2);
        assert_eq!(m.get(1, 0), Some([1.0, 0.0, 0.0]));
        assert_eq!(m.get(2, 0), Some([2.0, 0.0, 0.0]));
        assert_eq!(m.get(5, 0), None);
        assert_eq!(m.fill_gaps(4), 4);
        assert_eq!(m.get(7, 0), Some([7.0, 0.0, 0.0]));
        assert_eq!(m.n_gaps(), 0);
    }

    #[test]
    fn labels_match_with_or_without_a_subject_prefix() {
        let m = MarkerMotion::new(100.0, vec!["Bob:LASI".into(), "RASI".into()], "mm", 0);
        assert_eq!(m.index_of("LASI"), Some(0));
        assert_eq!(m.index_of("rasi"), Some(1));
        assert_eq!(m.index_of("LPSI"), None);
        assert_eq!(m.metres_per_unit(), Some(0.001));
    }
}
