//! Byte-level text reading shared by the parsers.
//!
//! Mocap files are read as bytes, never as UTF-8 (HDM05 AMC headers hold a
//! Latin-1 byte, algorithms.md correction 9). Lines end in LF or CRLF, mixed
//! freely. Numbers are read by [`parse_f64`], which gives exactly the value
//! `str::parse::<f64>` gives, on a fast path for the plain decimals that
//! mocap files are made of.

use super::error::{Ctx, ErrorKind, ParseError};

/// Lines of a byte buffer with their 1-based numbers; a trailing CR is cut off.
pub(crate) struct Lines<'a> {
    rest: &'a [u8],
    line: usize,
}

impl<'a> Lines<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        Lines {
            rest: bytes,
            line: 0,
        }
    }

    /// The number of the line returned last (0 before the first).
    pub fn line(&self) -> usize {
        self.line
    }

    /// Bytes not read yet.
    pub fn remaining(&self) -> usize {
        self.rest.len()
    }

    /// The bytes not read yet, starting at the next line.
    #[inline]
    pub fn rest(&self) -> &'a [u8] {
        self.rest
    }

    /// Skips `n` bytes that a caller read as one whole line, newline included.
    #[inline]
    pub fn skip_line(&mut self, n: usize) {
        debug_assert!(n <= self.rest.len() && self.rest[n - 1] == b'\n');
        self.rest = &self.rest[n..];
        self.line += 1;
    }
}

impl<'a> Iterator for Lines<'a> {
    type Item = (usize, &'a [u8]);

    #[inline]
    fn next(&mut self) -> Option<Self::Item> {
        if self.rest.is_empty() {
            return None;
        }
        let (mut line, rest) = match memchr::memchr(b'\n', self.rest) {
            Some(i) => (&self.rest[..i], &self.rest[i + 1..]),
            None => (self.rest, &self.rest[self.rest.len()..]),
        };
        if let [head @ .., b'\r'] = line {
            line = head;
        }
        self.rest = rest;
        self.line += 1;
        Some((self.line, line))
    }
}

/// Blank bytes: space, tab, CR, LF, vertical tab, form feed.
static SPACE: [bool; 256] = {
    let mut t = [false; 256];
    t[b' ' as usize] = true;
    t[b'\t' as usize] = true;
    t[b'\r' as usize] = true;
    t[b'\n' as usize] = true;
    t[0x0b] = true;
    t[0x0c] = true;
    t
};

#[inline(always)]
pub(crate) fn is_space(b: u8) -> bool {
    SPACE[b as usize]
}

/// Whitespace-separated tokens of one line.
#[derive(Clone)]
pub(crate) struct Tokens<'a> {
    rest: &'a [u8],
}

impl<'a> Tokens<'a> {
    #[inline]
    pub fn new(line: &'a [u8]) -> Self {
        Tokens { rest: line }
    }

    /// The bytes not yet tokenised.
    #[inline]
    pub fn rest(&self) -> &'a [u8] {
        self.rest
    }
}

impl<'a> Iterator for Tokens<'a> {
    type Item = &'a [u8];

    #[inline]
    fn next(&mut self) -> Option<&'a [u8]> {
        let mut i = 0;
        let r = self.rest;
        while i < r.len() && is_space(r[i]) {
            i += 1;
        }
        if i == r.len() {
            self.rest = &r[r.len()..];
            return None;
        }
        let start = i;
        while i < r.len() && !is_space(r[i]) {
            i += 1;
        }
        self.rest = &r[i..];
        Some(&r[start..i])
    }
}

/// The line without leading and trailing whitespace.
#[inline]
pub(crate) fn trim(line: &[u8]) -> &[u8] {
    match (line.first(), line.last()) {
        (Some(&a), Some(&b)) if !is_space(a) && !is_space(b) => return line,
        _ => {}
    }
    let mut s = 0;
    let mut e = line.len();
    while s < e && is_space(line[s]) {
        s += 1;
    }
    while e > s && is_space(line[e - 1]) {
        e -= 1;
    }
    &line[s..e]
}

/// A token for an error message: lossy UTF-8, shortened to 40 characters.
pub(crate) fn show(tok: &[u8]) -> String {
    let s = String::from_utf8_lossy(tok);
    if s.chars().count() > 40 {
        let mut t: String = s.chars().take(40).collect();
        t.push('…');
        t
    } else {
        s.into_owned()
    }
}

/// Lossy UTF-8 name (names in mocap files are ASCII in practice).
pub(crate) fn name(tok: &[u8]) -> String {
    String::from_utf8_lossy(tok).into_owned()
}

const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// Parses a decimal number exactly as `str::parse::<f64>` does: plain
/// decimals on the fast path of [`fast_decimal`], everything else (a `+`
/// sign, more than 18 digits, exponents beyond ±22, `nan`, `inf`) by the
/// standard library. Returns `None` for anything that is not a number; NaN
/// and infinities are returned as such (callers reject them with [`number`]).
#[inline]
pub(crate) fn parse_f64(tok: &[u8]) -> Option<f64> {
    match fast_decimal(tok, 0) {
        Some((v, end)) if end == tok.len() => Some(v),
        _ => slow(tok),
    }
}

/// Reads a plain decimal (`-12.345`, `7.6e-016`) starting at `bytes[i]` and
/// ending at a blank or the end, exactly as `str::parse::<f64>` would.
///
/// Clinger's fast path: when the decimal mantissa fits in 53 bits and the
/// power of ten in ±22, one IEEE multiplication or division of two exact
/// doubles is correctly rounded, so the result equals the full algorithm's. Returns the value and the index after it, or `None` when the token
/// is anything else (the caller then takes the careful path).
#[inline(always)]
pub(crate) fn fast_decimal(bytes: &[u8], mut i: usize) -> Option<(f64, usize)> {
    let n = bytes.len();
    let neg = bytes.get(i) == Some(&b'-');
    if neg {
        i += 1;
    }
    let mut mant: u64 = 0;
    let start = i;
    while i < n {
        let d = bytes[i].wrapping_sub(b'0');
        if d > 9 {
            break;
        }
        // Wrapping: a token this long is rejected below (n_digits > 18).
        mant = mant.wrapping_mul(10).wrapping_add(d as u64);
        i += 1;
    }
    let int_digits = i - start;
    let mut frac = 0usize;
    if i < n && bytes[i] == b'.' {
        i += 1;
        let fs = i;
        while i < n {
            let d = bytes[i].wrapping_sub(b'0');
            if d > 9 {
                break;
            }
            mant = mant.wrapping_mul(10).wrapping_add(d as u64);
            i += 1;
        }
        frac = i - fs;
    }
    let n_digits = int_digits + frac;
    // Leading zeros count here, so this is conservative: 18 digits always fit.
    if n_digits == 0 || n_digits > 18 {
        return None;
    }
    let frac = frac as i32;
    let mut exp10 = -frac;
    if i < n && (bytes[i] | 0x20) == b'e' {
        i += 1;
        let eneg = match bytes.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let es = i;
        let mut e = 0i32;
        while i < n && bytes[i].is_ascii_digit() && i - es < 4 {
            e = e * 10 + (bytes[i] - b'0') as i32;
            i += 1;
        }
        if i == es {
            return None;
        }
        exp10 += if eneg { -e } else { e };
    }
    if i < n && !matches!(bytes[i], b' ' | b'\t' | b'\r') {
        return None;
    }
    if mant > (1u64 << 53) || !(-22..=22).contains(&exp10) {
        return None;
    }
    let m = mant as f64;
    let v = if exp10 >= 0 {
        m * POW10[exp10 as usize]
    } else {
        m / POW10[(-exp10) as usize]
    };
    Some((if neg { -v } else { v }, i))
}

#[cold]
fn slow(tok: &[u8]) -> Option<f64> {
    std::str::from_utf8(tok).ok()?.parse::<f64>().ok()
}

/// Parses a finite number or says what was expected.
#[inline]
pub(crate) fn number(
    ctx: &Ctx<'_>,
    line: usize,
    tok: &[u8],
    expected: &'static str,
) -> Result<f64, ParseError> {
    match parse_f64(tok) {
        Some(v) if v.is_finite() => Ok(v),
        Some(_) => Err(ctx.err(line, ErrorKind::NonFinite { token: show(tok) })),
        None => Err(ctx.err(
            line,
            ErrorKind::InvalidNumber {
                token: show(tok),
                expected,
            },
        )),
    }
}

/// Reads exactly `N` finite numbers from `toks`.
pub(crate) fn numbers<const N: usize>(
    ctx: &Ctx<'_>,
    line: usize,
    toks: &mut Tokens<'_>,
    what: &str,
) -> Result<[f64; N], ParseError> {
    let mut out = [0.0; N];
    for (k, slot) in out.iter_mut().enumerate() {
        let tok = toks.next().ok_or_else(|| {
            ctx.expected(
                line,
                format!("{N} numbers after \"{what}\""),
                format!("{k}"),
            )
        })?;
        *slot = number(ctx, line, tok, "a number")?;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_handle_mixed_endings() {
        let v: Vec<_> = Lines::new(b"a\r\nb\nc\r\n\nd").collect();
        assert_eq!(
            v,
            vec![
                (1, &b"a"[..]),
                (2, &b"b"[..]),
                (3, &b"c"[..]),
                (4, &b""[..]),
                (5, &b"d"[..])
            ]
        );
    }

    #[test]
    fn tokens_split_on_any_whitespace() {
        let v: Vec<_> = Tokens::new(b"  root\t1.5 -2 \r").collect();
        assert_eq!(v, vec![&b"root"[..], b"1.5", b"-2"]);
    }

    #[test]
    fn fast_float_equals_std_on_tricky_inputs() {
        let cases = [
            "0",
            "-0",
            "1",
            "-12.3456",
            "168.3",
            "7.62852e-016",
            "1.5367e-011",
            "-1.27222e-014",
            "0.1",
            "0.2",
            "0.3",
            "123456789012345678",
            "1234567890123456789012",
            "9007199254740993",
            "1e22",
            "1e23",
            "4.9e-324",
            "1.7976931348623157e308",
            ".5",
            "5.",
            "+3.25",
            "1E5",
            "0.000000000000000000000000001",
            "99999999999999999999.5",
        ];
        for c in cases {
            let expect: f64 = c.parse().unwrap();
            let got = parse_f64(c.as_bytes()).unwrap();
            assert_eq!(got.to_bits(), expect.to_bits(), "{c}");
        }
        for bad in ["", "-", "abc", "1.2.3", "1e", "--1", "1x"] {
            assert_eq!(parse_f64(bad.as_bytes()), None, "{bad}");
        }
        assert!(parse_f64(b"nan").unwrap().is_nan());
        for c in cases {
            if let Some((v, end)) = fast_decimal(c.as_bytes(), 0) {
                assert_eq!(end, c.len());
                assert_eq!(v.to_bits(), c.parse::<f64>().unwrap().to_bits(), "{c}");
            }
        }
        for bad in ["", "-", "abc", "1.2.3", "1e", "--1", "1x", "+", "."] {
            assert_eq!(fast_decimal(bad.as_bytes(), 0), None, "{bad}");
        }
    }

    proptest::proptest! {
        #[test]
        fn fast_float_matches_std(mant in -10_000_000_000i64..10_000_000_000, scale in 0u32..12, exp in -30i32..30, with_exp: bool) {
            let s = if with_exp {
                format!("{}e{}", mant as f64 / 10f64.powi(scale as i32), exp)
            } else {
                let d = 10i64.pow(scale);
                format!("{}{}.{:0width$}", if mant < 0 { "-" } else { "" }, mant.abs() / d, mant.abs() % d, width = scale as usize)
            };
            let expect: f64 = s.parse().unwrap();
            proptest::prop_assert_eq!(parse_f64(s.as_bytes()).unwrap().to_bits(), expect.to_bits(), "{}", s);
            if let Some((v, end)) = fast_decimal(s.as_bytes(), 0) {
                proptest::prop_assert_eq!(end, s.len());
                proptest::prop_assert_eq!(v.to_bits(), expect.to_bits(), "{}", s);
            }
        }
    }
}
