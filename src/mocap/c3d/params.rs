//! The C3D parameter section: groups and parameters, read in place, and
//! the byte reader with the file's processor format.

use super::Processor;
use crate::mocap::error::{Ctx, ErrorKind, ParseError};

/// One parameter of the parameter section: where it is and its raw data.
#[derive(Debug, Clone)]
pub(super) struct Param<'a> {
    pub(super) group: u8,
    pub(super) name: &'a [u8],
    pub(super) kind: i8,
    pub(super) dims: &'a [u8],
    pub(super) data: &'a [u8],
    /// Offset of `data` in the file.
    pub(super) at: usize,
}

/// The reader's view of the file: bytes, processor, error context.
pub(super) struct Reader<'a> {
    pub(super) b: &'a [u8],
    pub(super) p: Processor,
    pub(super) ctx: Ctx<'a>,
}

impl<'a> Reader<'a> {
    pub(super) fn at(
        &self,
        offset: usize,
        expected: impl Into<String>,
        found: impl Into<String>,
    ) -> ParseError {
        self.ctx.err(
            0,
            ErrorKind::AtByte {
                offset: offset as u64,
                expected: expected.into(),
                found: found.into(),
            },
        )
    }

    fn bytes<const N: usize>(&self, off: usize, what: &str) -> Result<[u8; N], ParseError> {
        self.b
            .get(off..off.saturating_add(N))
            .and_then(|s| s.try_into().ok())
            .ok_or_else(|| {
                let end = self.b.len();
                let what = if off > end {
                    format!("{what} (at byte {off})")
                } else {
                    what.to_string()
                };
                self.at(off.min(end), what, "the end of the file")
            })
    }

    pub(super) fn u8(&self, off: usize, what: &str) -> Result<u8, ParseError> {
        Ok(self.bytes::<1>(off, what)?[0])
    }

    pub(super) fn i16(&self, off: usize, what: &str) -> Result<i16, ParseError> {
        Ok(self.p.i16(self.bytes(off, what)?))
    }

    pub(super) fn u16(&self, off: usize, what: &str) -> Result<u16, ParseError> {
        Ok(self.i16(off, what)? as u16)
    }

    pub(super) fn f32(&self, off: usize, what: &str) -> Result<f32, ParseError> {
        Ok(self.p.f32(self.bytes(off, what)?))
    }
}

impl Param<'_> {
    fn elem_size(&self) -> usize {
        self.kind.unsigned_abs() as usize
    }

    /// Element `i` as a number (bytes unsigned, int16 as written, floats),
    /// and its offset in the file.
    pub(super) fn number(&self, r: &Reader<'_>, i: usize) -> Option<(f64, usize)> {
        let s = self.elem_size();
        let b = self.data.get(i * s..(i + 1) * s)?;
        let at = self.at + i * s;
        let v = match self.kind {
            1 => b[0] as f64,
            2 => r.p.i16([b[0], b[1]]) as f64,
            4 => r.p.f32([b[0], b[1], b[2], b[3]]) as f64,
            _ => return None,
        };
        Some((v, at))
    }

    /// Element `i` read as an unsigned 16-bit count (int16 parameters hold
    /// counts up to 65535 in two's complement).
    pub(super) fn count_u16(&self, r: &Reader<'_>, i: usize) -> Option<(f64, usize)> {
        let (v, at) = self.number(r, i)?;
        Some((
            if self.kind == 2 && v < 0.0 {
                v + 65536.0
            } else {
                v
            },
            at,
        ))
    }

    /// The strings of a char parameter: rows of the first dimension's length.
    pub(super) fn strings(&self, max: usize) -> Vec<String> {
        if self.kind != -1 {
            return Vec::new();
        }
        let len = match self.dims.len() {
            0 | 1 => self.data.len(),
            _ => self.dims[0] as usize,
        };
        if len == 0 {
            return Vec::new();
        }
        self.data
            .chunks(len)
            .take(max)
            .map(|c| {
                String::from_utf8_lossy(c)
                    .trim_end_matches([' ', '\0'])
                    .trim_start()
                    .to_string()
            })
            .collect()
    }
}

/// The parameter section: groups (id, name) and parameters.
pub(super) struct Params<'a> {
    pub(super) groups: Vec<(u8, &'a [u8])>,
    pub(super) params: Vec<Param<'a>>,
}

impl<'a> Params<'a> {
    pub(super) fn get(&self, group: &str, name: &str) -> Option<&Param<'a>> {
        let g = self
            .groups
            .iter()
            .find(|(_, n)| n.eq_ignore_ascii_case(group.as_bytes()))?
            .0;
        self.params
            .iter()
            .find(|p| p.group == g && p.name.eq_ignore_ascii_case(name.as_bytes()))
    }
}

/// Reads the groups and parameters between `start` (the section's first
/// byte) and `end` (exclusive).
pub(super) fn read_params<'a>(
    r: &Reader<'a>,
    start: usize,
    end: usize,
) -> Result<Params<'a>, ParseError> {
    let b = &r.b[..end];
    let mut out = Params {
        groups: Vec::new(),
        params: Vec::new(),
    };
    let mut pos = start + 4;
    while pos + 2 <= end {
        let nlen = b[pos] as i8;
        if nlen == 0 {
            break;
        }
        let id = b[pos + 1] as i8;
        if id == 0 {
            return Err(r.at(pos + 1, "a group or parameter id other than 0", "0"));
        }
        let n = nlen.unsigned_abs() as usize;
        let name_at = pos + 2;
        let name = b.get(name_at..name_at + n).ok_or_else(|| {
            r.at(
                name_at,
                format!("a name of {n} characters"),
                "the end of the parameter section",
            )
        })?;
        let off_at = name_at + n;
        if off_at + 2 > end {
            return Err(r.at(
                off_at,
                "the offset to the next parameter",
                "the end of the parameter section",
            ));
        }
        let next = r.i16(off_at, "the offset to the next parameter")?;
        if id < 0 {
            out.groups.push((id.unsigned_abs(), name));
        } else {
            let kind = r.u8(off_at + 2, "a parameter type")? as i8;
            if !matches!(kind, -1 | 1 | 2 | 4) {
                return Err(r.at(
                    off_at + 2,
                    "a parameter type -1, 1, 2 or 4",
                    kind.to_string(),
                ));
            }
            let nd = r.u8(off_at + 3, "a number of dimensions")? as usize;
            let dims_at = off_at + 4;
            let dims = b.get(dims_at..dims_at + nd).ok_or_else(|| {
                r.at(
                    dims_at,
                    format!("{nd} dimensions"),
                    "the end of the parameter section",
                )
            })?;
            let data_at = dims_at + nd;
            let count = dims.iter().fold(1u64, |a, &d| a.saturating_mul(d as u64));
            let len = count.saturating_mul(kind.unsigned_abs() as u64);
            let avail = end.saturating_sub(data_at) as u64;
            if len > avail {
                return Err(r.at(
                    data_at,
                    format!("{len} bytes of parameter data (dimensions {dims:?})"),
                    format!("{avail} bytes left in the parameter section"),
                ));
            }
            let data = &b[data_at..data_at + len as usize];
            out.params.push(Param {
                group: id as u8,
                name,
                kind,
                dims,
                data,
                at: data_at,
            });
        }
        if next == 0 {
            break;
        }
        if next < 0 {
            return Err(r.at(
                off_at,
                "a positive offset to the next parameter",
                next.to_string(),
            ));
        }
        pos = off_at + next as usize;
    }
    Ok(out)
}
