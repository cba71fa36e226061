//! MT learning by reference-based iterative warping (seed §5.3, details
//! from algorithms.md §7.2 with corrections 13 and 14): every clip in turn is
//! the reference; all others are aligned to it with classic DTW, warped onto
//! its time axis, averaged with weights and the result's time axis balanced
//! (expand, contract, expand). The N new templates replace the inputs and
//! the procedure repeats until the worst normalised DTW cost is ≤ 0.005, is
//! unchanged, or 10 iterations have run. The output is the first clip's
//! template.
//!
//! All arithmetic is `f64` in a fixed order, so the result is deterministic
//! and reproduces the toolbox's templates bit for bit (see
//! `tests/templates_golden.rs`).

use super::matching::CELLS_PER_CHECK;
use super::template::{bool_columns, round_half_away, MotionTemplate};
use super::TemplateError;
use crate::cancel::{Cancel, Cancelled, Every};
use crate::features::FeatureMatrix;

/// Parameters of [`learn_template`] (defaults: the toolbox's, algorithms.md §7.2).
#[derive(Debug, Clone, PartialEq)]
pub struct LearnOptions {
    /// Most iterations (10).
    pub max_iterations: usize,
    /// Stop when the largest normalised pairwise cost is ≤ this (0.005).
    pub error_threshold: f64,
    /// Also learn from the left/right mirrored copy of every clip (appended
    /// after the originals, in the same order).
    pub add_mirrored: bool,
}

impl Default for LearnOptions {
    fn default() -> LearnOptions {
        LearnOptions {
            max_iterations: 10,
            error_threshold: 0.005,
            add_mirrored: false,
        }
    }
}

/// What happened while learning.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnReport {
    /// Iterations run.
    pub iterations: usize,
    /// Per iteration: the largest normalised pairwise DTW cost (the stopping error).
    pub max_errors: Vec<f64>,
    /// Per iteration: the mean of the N × N normalised costs (zero diagonal included).
    pub mean_errors: Vec<f64>,
    /// Number of training sequences (clips, plus mirrored copies).
    pub n_inputs: usize,
}

/// One weighted vector sequence: `f` values per column, column-major.
#[derive(Debug, Clone, PartialEq)]
struct Seq {
    values: Vec<f64>,
    weights: Vec<f64>,
}

impl Seq {
    fn len(&self) -> usize {
        self.weights.len()
    }
}

/// Learns a class MT from the 30 Hz boolean feature matrices of its
/// training clips (algorithms.md §7.1–7.2). All clips need the same feature
/// set and frame rate, and at least one frame. One clip gives its own
/// matrix back (there is nothing to align).
pub fn learn_template(
    name: &str,
    clips: &[FeatureMatrix],
    opts: &LearnOptions,
) -> Result<(MotionTemplate, LearnReport), TemplateError> {
    learn_template_with_cancel(name, clips, opts, &Cancel::never())
}

/// [`learn_template`] checking `cancel` between blocks of DTW cells: a
/// cancelled token gives [`TemplateError::Cancelled`]. The result is the
/// same to the bit.
pub fn learn_template_with_cancel(
    name: &str,
    clips: &[FeatureMatrix],
    opts: &LearnOptions,
    cancel: &Cancel,
) -> Result<(MotionTemplate, LearnReport), TemplateError> {
    let first = clips
        .first()
        .ok_or_else(|| TemplateError::Invalid("no training clips".into()))?;
    let features: Vec<u8> = first.feature_ids().collect();
    if features.is_empty() {
        return Err(TemplateError::Invalid(
            "training clips have no features".into(),
        ));
    }
    let mut inputs = Vec::with_capacity(clips.len() * 2);
    for (i, c) in clips.iter().enumerate() {
        if c.feature_mask() != first.feature_mask() {
            return Err(TemplateError::Invalid(format!(
                "training clip {i} has a different feature set from clip 0"
            )));
        }
        if (c.fps() - first.fps()).abs() > 1e-6 * first.fps() {
            return Err(TemplateError::Invalid(format!(
                "training clip {i} is at {} fps, clip 0 at {} fps",
                c.fps(),
                first.fps()
            )));
        }
        if c.n_frames() == 0 {
            return Err(TemplateError::Invalid(format!(
                "training clip {i} has no frames"
            )));
        }
        inputs.push(MotionTemplate::from_parts(
            name.to_string(),
            features.clone(),
            c.fps(),
            bool_columns(c.rows(), &features),
            vec![1.0; c.n_frames()],
        ));
    }
    if opts.add_mirrored {
        for c in clips {
            let m = c.mirrored();
            inputs.push(MotionTemplate::from_parts(
                name.to_string(),
                features.clone(),
                c.fps(),
                bool_columns(m.rows(), &features),
                vec![1.0; c.n_frames()],
            ));
        }
    }
    learn_from_templates_with_cancel(name, &inputs, opts, cancel)
}

/// The core of [`learn_template`] on real-valued weighted inputs (for
/// example earlier templates): all must have the same features in the same
/// order. `opts.add_mirrored` is ignored here.
pub fn learn_from_templates(
    name: &str,
    inputs: &[MotionTemplate],
    opts: &LearnOptions,
) -> Result<(MotionTemplate, LearnReport), TemplateError> {
    learn_from_templates_with_cancel(name, inputs, opts, &Cancel::never())
}

/// [`learn_from_templates`] checking `cancel` ([`learn_template_with_cancel`]).
pub fn learn_from_templates_with_cancel(
    name: &str,
    inputs: &[MotionTemplate],
    opts: &LearnOptions,
    cancel: &Cancel,
) -> Result<(MotionTemplate, LearnReport), TemplateError> {
    let first = inputs
        .first()
        .ok_or_else(|| TemplateError::Invalid("no training inputs".into()))?;
    for (i, t) in inputs.iter().enumerate() {
        if t.features() != first.features() {
            return Err(TemplateError::Invalid(format!(
                "training input {i} has different features from input 0"
            )));
        }
    }
    let f = first.n_features();
    let mut seqs: Vec<Seq> = inputs
        .iter()
        .map(|t| Seq {
            values: t.values().to_vec(),
            weights: t.weights().to_vec(),
        })
        .collect();
    let n_seq = seqs.len();
    let mut report = LearnReport {
        iterations: 0,
        max_errors: Vec::new(),
        mean_errors: Vec::new(),
        n_inputs: n_seq,
    };
    let mut err_max = opts.error_threshold + 1.0;
    let mut err_prev = 0.0;
    let mut dtw = DtwScratch::default();
    let mut every = cancel.every(CELLS_PER_CHECK as u64);
    cancel.check()?;
    while report.iterations < opts.max_iterations
        && err_max > opts.error_threshold
        && err_prev != err_max
    {
        err_prev = err_max;
        report.iterations += 1;
        let mut costs = vec![0.0f64; n_seq * n_seq];
        let mut next = Vec::with_capacity(n_seq);
        for r in 0..n_seq {
            let order: Vec<usize> = std::iter::once(r)
                .chain((0..n_seq).filter(|&s| s != r))
                .collect();
            let (t, cost) = reference_template(&seqs, &order, f, &mut dtw, &mut every)?;
            let t = balance(&t, f);
            let total: f64 = t.weights.iter().fold(0.0, |a, &w| a + w);
            for (slot, &s) in order.iter().enumerate() {
                costs[s * n_seq + r] = cost[slot] / total;
            }
            next.push(t);
        }
        err_max = costs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let mean = costs.iter().sum::<f64>() / costs.len() as f64;
        report.max_errors.push(err_max);
        report.mean_errors.push(mean);
        seqs = next;
    }
    let out = seqs.swap_remove(0);
    Ok((
        MotionTemplate::from_parts(
            name.to_string(),
            first.features().to_vec(),
            first.fps(),
            out.values,
            out.weights,
        ),
        report,
    ))
}

/// Step 1 of §7.2 for one reference: `order[0]` is the reference, the rest
/// are warped onto it; returns the weighted average (before balancing) and
/// the DTW cost of each input in `order` (0 for the reference).
fn reference_template(
    seqs: &[Seq],
    order: &[usize],
    f: usize,
    dtw: &mut DtwScratch,
    every: &mut Every<'_>,
) -> Result<(Seq, Vec<f64>), Cancelled> {
    let v = &seqs[order[0]];
    let n = v.len();
    let mut warped: Vec<Seq> = Vec::with_capacity(order.len());
    let mut costs = vec![0.0; order.len()];
    warped.push(v.clone());
    for (slot, &s) in order.iter().enumerate().skip(1) {
        let (w, cost) = warp_onto(v, &seqs[s], f, dtw, every)?;
        costs[slot] = cost;
        warped.push(w);
    }
    // Weighted average, accumulated input by input in `order`.
    let mut acc = vec![0.0f64; n * f];
    let mut wsum = vec![0.0f64; n];
    for w in &warped {
        for i in 0..n {
            let wi = w.weights[i];
            wsum[i] += wi;
            let a = &mut acc[i * f..(i + 1) * f];
            for (x, &y) in a.iter_mut().zip(&w.values[i * f..(i + 1) * f]) {
                *x += wi * y;
            }
        }
    }
    for i in 0..n {
        for x in &mut acc[i * f..(i + 1) * f] {
            *x /= wsum[i];
        }
    }
    let k = order.len() as f64;
    let weights = wsum.iter().map(|&w| w / k).collect();
    Ok((
        Seq {
            values: acc,
            weights,
        },
        costs,
    ))
}

/// Buffers of [`warp_onto`]: two rows of D (the previous and the current),
/// the n × m step table E (one byte per cell) and the path.
#[derive(Default)]
struct DtwScratch {
    prev: Vec<f64>,
    cur: Vec<f64>,
    e: Vec<u8>,
    path: Vec<(usize, usize)>,
}

/// Classic DTW of `w` against the reference `v` (algorithms.md §7.2.1) and
/// the warp of `w` onto `v`'s time axis (§7.2.2). Returns the warped sequence
/// (length of `v`) and D(n, m). D is kept two rows at a time (the same
/// arithmetic in the same order as the full table); `every` counts the
/// cells and checks for cancellation.
fn warp_onto(
    v: &Seq,
    w: &Seq,
    f: usize,
    s: &mut DtwScratch,
    every: &mut Every<'_>,
) -> Result<(Seq, f64), Cancelled> {
    let (n, m) = (v.len(), w.len());
    s.prev.clear();
    s.prev.resize(m, 0.0);
    s.cur.clear();
    s.cur.resize(m, 0.0);
    s.e.clear();
    s.e.resize(n * m, 0);
    let inv_f = f as f64;
    // Local cost, correction 13: summed feature by feature, each term / f.
    let cost = |i: usize, j: usize| -> f64 {
        let x = &v.values[i * f..(i + 1) * f];
        let y = &w.values[j * f..(j + 1) * f];
        let mut c = 0.0f64;
        for k in 0..f {
            c += (x[k] - y[k]).abs() / inv_f;
        }
        c * ((v.weights[i] + w.weights[j]) / 2.0)
    };
    let (mut prev, mut cur) = (&mut s.prev, &mut s.cur);
    let e = &mut s.e;
    // D(i, j) is row i of the table, index j; E is row-major n × m, index
    // i * m + j. Row 0 and column 0 as in the full table.
    every.tick(m as u64)?;
    prev[0] = cost(0, 0);
    for j in 1..m {
        prev[j] = prev[j - 1] + cost(0, j);
        e[j] = 2;
    }
    for i in 1..n {
        every.tick(m as u64)?;
        cur[0] = prev[0] + cost(i, 0);
        e[i * m] = 3;
        for j in 1..m {
            let diag = prev[j - 1];
            let horz = cur[j - 1];
            let vert = prev[j];
            let (mut best, mut choice) = (diag, 1u8);
            if horz < best {
                best = horz;
                choice = 2;
            }
            if vert < best {
                best = vert;
                choice = 3;
            }
            cur[j] = best + cost(i, j);
            e[i * m + j] = choice;
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    let total = prev[m - 1];
    // Backtrack from (n, m): follow E while both indices are > 1, then walk
    // straight to (1, 1).
    let path = &mut s.path;
    path.clear();
    let (mut i, mut j) = (n - 1, m - 1);
    while i > 0 && j > 0 {
        path.push((i, j));
        match e[i * m + j] {
            1 => {
                i -= 1;
                j -= 1
            }
            2 => j -= 1,
            _ => i -= 1,
        }
    }
    path.push((i, j));
    while i > 0 {
        i -= 1;
        path.push((i, j));
    }
    while j > 0 {
        j -= 1;
        path.push((i, j));
    }
    path.reverse();

    // Warp: per reference frame, the weighted mean of its matched w-frames.
    let mut values = vec![0.0f64; n * f];
    let mut weights = vec![0.0f64; n];
    let mut p = 0;
    while p < path.len() {
        let b = path[p].0;
        let mut q = p;
        let mut num = vec![0.0f64; f];
        let mut wsum = 0.0f64;
        while q < path.len() && path[q].0 == b {
            let jj = path[q].1;
            let wj = w.weights[jj];
            for (x, &y) in num.iter_mut().zip(&w.values[jj * f..(jj + 1) * f]) {
                *x += wj * y;
            }
            wsum += wj;
            q += 1;
        }
        for (dst, x) in values[b * f..(b + 1) * f].iter_mut().zip(&num) {
            *dst += x;
        }
        weights[b] += wsum;
        p = q;
    }
    for b in 0..n {
        for x in &mut values[b * f..(b + 1) * f] {
            *x /= weights[b];
        }
    }
    // A w-frame stretched over ρ reference frames gives each weight / ρ.
    let mut p = 0;
    while p < path.len() {
        let jj = path[p].1;
        let mut q = p;
        while q < path.len() && path[q].1 == jj {
            q += 1;
        }
        let rho = (q - p) as f64;
        let (lo, hi) = (path[p].0, path[q - 1].0);
        for x in &mut weights[lo..=hi] {
            *x /= rho;
        }
        p = q;
    }
    Ok((Seq { values, weights }, total))
}

/// Balancing of the time axis (§7.2.4): expand, contract, expand.
fn balance(t: &Seq, f: usize) -> Seq {
    let a = expand(t, f);
    let b = contract(&a, f);
    expand(&b, f)
}

/// Column k repeated max(1, round(w_k)) times with weight w_k / round(w_k).
fn expand(t: &Seq, f: usize) -> Seq {
    let mut out = Seq {
        values: Vec::with_capacity(t.values.len()),
        weights: Vec::with_capacity(t.len()),
    };
    for k in 0..t.len() {
        let r = round_half_away(t.weights[k]).max(1.0);
        let w = t.weights[k] / r;
        for _ in 0..r as usize {
            out.values.extend_from_slice(&t.values[k * f..(k + 1) * f]);
            out.weights.push(w);
        }
    }
    out
}

/// Merges light columns left to right until each weighs ≥ 0.75 (§7.2.4),
/// with the toolbox's right-border rule (correction 14): a remainder below
/// 0.75 at the end steps back one *input* column and overwrites the previous
/// *output* column with the mean of that input column and the remainder.
fn contract(t: &Seq, f: usize) -> Seq {
    let n = t.len();
    let mut values: Vec<f64> = Vec::with_capacity(t.values.len());
    let mut weights: Vec<f64> = Vec::with_capacity(n);
    let mut ci = 0;
    while ci < n {
        let mut s = t.weights[ci];
        if s >= 0.75 {
            values.extend_from_slice(&t.values[ci * f..(ci + 1) * f]);
            weights.push(s);
            ci += 1;
            continue;
        }
        let mut cr = ci;
        let mut hit_border = false;
        while s < 0.75 {
            cr += 1;
            if cr < n {
                s += t.weights[cr];
            } else {
                hit_border = true;
                cr -= 1;
                break;
            }
        }
        // The toolbox would index column 0 here when the very first column
        // starts the remainder; we then merge everything into one column.
        if hit_border && ci > 0 {
            ci -= 1;
            weights.pop();
            values.truncate(values.len() - f);
            s += t.weights[ci];
        }
        let start = values.len();
        values.resize(start + f, 0.0);
        let col = &mut values[start..];
        for c in ci..=cr {
            let wc = t.weights[c];
            for (x, &y) in col.iter_mut().zip(&t.values[c * f..(c + 1) * f]) {
                *x += wc * y;
            }
        }
        for x in col.iter_mut() {
            *x /= s;
        }
        weights.push(s);
        ci = cr + 1;
    }
    Seq { values, weights }
}

/// Classic DTW cost between two boolean 30 Hz matrices (steps (1,1), (0,1),
/// (1,0), unit weights, local cost = number of differing feature bits), the
/// 1-nearest-neighbour baseline of the evaluation (algorithms.md correction
/// 15). Returns D(n, m) / (n + m), or `f64::INFINITY` when a side is empty.
/// O(min(n, m)) memory.
pub fn dtw_distance(a: &[u64], b: &[u64]) -> f64 {
    let (a, b) = if a.len() < b.len() { (b, a) } else { (a, b) };
    let (n, m) = (a.len(), b.len());
    if m == 0 {
        return f64::INFINITY;
    }
    let mut prev = vec![0u32; m];
    let mut cur = vec![0u32; m];
    for (i, &x) in a.iter().enumerate() {
        for (j, &y) in b.iter().enumerate() {
            let c = (x ^ y).count_ones();
            cur[j] = c + match (i, j) {
                (0, 0) => 0,
                (0, _) => cur[j - 1],
                (_, 0) => prev[0],
                _ => prev[j - 1].min(prev[j]).min(cur[j - 1]),
            };
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[m - 1] as f64 / (n + m) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    fn seq(cols: &[&[f64]], w: &[f64]) -> Seq {
        Seq {
            values: cols.iter().flat_map(|c| c.iter().copied()).collect(),
            weights: w.to_vec(),
        }
    }

    #[test]
    fn contract_matches_the_toolbox_example() {
        // contractWeightedVectorSequence.m's own example: weights
        // [1 0.5 0.125 0.125 1 0.25 0.4] → [1 0.75 1.65].
        let one: &[f64] = &[1.0];
        let t = seq(&[one; 7], &[1.0, 0.5, 0.125, 0.125, 1.0, 0.25, 0.4]);
        let c = contract(&t, 1);
        assert_eq!(c.weights, vec![1.0, 0.75, 1.65]);
        assert_eq!(c.values, vec![1.0, 1.0, 1.0]);
    }

    #[test]
    fn contract_right_border_overwrites_the_previous_output_column() {
        // Columns 0.5+0.5 merge into one output column; the final 0.3 hits
        // the border and is merged with input column 1 only (correction 14).
        let t = seq(&[&[0.0], &[1.0], &[0.0]], &[0.5, 0.5, 0.3]);
        let c = contract(&t, 1);
        assert_eq!(c.weights, vec![0.8]);
        assert_eq!(c.values, vec![0.5 / 0.8]);
    }

    #[test]
    fn expand_rounds_half_away_from_zero() {
        let t = seq(&[&[0.25], &[1.0]], &[2.5, 0.4]);
        let e = expand(&t, 1);
        assert_eq!(e.weights, vec![2.5 / 3.0, 2.5 / 3.0, 2.5 / 3.0, 0.4]);
    }

    #[test]
    fn dtw_distance_is_zero_on_itself_and_symmetric() {
        let a = [1u64, 3, 3, 7, 0];
        let b = [1u64, 3, 7, 7, 0, 0];
        assert_eq!(dtw_distance(&a, &a), 0.0);
        assert_eq!(dtw_distance(&a, &b), dtw_distance(&b, &a));
        assert_eq!(dtw_distance(&a, &b), 0.0);
        assert!(dtw_distance(&[0], &[u64::MAX]) > 0.0);
    }
}
