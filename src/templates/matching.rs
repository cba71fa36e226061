//! Subsequence DTW of a quantised MT against a feature matrix (seed §5.4,
//! algorithms.md §7.4) and hit extraction (§7.5).
//!
//! The local cost is c^Q of seed eq. (1.9) with the toolbox's weighting and
//! normalisation (§7.4): for template column i (after expanding the MT by
//! its weights to length n, weights a_i) and database frame j,
//!
//! ```text
//! c(i, j) = (#mismatching consistent bits / n) · (a_i + 1) / (2 · max(1, #consistent bits))
//! ```
//!
//! computed as `popcount((ones_i ^ F_j) & care_i)`. The DP is
//! D(0, j) = c(0, j) (free start) and, for i ≥ 1,
//! D(i, j) = min over the steps (1,1), (1,2), (2,1) of D(i − di, j − dj)
//! plus w · c(i, j) with w = 1, 1, 2; ties go to the first step in that
//! order. Δ_C(j) = D(n − 1, j). Each cell also carries the database frame
//! where its path starts, so a hit needs no backtracking table: memory is
//! O(n) per document.
//!
//! [`Matcher`] is the fast implementation; [`reference_curve`] is the
//! straightforward float version with a full table, for tests.

use super::template::QuantizedTemplate;
use crate::cancel::{Cancel, Cancelled};

/// Δ_C of one template over one document (§7.4): `values[j]` = D(n − 1, j),
/// the cost of the best match ending at frame j (`f64::INFINITY` where no
/// path ends), and `starts[j]` its first frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct DistanceCurve {
    /// Δ_C per frame.
    pub values: Vec<f64>,
    /// Start frame of the best path ending at each frame.
    pub starts: Vec<u32>,
}

impl DistanceCurve {
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.values.len()
    }

    /// `true` for an empty document.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// The smallest Δ value and its frame (first on ties), or `None` when no
    /// frame has a finite value.
    pub fn min(&self) -> Option<(usize, f64)> {
        let mut best: Option<(usize, f64)> = None;
        for (j, &v) in self.values.iter().enumerate() {
            if v.is_finite() && best.is_none_or(|(_, b)| v < b) {
                best = Some((j, v));
            }
        }
        best
    }
}

/// A match of a template in one document: frames (0-based, inclusive, at
/// the matrix's rate, 30 Hz) and its cost Δ_C(end_frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchHit {
    /// First frame of the match.
    pub start_frame: usize,
    /// Last frame of the match.
    pub end_frame: usize,
    /// Δ_C at `end_frame`.
    pub cost: f64,
}

/// Parameters of hit extraction (§7.5); the defaults are the toolbox's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HitParams {
    /// Cost threshold τ (0.1).
    pub tau: f64,
    /// Most hits (500).
    pub max_hits: usize,
    /// Start claim before a hit's start, fraction of its length (0.1).
    pub start_backward: f64,
    /// Start claim after a hit's start (0.5).
    pub start_forward: f64,
    /// Δ suppression before a hit's end (0.5).
    pub end_backward: f64,
    /// Δ suppression after a hit's end (0.1).
    pub end_forward: f64,
}

impl Default for HitParams {
    fn default() -> HitParams {
        HitParams {
            tau: 0.1,
            max_hits: 500,
            start_backward: 0.1,
            start_forward: 0.5,
            end_backward: 0.5,
            end_forward: 0.1,
        }
    }
}

impl HitParams {
    /// The defaults with threshold `tau`.
    pub fn with_tau(tau: f64) -> HitParams {
        HitParams {
            tau,
            ..HitParams::default()
        }
    }
}

/// Hits from local minima of Δ below τ with the exclusion rules of §7.5:
/// repeatedly take the smallest remaining Δ(j*) ≤ τ; if its start frame was
/// already claimed by an earlier hit, record nothing, else record the hit
/// and claim [s − ⌈0.1 L⌉, s + ⌈0.5 L⌉] (L = its length); in both cases set
/// Δ to +∞ on [j* − ⌈0.5 L⌉, j* + ⌈0.1 L⌉]. Hits come out sorted by cost.
pub fn extract_hits(curve: &DistanceCurve, params: &HitParams) -> Vec<MatchHit> {
    let m = curve.len();
    let mut hits = Vec::new();
    if m == 0 || params.max_hits == 0 {
        return hits;
    }
    // Visiting frames in (cost, frame) order equals the toolbox's repeated
    // argmin: suppression only ever raises values to +∞.
    let mut order: Vec<u32> = (0..m as u32)
        .filter(|&j| curve.values[j as usize] <= params.tau)
        .collect();
    order.sort_by(|&a, &b| {
        curve.values[a as usize]
            .total_cmp(&curve.values[b as usize])
            .then(a.cmp(&b))
    });
    let mut suppressed = vec![false; m];
    let mut start_len = vec![0usize; m];
    for &j in &order {
        let j = j as usize;
        if suppressed[j] {
            continue;
        }
        let cost = curve.values[j];
        let s = (curve.starts[j] as usize).min(j);
        let len = if start_len[s] > 0 {
            start_len[s]
        } else {
            hits.push(MatchHit {
                start_frame: s,
                end_frame: j,
                cost,
            });
            let len = j - s + 1;
            let lo = s.saturating_sub(ceil_frac(params.start_backward, len));
            let hi = (s + ceil_frac(params.start_forward, len)).min(m - 1);
            start_len[lo..=hi].fill(len);
            len
        };
        let lo = j.saturating_sub(ceil_frac(params.end_backward, len));
        let hi = (j + ceil_frac(params.end_forward, len)).min(m - 1);
        suppressed[lo..=hi].fill(true);
        if hits.len() == params.max_hits {
            break;
        }
    }
    hits
}

fn ceil_frac(f: f64, len: usize) -> usize {
    let x = (f * len as f64).ceil();
    if x.is_finite() && x > 0.0 {
        x as usize
    } else {
        0
    }
}

/// A quantised MT prepared for matching: expanded by its weights (§7.4),
/// its ones/care masks per column and the factors of c^Q. The per-column
/// arrays are padded with zero columns (no care bit, factor 0) to a
/// multiple of `LANES`, so that the vector kernel reads whole vectors.
#[derive(Debug, Clone)]
pub struct Matcher {
    name: String,
    n: usize,
    ones: Vec<u64>,
    care: Vec<u64>,
    /// Per column: (a_i + 1) / (2 · max(1, #care bits)).
    factor: Vec<f64>,
    /// `q[k]` = k / n for k = 0..=64 mismatches (128 entries so that an
    /// index masked with 127 needs no bounds check).
    q: [f64; 128],
    /// 1 / n, rounded.
    recip: f64,
    /// Whether [`exact_quotient`] gives `q[k]` bit for bit for every k
    /// (checked when built; the vector kernel relies on it).
    quotient_exact: bool,
}

/// Template columns per vector of the AVX2 kernel (4 × f64).
const LANES: usize = 4;

/// Padding cells in front of each DP column: row i is at index `PAD + i`,
/// indices 0 and 1 are +∞ (the rows −2 and −1 that the (1,1), (1,2) and
/// (2,1) steps reach from rows 0 and 1).
const PAD: usize = 2;

/// k / n computed from r = 1/n with two fused multiply-adds (q0 = k·r, the
/// exact remainder k − q0·n, then q0 + remainder·r). This is the correctly
/// rounded quotient in general (Markstein), and [`Matcher::new`] checks it
/// against `k / n` for every k the template can meet; the AVX2 kernel does
/// the same operations on vectors, so no division runs per cell.
#[inline]
fn exact_quotient(k: f64, n: f64, r: f64) -> f64 {
    let q0 = k * r;
    let rem = (-q0).mul_add(n, k);
    rem.mul_add(r, q0)
}

/// Reusable buffers of [`Matcher::curve_with`] (three DP columns of costs
/// and starts, padded, and the document frame the next block of frames
/// starts at).
#[derive(Debug, Clone, Default)]
pub struct MatchScratch {
    d: [Vec<f64>; 3],
    s: [Vec<u64>; 3],
    cost: Vec<f64>,
    j0: u64,
}

/// DP cells (template columns × frames) between two cancellation checks of
/// [`Matcher::curve_with_cancel`]: a few milliseconds of work.
pub const CELLS_PER_CHECK: usize = 1 << 22;

impl Matcher {
    /// Prepares `template` (expanded by its weights first, §7.4).
    pub fn new(template: &QuantizedTemplate) -> Matcher {
        let e = template.expanded();
        let n = e.len();
        let padded = n.div_ceil(LANES) * LANES;
        let mut factor: Vec<f64> = e
            .care()
            .iter()
            .zip(e.weights())
            .map(|(&c, &a)| (a + 1.0) / (2.0 * (c.count_ones().max(1) as f64)))
            .collect();
        factor.resize(padded, 0.0);
        let mut q = [0.0; 128];
        for (k, x) in q.iter_mut().enumerate().take(65) {
            *x = k as f64 / n as f64;
        }
        let recip = 1.0 / n as f64;
        let quotient_exact =
            (0..=64).all(|k| exact_quotient(k as f64, n as f64, recip).to_bits() == q[k].to_bits());
        let pad = |v: &[u64]| {
            let mut v = v.to_vec();
            v.resize(padded, 0);
            v
        };
        Matcher {
            name: e.name().to_string(),
            n,
            ones: pad(e.ones()),
            care: pad(e.care()),
            factor,
            q,
            recip,
            quotient_exact,
        }
    }

    /// The template's name.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Length n of the expanded template (rows of the DP).
    pub fn len(&self) -> usize {
        self.n
    }

    /// `true` for an empty template.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// c^Q(i, row) of eq. (1.9) with the §7.4 weighting (for tests).
    #[inline]
    pub fn cost(&self, i: usize, row: u64) -> f64 {
        let k = ((self.ones[i] ^ row) & self.care[i]).count_ones() as usize;
        self.q[k] * self.factor[i]
    }

    /// Δ_C over one document's 30 Hz feature rows.
    pub fn curve(&self, rows: &[u64]) -> DistanceCurve {
        let mut out = DistanceCurve::default();
        self.curve_with(rows, &mut MatchScratch::default(), &mut out);
        out
    }

    /// [`Matcher::curve`] into reused buffers (no allocation once they are large enough).
    pub fn curve_with(&self, rows: &[u64], scratch: &mut MatchScratch, out: &mut DistanceCurve) {
        // Never cancelled: the DP runs in one block, as it always did.
        let done = self.curve_with_cancel(rows, scratch, out, &Cancel::never());
        debug_assert!(done.is_ok());
    }

    /// [`Matcher::curve`] checking `cancel`.
    pub fn curve_cancellable(
        &self,
        rows: &[u64],
        cancel: &Cancel,
    ) -> Result<DistanceCurve, Cancelled> {
        let mut out = DistanceCurve::default();
        self.curve_with_cancel(rows, &mut MatchScratch::default(), &mut out, cancel)?;
        Ok(out)
    }

    /// [`Matcher::curve_with`] checking `cancel` before every block of
    /// about [`CELLS_PER_CHECK`] cells (at least one frame): the DP resumes
    /// from its two last columns, so the curve is bit-identical to one
    /// computed in one go. On cancellation `out` holds a partial curve.
    pub fn curve_with_cancel(
        &self,
        rows: &[u64],
        scratch: &mut MatchScratch,
        out: &mut DistanceCurve,
        cancel: &Cancel,
    ) -> Result<(), Cancelled> {
        let block = match (cancel.is_never(), self.len()) {
            (true, _) | (_, 0) => rows.len().max(1),
            (false, n) => (CELLS_PER_CHECK / n).max(1),
        };
        self.curve_in_blocks(rows, scratch, out, cancel, block)
    }

    /// The DP in blocks of `block` frames, `cancel` checked before each.
    fn curve_in_blocks(
        &self,
        rows: &[u64],
        scratch: &mut MatchScratch,
        out: &mut DistanceCurve,
        cancel: &Cancel,
        block: usize,
    ) -> Result<(), Cancelled> {
        out.values.clear();
        out.values.resize(rows.len(), f64::INFINITY);
        out.starts.clear();
        out.starts.resize(rows.len(), 0);
        if self.is_empty() || rows.is_empty() {
            return Ok(());
        }
        let len = PAD + self.ones.len();
        for k in 0..3 {
            scratch.d[k].clear();
            scratch.d[k].resize(len, f64::INFINITY);
            scratch.s[k].clear();
            scratch.s[k].resize(len, 0);
        }
        scratch.j0 = 0;
        let (vals, starts) = (&mut out.values[..], &mut out.starts[..]);
        for ((r, v), s) in rows
            .chunks(block)
            .zip(vals.chunks_mut(block))
            .zip(starts.chunks_mut(block))
        {
            cancel.check()?;
            dp_dispatch(self, r, scratch, v, s);
        }
        Ok(())
    }

    /// Hits of the template in one document (§7.5).
    pub fn hits(&self, rows: &[u64], params: &HitParams) -> Vec<MatchHit> {
        extract_hits(&self.curve(rows), params)
    }
}

crate::simd::dispatch_kernels! {
    /// The DP of one block of frames for the crate-wide SIMD level
    /// ([`crate::simd`]): [`dp_kernel`] on the baseline target, the
    /// intrinsics of [`x86::dp_avx2`] with AVX2 (+FMA, POPCNT, BMI2) or
    /// AVX-512 (both only when every feature was detected). Bit-identical
    /// at every level (the tests compare them).
    fn dp_dispatch(m: &Matcher, rows: &[u64], sc: &mut MatchScratch, vals: &mut [f64], starts: &mut [u32]) -> () {
        portable: dp_kernel,
        avx2: x86::dp_avx2,
        avx512: x86::dp_avx2,
    }
}

/// The DP over columns j with three rolling columns (index `PAD + i` holds
/// row i; the pads are +∞).
fn dp_kernel(
    m: &Matcher,
    rows: &[u64],
    sc: &mut MatchScratch,
    vals: &mut [f64],
    starts: &mut [u32],
) {
    let n = m.len();
    let len = PAD + n;
    let j0 = sc.j0;
    let [d0, d1, d2] = &mut sc.d;
    let [s0, s1, s2] = &mut sc.s;
    let (mut cur, mut p1, mut p2) = (d0, d1, d2);
    let (mut scur, mut sp1, mut sp2) = (s0, s1, s2);
    let cost = &mut sc.cost;
    cost.clear();
    cost.resize(n, 0.0);
    for (j, &f) in rows.iter().enumerate() {
        column_costs(&m.ones[..n], &m.care[..n], &m.factor[..n], &m.q, f, cost);
        column_step(
            cost,
            &p1[..len],
            &p2[..len],
            &sp1[..len],
            &sp2[..len],
            &mut cur[..len],
            &mut scur[..len],
            j0 + j as u64,
        );
        vals[j] = cur[len - 1];
        starts[j] = scur[len - 1] as u32;
        std::mem::swap(&mut p2, &mut p1);
        std::mem::swap(&mut p1, &mut cur);
        std::mem::swap(&mut sp2, &mut sp1);
        std::mem::swap(&mut sp1, &mut scur);
    }
    finish_block(sc, rows.len());
}

/// Leaves the two last columns at d[1], d[2] (previous, the one before) so
/// that the next block of frames resumes the DP: each frame rotated
/// (cur, p1, p2) = (d0, d1, d2) to (d2, d0, d1).
fn finish_block(sc: &mut MatchScratch, frames: usize) {
    let k = frames % 3;
    sc.d.rotate_right(k);
    sc.s.rotate_right(k);
    sc.j0 += frames as u64;
}

/// c^Q(i, frame f) for every template column i.
#[inline(always)]
fn column_costs(
    ones: &[u64],
    care: &[u64],
    factor: &[f64],
    q: &[f64; 128],
    f: u64,
    out: &mut [f64],
) {
    let n = out.len();
    let (ones, care, factor) = (&ones[..n], &care[..n], &factor[..n]);
    for i in 0..n {
        let k = (((ones[i] ^ f) & care[i]).count_ones() & 127) as usize;
        out[i] = q[k] * factor[i];
    }
}

/// One DP column: `cur[PAD + i]` from the two previous columns. Per cell:
/// the (1,1) predecessor a, then (1,2) b if b < a, then (2,1) e if e <
/// that, and D = best + w · c with w = 2 for e, else 1.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn column_step(
    cost: &[f64],
    p1: &[f64],
    p2: &[f64],
    sp1: &[u64],
    sp2: &[u64],
    cur: &mut [f64],
    scur: &mut [u64],
    j: u64,
) {
    let n = cost.len();
    let len = PAD + n;
    let (p1, p2, sp1, sp2) = (&p1[..len], &p2[..len], &sp1[..len], &sp2[..len]);
    let (cur, scur) = (&mut cur[..len], &mut scur[..len]);
    cur[PAD] = cost[0];
    scur[PAD] = j;
    for (i, &c) in cost.iter().enumerate().skip(1) {
        let x = PAD + i;
        let (a, sa) = (p1[x - 1], sp1[x - 1]);
        let (b, sb) = (p2[x - 1], sp2[x - 1]);
        let (e, se) = (p1[x - 2], sp1[x - 2]);
        let take_b = b < a;
        let best = if take_b { b } else { a };
        let s = if take_b { sb } else { sa };
        let take_e = e < best;
        let best = if take_e { e } else { best };
        let s = if take_e { se } else { s };
        let w = if take_e { 2.0 } else { 1.0 };
        cur[x] = best + w * c;
        scur[x] = s;
    }
}

/// The AVX2 kernel: four template rows per vector, the costs computed in
/// the vectors (popcount by nibble lookup, the mismatch count converted
/// exactly to f64, k / n by [`exact_quotient`]), then the same selects,
/// multiply and add per cell as [`column_step`].
#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{finish_block, MatchScratch, Matcher, LANES, PAD};
    use std::arch::x86_64::*;

    /// 2^52 as f64 bits: OR-ing an integer k < 2^52 into its mantissa gives
    /// 2^52 + k exactly.
    const MAGIC: i64 = 0x4330_0000_0000_0000;

    /// [`super::dp_kernel`] with AVX2 intrinsics (it falls back to it when
    /// [`super::exact_quotient`] is not exact for this template length).
    ///
    /// # Safety
    /// Only when [`crate::simd::Level::Avx2`] (or a higher level) was
    /// detected: the kernel enables that level's features and no other.
    pub(super) unsafe fn dp_avx2(
        m: &Matcher,
        rows: &[u64],
        sc: &mut MatchScratch,
        vals: &mut [f64],
        starts: &mut [u32],
    ) {
        // `target_fn!` builds its items in statement position, so the
        // functions compiled with the level's features live in this block.
        crate::simd::target_fn!(
            Avx2,
            /// Set bits of each 64-bit lane (0..=64, in the lane's low
            /// bits): nibble lookup with `vpshufb`, byte sums with `vpsadbw`.
            #[inline]
            unsafe fn popcount_epi64(x: __m256i) -> __m256i {
                let lut = _mm256_setr_epi8(
                    0, 1, 1, 2, 1, 2, 2, 3, 1, 2, 2, 3, 2, 3, 3, 4, 0, 1, 1, 2, 1, 2, 2, 3, 1, 2,
                    2, 3, 2, 3, 3, 4,
                );
                let low = _mm256_set1_epi8(0x0f);
                let lo = _mm256_and_si256(x, low);
                let hi = _mm256_and_si256(_mm256_srli_epi16::<4>(x), low);
                let bytes =
                    _mm256_add_epi8(_mm256_shuffle_epi8(lut, lo), _mm256_shuffle_epi8(lut, hi));
                _mm256_sad_epu8(bytes, _mm256_setzero_si256())
            }
        );
        crate::simd::target_fn!(
            Avx2,
            unsafe fn kernel(
                m: &Matcher,
                rows: &[u64],
                sc: &mut MatchScratch,
                vals: &mut [f64],
                starts: &mut [u32],
            ) {
                let n = m.len();
                let padded = m.ones.len();
                let len = PAD + padded;
                // The bounds every pointer access below stays within.
                assert!(n >= 1 && padded % LANES == 0 && padded >= n);
                assert!(m.care.len() == padded && m.factor.len() == padded);
                assert!(vals.len() == rows.len() && starts.len() == rows.len());
                for k in 0..3 {
                    assert!(sc.d[k].len() == len && sc.s[k].len() == len);
                }
                let (ones, care, fac) = (m.ones.as_ptr(), m.care.as_ptr(), m.factor.as_ptr());
                let [d0, d1, d2] = &mut sc.d;
                let [s0, s1, s2] = &mut sc.s;
                let (mut cur, mut p1, mut p2) = (d0.as_mut_ptr(), d1.as_mut_ptr(), d2.as_mut_ptr());
                let (mut scur, mut sp1, mut sp2) =
                    (s0.as_mut_ptr(), s1.as_mut_ptr(), s2.as_mut_ptr());
                let recip = _mm256_set1_pd(m.recip);
                let nf = _mm256_set1_pd(n as f64);
                let magic = _mm256_set1_epi64x(MAGIC);
                let magic_f = _mm256_castsi256_pd(magic);
                let one = _mm256_set1_pd(1.0);
                let two = _mm256_set1_pd(2.0);
                let j0 = sc.j0;
                // SAFETY: every pointer below points into a slice the
                // asserts above bound: `ones`, `care` and `fac` are read at
                // i..i + LANES with i < padded (their length, a multiple of
                // LANES); the D and start columns (length PAD + padded) at
                // x − 2 ≥ PAD − 2 ≥ 0 through x + LANES ≤ PAD + padded, and
                // at PAD + n − 1 < PAD + padded. The loads and stores are
                // unaligned ones. This function is compiled with the AVX2
                // and FMA features its intrinsics need (`target_fn!`), and
                // only called where they were detected.
                unsafe {
                    for (j, &f) in rows.iter().enumerate() {
                        let fv = _mm256_set1_epi64x(f as i64);
                        let jv = _mm256_castsi256_pd(_mm256_set1_epi64x((j0 + j as u64) as i64));
                        let mut i = 0;
                        while i < padded {
                            // c(i..i + 4, f)
                            let o = _mm256_loadu_si256(ones.add(i).cast());
                            let c = _mm256_loadu_si256(care.add(i).cast());
                            let k = popcount_epi64(_mm256_and_si256(_mm256_xor_si256(o, fv), c));
                            let kf = _mm256_sub_pd(
                                _mm256_castsi256_pd(_mm256_or_si256(k, magic)),
                                magic_f,
                            );
                            let q0 = _mm256_mul_pd(kf, recip);
                            let rem = _mm256_fnmadd_pd(q0, nf, kf);
                            let q = _mm256_fmadd_pd(rem, recip, q0);
                            let cost = _mm256_mul_pd(q, _mm256_loadu_pd(fac.add(i)));
                            // Rows i..i + 4 at x = PAD + i; (1,1) and (1,2) from
                            // x − 1 of the two previous columns, (2,1) from x − 2.
                            let x = PAD + i;
                            let a = _mm256_loadu_pd(p1.add(x - 1));
                            let sa = _mm256_loadu_pd(sp1.add(x - 1).cast());
                            let b = _mm256_loadu_pd(p2.add(x - 1));
                            let sb = _mm256_loadu_pd(sp2.add(x - 1).cast());
                            let e = _mm256_loadu_pd(p1.add(x - 2));
                            let se = _mm256_loadu_pd(sp1.add(x - 2).cast());
                            let take_b = _mm256_cmp_pd::<_CMP_LT_OQ>(b, a);
                            let best = _mm256_blendv_pd(a, b, take_b);
                            let s = _mm256_blendv_pd(sa, sb, take_b);
                            let take_e = _mm256_cmp_pd::<_CMP_LT_OQ>(e, best);
                            let best = _mm256_blendv_pd(best, e, take_e);
                            let mut s = _mm256_blendv_pd(s, se, take_e);
                            let w = _mm256_blendv_pd(one, two, take_e);
                            let mut d = _mm256_add_pd(best, _mm256_mul_pd(w, cost));
                            if i == 0 {
                                // Row 0: D(0, j) = c(0, j), a path starts at j.
                                d = _mm256_blend_pd::<1>(d, cost);
                                s = _mm256_blend_pd::<1>(s, jv);
                            }
                            _mm256_storeu_pd(cur.add(x), d);
                            _mm256_storeu_pd(scur.add(x).cast(), s);
                            i += LANES;
                        }
                        vals[j] = *cur.add(PAD + n - 1);
                        starts[j] = *scur.add(PAD + n - 1) as u32;
                        (cur, p1, p2) = (p2, cur, p1);
                        (scur, sp1, sp2) = (sp2, scur, sp1);
                    }
                }
                finish_block(sc, rows.len());
            }
        );
        if !m.quotient_exact {
            return super::dp_kernel(m, rows, sc, vals, starts);
        }
        // SAFETY: this function's own contract: the caller detected AVX2
        // (or a higher level), the only features `kernel` enables.
        unsafe { kernel(m, rows, sc, vals, starts) }
    }
}

/// The straightforward float implementation of §7.4 with full n × m cost,
/// D and step tables, following the toolbox's formulas literally: the
/// quantised MT as values 0 / 0.5 / 1, C = #disagreements / n ·
/// (a_i + 1) / (2 · max(1, #non-gray)), then D and a backtrack per frame.
/// For tests: it must equal [`Matcher::curve`].
pub fn reference_curve(template: &QuantizedTemplate, rows: &[u64]) -> DistanceCurve {
    let e = template.expanded();
    let tv = e.to_template();
    let (n, m, p) = (e.len(), rows.len(), e.features().len());
    let mut c = vec![0.0f64; n * m];
    for i in 0..n {
        let col = tv.column(i).expect("i < n");
        let non_gray = col.iter().filter(|&&v| v != 0.5).count().max(1) as f64;
        let fac = (e.weights()[i] + 1.0) / (2.0 * non_gray);
        for j in 0..m {
            let mut agree = 0.0f64;
            for (r, &id) in e.features().iter().enumerate() {
                let w = ((rows[j] >> (id - 1)) & 1) as f64;
                let v0 = (col[r] == 0.0 || col[r] == 0.5) as u8 as f64;
                let v1 = (col[r] == 1.0 || col[r] == 0.5) as u8 as f64;
                agree += v1 * w + v0 * (1.0 - w);
            }
            c[i * m + j] = (p as f64 - agree) / n as f64 * fac;
        }
    }
    let steps = [(1usize, 1usize, 1.0f64), (1, 2, 1.0), (2, 1, 2.0)];
    let mut d = vec![f64::NAN; n * m];
    let mut e_tab = vec![0u8; n * m];
    d[..m].copy_from_slice(&c[..m]);
    for i in 1..n {
        for j in 0..m {
            let mut best = f64::MAX;
            let mut choice = 0u8;
            let mut any = false;
            for (k, &(di, dj, _)) in steps.iter().enumerate() {
                if i >= di && j >= dj {
                    let v = d[(i - di) * m + j - dj];
                    if !v.is_nan() && v < best {
                        best = v;
                        choice = k as u8;
                        any = true;
                    }
                }
            }
            if any {
                d[i * m + j] = best + steps[choice as usize].2 * c[i * m + j];
                e_tab[i * m + j] = choice;
            }
        }
    }
    let mut out = DistanceCurve {
        values: vec![f64::INFINITY; m],
        starts: vec![0; m],
    };
    for j in 0..m {
        let v = d[(n - 1) * m + j];
        if v.is_nan() {
            continue;
        }
        out.values[j] = v;
        let (mut i, mut jj) = (n - 1, j);
        while i > 0 && jj > 0 {
            let (di, dj, _) = steps[e_tab[i * m + jj] as usize];
            i -= di;
            jj -= dj;
        }
        out.starts[j] = jj as u32;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn curve(values: &[f64], starts: &[u32]) -> DistanceCurve {
        DistanceCurve {
            values: values.to_vec(),
            starts: starts.to_vec(),
        }
    }

    #[test]
    fn hits_take_minima_and_suppress_their_neighbourhood() {
        let inf = f64::INFINITY;
        let c = curve(
            &[inf, inf, 0.5, 0.05, 0.06, 0.5, inf, 0.5, 0.02, 0.5],
            &[0, 0, 0, 0, 0, 1, 0, 5, 5, 5],
        );
        let h = extract_hits(&c, &HitParams::default());
        assert_eq!(
            h,
            vec![
                MatchHit {
                    start_frame: 5,
                    end_frame: 8,
                    cost: 0.02
                },
                MatchHit {
                    start_frame: 0,
                    end_frame: 3,
                    cost: 0.05
                }
            ]
        );
    }

    #[test]
    fn the_dp_in_blocks_equals_the_dp_in_one_go() {
        use crate::templates::MotionTemplate;
        let mut x = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        let ids: Vec<u8> = (1..=12).collect();
        let cols: Vec<Vec<f64>> = (0..9)
            .map(|_| ids.iter().map(|_| (next() % 5) as f64 / 4.0).collect())
            .collect();
        let weights = (0..9).map(|k| [0.4, 1.0, 2.6][k % 3]).collect();
        let t = MotionTemplate::new("t", ids, 30.0, cols, weights).unwrap();
        let m = Matcher::new(&t.quantize(0.1));
        let rows: Vec<u64> = (0..257).map(|_| next() & 0xfff).collect();
        let whole = m.curve(&rows);
        assert!(whole.values.iter().any(|v| v.is_finite()));
        let live = Cancel::new();
        let mut scratch = MatchScratch::default();
        for block in [1, 2, 3, 4, 5, 7, 64, 256, 257, 1000] {
            let mut out = DistanceCurve::default();
            m.curve_in_blocks(&rows, &mut scratch, &mut out, &live, block)
                .unwrap();
            assert_eq!(out.starts, whole.starts, "block {block}");
            let bits = |c: &DistanceCurve| c.values.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&out), bits(&whole), "block {block}");
        }
        assert_eq!(m.curve_cancellable(&rows, &live).unwrap(), whole);
        live.cancel();
        assert!(m.curve_cancellable(&rows, &live).is_err());
        assert!(m
            .curve_in_blocks(&rows, &mut scratch, &mut DistanceCurve::default(), &live, 7)
            .is_err());
    }

    #[test]
    fn a_claimed_start_records_no_second_hit() {
        // Frames 3 and 9 both start at 0; the second is not a new hit.
        let mut v = vec![1.0; 12];
        v[3] = 0.01;
        v[9] = 0.02;
        let c = curve(&v, &[0; 12]);
        let h = extract_hits(&c, &HitParams::default());
        assert_eq!(h.len(), 1);
        assert_eq!((h[0].start_frame, h[0].end_frame), (0, 3));
    }
}

/// [`dp_dispatch`] at every SIMD level this CPU has against the portable
/// build, bit for bit, on random templates (lengths that are not multiples
/// of the vector widths, weights that expand columns) and random rows.
#[cfg(test)]
mod dispatch_tests {
    use super::*;
    use crate::simd::{compare_levels, Level};
    use proptest::prelude::*;

    /// A random quantised template over random feature ids, `dense` or
    /// sparse masks, and rows over the same ids.
    fn case() -> impl Strategy<Value = (QuantizedTemplate, Vec<u64>)> {
        (
            prop::collection::btree_set(1u8..=64, 1..40),
            prop::collection::vec((any::<u64>(), any::<u64>(), 0.2f64..3.4), 1..50),
            prop::collection::vec(any::<u64>(), 1..300),
            any::<bool>(),
        )
            .prop_map(|(ids, cols, rows, dense)| {
                let fmask = ids.iter().fold(0u64, |a, &id| a | 1 << (id - 1));
                let thin = |x: u64| if dense { x } else { x & x.rotate_left(17) };
                let (mut ones, mut care, mut w) = (vec![], vec![], vec![]);
                for (o, c, wt) in cols {
                    let c = thin(c) & fmask;
                    ones.push(o & c);
                    care.push(c);
                    w.push(wt);
                }
                let ids = ids.into_iter().collect();
                let q = QuantizedTemplate::from_masks("r", ids, ones, care, w).unwrap();
                let rows = rows.into_iter().map(|r| thin(r) & fmask).collect();
                (q, rows)
            })
    }

    /// Values as bits (so −0.0 ≠ 0.0 and NaNs compare) and starts.
    fn bits(c: &DistanceCurve) -> (Vec<u64>, Vec<u32>) {
        (
            c.values.iter().map(|v| v.to_bits()).collect(),
            c.starts.clone(),
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(192))]

        #[test]
        fn the_dp_at_every_level_equals_the_portable_build((q, rows) in case()) {
            let m = Matcher::new(&q);
            let want = crate::simd::with_level(Level::Portable, || bits(&m.curve(&rows)));
            let run = || bits(&m.curve(&rows));
            let levels = compare_levels(&want, run).map_err(TestCaseError::fail)?;
            prop_assert_eq!(levels.first(), Some(&Level::Portable));
        }
    }
}
