//! Candidate preselection for MT retrieval by a lower bound on Δ_C (our
//! design, beyond the paper, whose retrieval is linear in the database;
//! compare the keyframe pre-selection of algorithms.md §7.6).
//!
//! The document is cut into blocks of B frames. For each block the OR and
//! the AND of its rows give, per template column i, a lower bound on the
//! mismatches of *every* frame in the block: consistent bits where the
//! template says 1 and no frame has it, or 0 and every frame has it. With
//! the steps (1,1), (1,2), (2,1) a path ending at frame j visits row i (if
//! at all) at a frame in [j − 2Δ, j − ⌈Δ/2⌉], Δ = n − 1 − i, so per row a
//! sliding minimum over blocks bounds its cost, and the recurrence
//! V(i) = min(V(i − 1) + lb_i, V(i − 2) + 2·lb_i) (rows may be skipped only
//! by the weight-2 step) bounds Δ_C for every end frame of a block. Blocks
//! whose bound exceeds τ cannot end a hit; the DP runs only on windows
//! around the others (each extended 2(n − 1) frames to the left, so every
//! path ending inside is complete). The surviving Δ values are bit-identical
//! to the full DP's, so the hits are the same: recall is kept exactly.
//!
//! Principal items: [`candidate_windows`], [`PrefilterParams`], [`PrefilterStats`].

use std::collections::VecDeque;

use super::matching::Matcher;

/// Parameters of the preselection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PrefilterParams {
    /// Frames per block (≥ 1; default 8, 0.27 s at 30 Hz).
    pub block: usize,
}

impl Default for PrefilterParams {
    fn default() -> PrefilterParams {
        PrefilterParams { block: 8 }
    }
}

/// Work done by a preselected retrieval.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PrefilterStats {
    /// DP cells of the full retrieval (template length × frames).
    pub cells_total: u64,
    /// DP cells actually computed.
    pub cells_computed: u64,
    /// DP windows run.
    pub windows: usize,
}

impl PrefilterStats {
    /// cells_computed / cells_total (0 for an empty database).
    pub fn fraction(&self) -> f64 {
        if self.cells_total == 0 {
            0.0
        } else {
            self.cells_computed as f64 / self.cells_total as f64
        }
    }
}

/// A DP window: run the DP on frames `dp_start..end`; its values for end
/// frames `first_end..end` are exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Window {
    /// First frame given to the DP.
    pub dp_start: usize,
    /// First end frame whose Δ is used.
    pub first_end: usize,
    /// One past the last frame.
    pub end: usize,
}

/// Lower bound of Δ_C for every end frame of each block (see the module docs).
pub fn block_lower_bounds(matcher: &Matcher, rows: &[u64], block: usize) -> Vec<f64> {
    let b = block.max(1);
    let n = matcher.len();
    let nb = rows.len().div_ceil(b);
    if n == 0 || nb == 0 {
        return vec![f64::INFINITY; nb];
    }
    let (or, and): (Vec<u64>, Vec<u64>) = rows
        .chunks(b)
        .map(|c| {
            (
                c.iter().fold(0, |a, &r| a | r),
                c.iter().fold(u64::MAX, |a, &r| a & r),
            )
        })
        .unzip();
    let (ones, care) = matcher.masks();
    // V for rows i−1 and i−2 per end block.
    let mut v1 = vec![f64::INFINITY; nb];
    let mut v2 = vec![f64::INFINITY; nb];
    let mut v0 = vec![0.0f64; nb];
    let mut lbc = vec![0.0f64; nb];
    let mut win = vec![0.0f64; nb];
    let mut dq: VecDeque<usize> = VecDeque::with_capacity(nb);
    for i in 0..n {
        let d = n - 1 - i;
        for k in 0..nb {
            let sure = (ones[i] & !or[k]) | (!ones[i] & and[k]);
            let m = (care[i] & sure).count_ones() as usize;
            lbc[k] = matcher.q(m) * matcher.factor(i);
        }
        // Row i lies in frames [e·b − 2d, e·b + b − 1 − ⌈d/2⌉] for end block
        // e: blocks [e − a, e + c] with a = ⌈2d / b⌉, c = ⌊(b − 1 − ⌈d/2⌉) / b⌋.
        let a = (2 * d).div_ceil(b) as isize;
        let c = (b as isize - 1 - d.div_ceil(2) as isize).div_euclid(b as isize);
        sliding_min(&lbc, a, c, &mut win, &mut dq);
        for e in 0..nb {
            let lb = win[e];
            v0[e] = if i == 0 {
                lb
            } else if i == 1 {
                v1[e] + lb
            } else {
                (v1[e] + lb).min(v2[e] + 2.0 * lb)
            };
        }
        std::mem::swap(&mut v2, &mut v1);
        std::mem::swap(&mut v1, &mut v0);
    }
    v1
}

/// `out[e]` = min of `x[k]` over k ∈ [e − a, e + c] ∩ [0, len) (+∞ if empty).
fn sliding_min(x: &[f64], a: isize, c: isize, out: &mut [f64], dq: &mut VecDeque<usize>) {
    let len = x.len() as isize;
    dq.clear();
    let mut next = 0isize; // next index to push
    for e in 0..len {
        let hi = (e + c).min(len - 1);
        let lo = (e - a).max(0);
        while next <= hi {
            let v = x[next as usize];
            while dq.back().is_some_and(|&k| x[k] >= v) {
                dq.pop_back();
            }
            dq.push_back(next as usize);
            next += 1;
        }
        while dq.front().is_some_and(|&k| (k as isize) < lo) {
            dq.pop_front();
        }
        out[e as usize] = if hi < lo {
            f64::INFINITY
        } else {
            dq.front().map_or(f64::INFINITY, |&k| x[k])
        };
    }
}

/// The DP windows of one document: end blocks whose bound is ≤ `tau`,
/// each extended 2(n − 1) frames to the left, overlapping windows merged.
pub fn candidate_windows(
    matcher: &Matcher,
    rows: &[u64],
    tau: f64,
    params: &PrefilterParams,
) -> Vec<Window> {
    let b = params.block.max(1);
    let m = rows.len();
    let n = matcher.len();
    if n == 0 || m == 0 {
        return Vec::new();
    }
    let lb = block_lower_bounds(matcher, rows, b);
    let reach = 2 * (n - 1);
    let mut out: Vec<Window> = Vec::new();
    for (e, &v) in lb.iter().enumerate() {
        if v > tau {
            continue;
        }
        let first_end = e * b;
        let end = ((e + 1) * b).min(m);
        let dp_start = first_end.saturating_sub(reach);
        match out.last_mut() {
            Some(w) if dp_start <= w.end => w.end = end,
            _ => out.push(Window {
                dp_start,
                first_end,
                end,
            }),
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sliding_min_covers_the_clipped_window() {
        let x = [5.0, 3.0, 4.0, 1.0, 6.0, 2.0];
        let mut out = [0.0; 6];
        let mut dq = VecDeque::new();
        sliding_min(&x, 1, 0, &mut out, &mut dq);
        assert_eq!(out, [5.0, 3.0, 3.0, 1.0, 1.0, 2.0]);
        sliding_min(&x, 2, -1, &mut out, &mut dq);
        assert_eq!(out[0], f64::INFINITY);
        assert_eq!(&out[1..], &[5.0, 3.0, 3.0, 1.0, 1.0]);
    }
}
