//! The velocity estimator of algorithms.md §2 (the toolbox's, reproduced exactly).
//!
//! For one coordinate track x(t), t = 0..T−1:
//! 1. forward differences Δ(t) = x(t+1) − x(t) for t = 0..T−2, with the last
//!    one duplicated, Δ(T−1) = Δ(T−2) (a single frame gives Δ = 0);
//! 2. if T < w, Δ is first extended to w samples by mirroring its end;
//! 3. a moving average over w samples with MATLAB-`'symmetric'` mirror
//!    padding of h = ⌈w/2⌉ samples: output t is the mean of Δ(t−h+1 … t−h+w),
//!    indices outside mirrored so that Δ(−1) = Δ(0) and Δ(n) = Δ(n−1);
//! 4. times fs, giving units per second.
//!
//! A constant-velocity track therefore gives its exact velocity at every
//! frame, the ends included (algorithms.md Appendix C.4).

/// The longest smoothing window, in frames (a guard: the readers keep frame
/// rates within `limits.max_fps`, so real windows are far shorter, e.g.
/// 500 frames for 250 ms at 2000 Hz). A longer window would cost memory and
/// time in proportion to its length, whatever the motion's.
pub const MAX_WINDOW_FRAMES: usize = 1 << 16;

/// Window length in frames for a window of `window_ms` milliseconds at `fps`.
///
/// Follows algorithms.md correction 3 (our deliberate choice):
/// w = max(1, ⌈ms · fs / 1000 − 10⁻⁴⌉), so that `Frame Time: 0.0333333`
/// (fs = 30.00003) gives 3 frames for 100 ms, as at exactly 30 Hz.
/// At 120 Hz and 60 Hz this equals the toolbox's plain ceiling.
/// At most [`MAX_WINDOW_FRAMES`] (an absurd rate or window gives that).
pub fn window_frames(window_ms: f64, fps: f64) -> usize {
    let w = (window_ms * fps / 1000.0 - 1e-4).ceil();
    if w.is_nan() || w < 1.0 {
        1
    } else if w >= MAX_WINDOW_FRAMES as f64 {
        MAX_WINDOW_FRAMES
    } else {
        w as usize
    }
}

/// Index `k` of a sequence of length `n` (n ≥ 1) reflected MATLAB-`'symmetric'`
/// style: …, 1, 0 | 0, 1, …, n−1 | n−1, n−2, … (periodic with period 2n).
#[inline]
fn mirror_index(k: isize, n: usize) -> usize {
    let n = n as isize;
    let period = 2 * n;
    let m = k.rem_euclid(period);
    (if m < n { m } else { period - 1 - m }) as usize
}

/// Reusable buffers for [`smoothed_velocity`], so the per-frame work allocates nothing.
#[derive(Debug, Default, Clone)]
pub struct VelocityScratch {
    diff: Vec<f64>,
}

/// Writes the §2 velocity estimate of the track `x` (window `w` frames, rate
/// `fps`) into `out` (same length as `x`). See the module docs for the steps.
/// `w` is clamped to 1 ..= [`MAX_WINDOW_FRAMES`].
pub fn smoothed_velocity(
    x: &[f64],
    w: usize,
    fps: f64,
    scratch: &mut VelocityScratch,
    out: &mut [f64],
) {
    let n_frames = x.len();
    debug_assert_eq!(out.len(), n_frames);
    if n_frames == 0 {
        return;
    }
    let w = w.clamp(1, MAX_WINDOW_FRAMES);
    let diff = &mut scratch.diff;
    diff.clear();
    if n_frames == 1 {
        diff.push(0.0);
    } else {
        diff.extend(x.windows(2).map(|p| p[1] - p[0]));
        diff.push(diff[n_frames - 2]);
    }
    // Step 2: T < w, extend Δ symmetrically to w samples.
    if diff.len() < w {
        let n = diff.len();
        for k in n..w {
            let v = diff[mirror_index(k as isize, n)];
            diff.push(v);
        }
    }
    let n = diff.len();
    let h = w.div_ceil(2) as isize;
    let scale = fps / w as f64;
    if w == 1 {
        for (o, d) in out.iter_mut().zip(diff.iter()) {
            *o = d * fps;
        }
        return;
    }
    // Sliding sum over Δ(t−h+1 … t−h+w). Interior windows read Δ directly;
    // only the first and last h frames go through the mirror.
    let at = |k: isize| -> f64 {
        if k >= 0 && (k as usize) < n {
            diff[k as usize]
        } else {
            diff[mirror_index(k, n)]
        }
    };
    let mut sum = 0.0;
    for k in (1 - h)..=(w as isize - h) {
        sum += at(k);
    }
    out[0] = sum * scale;
    for (t, o) in out.iter_mut().enumerate().skip(1) {
        let t = t as isize;
        sum += at(t - h + w as isize) - at(t - h);
        *o = sum * scale;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn velocity(x: &[f64], w: usize, fps: f64) -> Vec<f64> {
        let mut out = vec![0.0; x.len()];
        smoothed_velocity(x, w, fps, &mut VelocityScratch::default(), &mut out);
        out
    }

    /// Brute force from the definition, with explicit padded arrays.
    fn reference(x: &[f64], w: usize, fps: f64) -> Vec<f64> {
        let t = x.len();
        let mut d: Vec<f64> = (0..t.saturating_sub(1)).map(|i| x[i + 1] - x[i]).collect();
        d.push(if t > 1 { d[t - 2] } else { 0.0 });
        while d.len() < w {
            let k = d.len();
            d.push(d[mirror_index(k as isize, t)]);
        }
        let h = w.div_ceil(2);
        let mut padded: Vec<f64> = (0..h)
            .rev()
            .map(|i| d[mirror_index(i as isize, d.len())])
            .collect();
        padded.extend(&d);
        for i in 0..h {
            padded.push(d[mirror_index((d.len() + i) as isize, d.len())]);
        }
        (0..t)
            .map(|i| padded[i + 1..i + 1 + w].iter().sum::<f64>() / w as f64 * fps)
            .collect()
    }

    #[test]
    fn window_rounding_follows_correction_3() {
        assert_eq!(window_frames(100.0, 30.00003), 3);
        assert_eq!(window_frames(100.0, 30.0), 3);
        assert_eq!(window_frames(100.0, 120.0), 12);
        assert_eq!(window_frames(250.0, 120.0), 30);
        assert_eq!(window_frames(100.0, 60.0), 6);
        assert_eq!(window_frames(250.0, 30.00003), 8);
        assert_eq!(window_frames(1.0, 120.0), 1);
        assert_eq!(window_frames(0.0, 120.0), 1);
        assert_eq!(window_frames(f64::NAN, 120.0), 1);
    }

    #[test]
    fn absurd_rates_and_windows_are_clamped() {
        // 1e300 Hz (a BVH `Frame Time: 1e-300`) asked for an infinite
        // window, which the old code turned into 1 frame, and 5e8 Hz into
        // 5e7 frames (400 MB per track); both are now MAX_WINDOW_FRAMES.
        assert_eq!(window_frames(100.0, 1e300), MAX_WINDOW_FRAMES);
        assert_eq!(window_frames(100.0, 5e8), MAX_WINDOW_FRAMES);
        assert_eq!(window_frames(1e300, 120.0), MAX_WINDOW_FRAMES);
        assert_eq!(window_frames(f64::INFINITY, 120.0), MAX_WINDOW_FRAMES);
        assert_eq!(window_frames(250.0, 2000.0), 500);
        assert_eq!(window_frames(100.0, 0.0), 1);
        // Called directly with a huge window, the scratch stays bounded.
        let mut scratch = VelocityScratch::default();
        let mut out = vec![0.0; 3];
        smoothed_velocity(&[0.0, 1.0, 2.0], usize::MAX, 120.0, &mut scratch, &mut out);
        assert!(scratch.diff.capacity() <= 2 * MAX_WINDOW_FRAMES);
        assert!(out.iter().all(|v| v.is_finite()), "{out:?}");
    }

    #[test]
    fn mirror_index_is_matlab_symmetric() {
        let got: Vec<usize> = (-4..7).map(|k| mirror_index(k, 3)).collect();
        assert_eq!(got, vec![2, 2, 1, 0, 0, 1, 2, 2, 1, 0, 0]);
    }

    #[test]
    fn constant_velocity_is_exact_at_every_frame_including_the_ends() {
        // 0.25 units per frame at 120 Hz = 30 units/s; dyadic values, so exact.
        let x: Vec<f64> = (0..50).map(|t| 1.5 + 0.25 * t as f64).collect();
        for w in [1, 2, 3, 12, 30, 49, 50, 64] {
            let v = velocity(&x, w, 120.0);
            for (t, vt) in v.iter().enumerate() {
                assert_eq!(*vt, 30.0, "w = {w}, frame {t}");
            }
        }
    }

    #[test]
    fn matches_the_padded_definition() {
        let x: Vec<f64> = (0..40).map(|t| ((t * t) as f64 * 0.37).sin()).collect();
        for w in [1, 2, 3, 4, 7, 12, 30, 39, 40, 41, 90] {
            let got = velocity(&x, w, 120.0);
            let want = reference(&x, w, 120.0);
            for t in 0..x.len() {
                assert!(
                    (got[t] - want[t]).abs() < 1e-9,
                    "w = {w}, t = {t}: {} vs {}",
                    got[t],
                    want[t]
                );
            }
        }
        // a window of 12 covers Δ(t−5 … t+6)
        let t = 20;
        let want = (t - 5..=t + 6).map(|k| x[k + 1] - x[k]).sum::<f64>() / 12.0 * 120.0;
        assert!((velocity(&x, 12, 120.0)[t] - want).abs() < 1e-12);
    }

    #[test]
    fn single_frame_is_still() {
        assert_eq!(velocity(&[3.0], 12, 120.0), vec![0.0]);
        assert!(velocity(&[], 12, 120.0).is_empty());
    }
}
