//! A small C3D writer: a header, the POINT, ANALOG and TRIAL groups, point
//! data (integer or float) and analog words, in any processor format.
//!
//! It writes what [`super::parse_c3d`] reads (layout as in the reader's
//! module doc); the tests use it for round trips, mutations and synthetic
//! markers, `relmo-bench parse` for its C3D figures.

use super::{MarkerMotion, Processor};

/// How to write a file.
#[derive(Debug, Clone)]
pub struct WriteOptions {
    /// Processor format of every number.
    pub processor: Processor,
    /// `Some(scale)` for 16-bit integer data (coordinates ÷ scale, rounded
    /// and clamped), `None` for floats (POINT:SCALE is then −`float_scale`).
    pub integer_scale: Option<f32>,
    /// |POINT:SCALE| of float files (it scales residuals only).
    pub float_scale: f32,
    /// Analog words per frame (written as a fixed pattern).
    pub analog_per_frame: u16,
    /// The first frame's number.
    pub first_frame: u32,
}

impl Default for WriteOptions {
    fn default() -> WriteOptions {
        WriteOptions {
            processor: Processor::Intel,
            integer_scale: None,
            float_scale: 0.1,
            analog_per_frame: 0,
            first_frame: 1,
        }
    }
}

/// One parameter's data.
enum Data<'a> {
    Int(&'a [i16]),
    Float(&'a [f32]),
    /// Strings padded to one length: dims `[len, count]`.
    Chars(&'a [String]),
}

/// The bytes of the parameter section (after its 4-byte head).
struct Section {
    p: Processor,
    out: Vec<u8>,
}

impl Section {
    fn group(&mut self, id: i8, name: &str) {
        self.out.push(name.len() as u8);
        self.out.push((-id) as u8);
        self.out.extend_from_slice(name.as_bytes());
        self.out.extend_from_slice(&self.p.i16_bytes(3));
        self.out.push(0); // description length
    }

    fn param(&mut self, group: i8, name: &str, data: Data<'_>) {
        let mut body = Vec::new();
        match data {
            Data::Int(v) => {
                body.push(2u8);
                dims(&mut body, &[v.len()]);
                for x in v {
                    body.extend_from_slice(&self.p.i16_bytes(*x));
                }
            }
            Data::Float(v) => {
                body.push(4u8);
                dims(&mut body, &[v.len()]);
                for x in v {
                    body.extend_from_slice(&self.p.f32_bytes(*x));
                }
            }
            Data::Chars(v) => {
                body.push(0xff); // -1
                let len = v.iter().map(|s| s.len()).max().unwrap_or(0).max(1);
                body.push(2);
                body.push(len as u8);
                body.push(v.len() as u8);
                for s in v {
                    body.extend_from_slice(s.as_bytes());
                    body.extend(std::iter::repeat_n(b' ', len - s.len()));
                }
            }
        }
        body.push(0); // description length
        self.out.push(name.len() as u8);
        self.out.push(group as u8);
        self.out.extend_from_slice(name.as_bytes());
        self.out
            .extend_from_slice(&self.p.i16_bytes((body.len() + 2) as i16));
        self.out.extend_from_slice(&body);
    }
}

/// A scalar (no dimensions) for one element, else one dimension.
fn dims(body: &mut Vec<u8>, d: &[usize]) {
    if d == [1] {
        body.push(0);
    } else {
        body.push(d.len() as u8);
        body.extend(d.iter().map(|&x| x as u8));
    }
}

/// Writes `m` as a C3D file. Labels longer than 255 bytes, more than
/// 65535 markers or analog words are a programming error of the caller.
pub fn write_c3d(m: &MarkerMotion, o: &WriteOptions) -> Vec<u8> {
    let p = o.processor;
    let n = m.n_markers();
    let n_frames = m.n_frames();
    let scale = match o.integer_scale {
        Some(s) => s,
        None => -o.float_scale.abs(),
    };
    let first = o.first_frame;
    let last = first as u64 + n_frames as u64 - 1;
    let last16 = last.min(65535) as u16;
    let first16 = first.min(65535) as u16;

    // Parameter section (block 2 on).
    let mut s = Section { p, out: Vec::new() };
    s.group(1, "POINT");
    s.group(2, "ANALOG");
    s.group(3, "TRIAL");
    s.param(1, "USED", Data::Int(&[n as u16 as i16]));
    s.param(1, "SCALE", Data::Float(&[scale]));
    s.param(1, "RATE", Data::Float(&[m.fps() as f32]));
    s.param(1, "FRAMES", Data::Int(&[n_frames.min(65535) as u16 as i16]));
    s.param(1, "UNITS", Data::Chars(&[m.units().to_string()]));
    for (k, chunk) in m.labels().chunks(255).enumerate() {
        let name = if k == 0 {
            "LABELS".to_string()
        } else {
            format!("LABELS{}", k + 1)
        };
        s.param(1, &name, Data::Chars(chunk));
    }
    s.param(2, "USED", Data::Int(&[o.analog_per_frame as i16]));
    s.param(2, "RATE", Data::Float(&[m.fps() as f32]));
    let field = |v: u64| [(v & 0xffff) as u16 as i16, (v >> 16) as u16 as i16];
    s.param(3, "ACTUAL_START_FIELD", Data::Int(&field(first as u64)));
    s.param(3, "ACTUAL_END_FIELD", Data::Int(&field(last)));
    let mut params = vec![1u8, 0x50, 0, p.code()];
    params.extend_from_slice(&s.out);
    params.push(0); // a zero name length ends the section
    let blocks = params.len().div_ceil(512);
    params.resize(blocks * 512, 0);
    params[2] = blocks as u8;
    let data_block = 2 + blocks;

    // Header (block 1).
    let mut h = vec![0u8; 512];
    h[0] = 2;
    h[1] = 0x50;
    let put16 = |h: &mut [u8], word: usize, v: i16| {
        h[word * 2..word * 2 + 2].copy_from_slice(&p.i16_bytes(v))
    };
    let putf = |h: &mut [u8], word: usize, v: f32| {
        h[word * 2..word * 2 + 4].copy_from_slice(&p.f32_bytes(v))
    };
    put16(&mut h, 1, n as u16 as i16);
    put16(&mut h, 2, o.analog_per_frame as i16);
    put16(&mut h, 3, first16 as i16);
    put16(&mut h, 4, last16 as i16);
    put16(&mut h, 5, 10);
    putf(&mut h, 6, scale);
    put16(&mut h, 8, data_block as u16 as i16);
    put16(&mut h, 9, i16::from(o.analog_per_frame > 0));
    putf(&mut h, 10, m.fps() as f32);

    let mut out = h;
    out.extend_from_slice(&params);
    let residual = |ok: bool| -> i16 {
        if ok {
            // Seen by cameras 1 and 2, residual 1 scale unit.
            0x0301
        } else {
            -1
        }
    };
    for t in 0..n_frames {
        let (pts, valid) = m.frame(t);
        for (q, &ok) in pts.iter().zip(valid) {
            match o.integer_scale {
                Some(sc) => {
                    for &c in q {
                        let v = if ok {
                            (c / sc).round().clamp(-32768.0, 32767.0) as i16
                        } else {
                            0
                        };
                        out.extend_from_slice(&p.i16_bytes(v));
                    }
                    out.extend_from_slice(&p.i16_bytes(residual(ok)));
                }
                None => {
                    for &c in q {
                        out.extend_from_slice(&p.f32_bytes(if ok { c } else { 0.0 }));
                    }
                    out.extend_from_slice(&p.f32_bytes(residual(ok) as f32));
                }
            }
        }
        for a in 0..o.analog_per_frame {
            let v = (a as i16).wrapping_mul(97).wrapping_add(t as i16);
            match o.integer_scale {
                Some(_) => out.extend_from_slice(&p.i16_bytes(v)),
                None => out.extend_from_slice(&p.f32_bytes(v as f32)),
            }
        }
    }
    out
}
