//! Threshold learning (seed chapter §4.3; algorithms.md §8).
//!
//! **Our design, not the chapter's** (its text was not available and the
//! toolbox has no optimiser; §8): given one feature's real-valued quantity on
//! positive frames (where the feature should be on) and negative frames
//! (where it should be off), a 1-D search over every midpoint between
//! consecutive distinct sample values, in both directions (positive above or
//! below θ), picks the θ with the best **balanced accuracy**
//! ½ (true-positive rate + true-negative rate), which does not favour the
//! larger class. Ties go to the widest gap between consecutive values (the
//! largest margin). The proposed hysteresis pair is on = θ and
//! stay = θ ∓ m (laxer, towards the negatives) with m = `margin` · |θ|, or
//! `margin` times the spread of the samples when θ = 0 (the toolbox's own
//! margins are roughly 10–40 % of θ).
//!
//! Values should be expressed in the feature's unit (raw value ÷ the clip's
//! body unit) so that clips of different actors can be pooled.

/// On which side of the threshold the positive frames lie.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// Positive when value ≥ θ.
    Above,
    /// Positive when value ≤ θ.
    Below,
}

/// The result of [`learn_threshold`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LearnedThreshold {
    /// The best separating threshold θ.
    pub threshold: f64,
    /// Which side is positive.
    pub side: Side,
    /// Balanced accuracy at θ, in [0.5, 1] (1 = perfect separation).
    pub balanced_accuracy: f64,
    /// Fraction of positive frames on the positive side.
    pub true_positive_rate: f64,
    /// Fraction of negative frames on the negative side.
    pub true_negative_rate: f64,
    /// Proposed strict (switch-on) threshold.
    pub on: f64,
    /// Proposed lax (stay-on) threshold.
    pub stay: f64,
}

/// Finds the threshold that best separates `positive` from `negative`
/// values (see the module docs). Non-finite values are ignored; `None` when
/// either class has no finite value.
pub fn learn_threshold(
    positive: &[f64],
    negative: &[f64],
    margin: f64,
) -> Option<LearnedThreshold> {
    let mut samples: Vec<(f64, bool)> = positive
        .iter()
        .filter(|v| v.is_finite())
        .map(|&v| (v, true))
        .chain(
            negative
                .iter()
                .filter(|v| v.is_finite())
                .map(|&v| (v, false)),
        )
        .collect();
    let n_pos = samples.iter().filter(|s| s.1).count();
    let n_neg = samples.len() - n_pos;
    if n_pos == 0 || n_neg == 0 {
        return None;
    }
    samples.sort_by(|a, b| a.0.total_cmp(&b.0));
    let n = samples.len();
    // Candidate θ between samples[k-1] and samples[k] for each k where they
    // differ (plus below all and above all). Track positives/negatives below.
    let (mut pos_below, mut neg_below) = (0usize, 0usize);
    // (score, side, gap width, θ)
    let mut best: Option<(f64, Side, f64, f64)> = None;
    for k in 0..=n {
        if k > 0 {
            if samples[k - 1].1 {
                pos_below += 1;
            } else {
                neg_below += 1;
            }
        }
        if k > 0 && k < n && samples[k - 1].0 == samples[k].0 {
            continue;
        }
        let (threshold, gap) = match k {
            0 => (samples[0].0, f64::INFINITY),
            k if k == n => (samples[n - 1].0, f64::INFINITY),
            k => (
                0.5 * (samples[k - 1].0 + samples[k].0),
                samples[k].0 - samples[k - 1].0,
            ),
        };
        let tpr_above = (n_pos - pos_below) as f64 / n_pos as f64;
        let tnr_above = neg_below as f64 / n_neg as f64;
        let above = 0.5 * (tpr_above + tnr_above);
        for (score, side) in [(above, Side::Above), (1.0 - above, Side::Below)] {
            let better = match best {
                None => true,
                Some((s, _, g, _)) => score > s || (score == s && gap > g),
            };
            if better {
                best = Some((score, side, gap, threshold));
            }
        }
    }
    let (score, side, _, threshold) = best?;
    // rates at the chosen θ
    let pos_side = |v: f64| match side {
        Side::Above => v >= threshold,
        Side::Below => v <= threshold,
    };
    let tp = samples.iter().filter(|s| s.1 && pos_side(s.0)).count();
    let tn = samples.iter().filter(|s| !s.1 && !pos_side(s.0)).count();
    let spread = samples[n - 1].0 - samples[0].0;
    let m = if threshold != 0.0 {
        margin * threshold.abs()
    } else {
        margin * spread
    };
    let stay = match side {
        Side::Above => threshold - m,
        Side::Below => threshold + m,
    };
    Some(LearnedThreshold {
        threshold,
        side,
        balanced_accuracy: score,
        true_positive_rate: tp as f64 / n_pos as f64,
        true_negative_rate: tn as f64 / n_neg as f64,
        on: threshold,
        stay,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn separable_classes_give_the_middle_of_the_gap() {
        let pos = [2.0, 2.5, 3.0, 4.0];
        let neg = [0.0, 0.5, 1.0];
        let l = learn_threshold(&pos, &neg, 0.2).unwrap();
        assert_eq!(l.side, Side::Above);
        assert_eq!(l.threshold, 1.5);
        assert_eq!(l.balanced_accuracy, 1.0);
        assert_eq!((l.on, l.stay), (1.5, 1.5 - 0.3));
        assert_eq!((l.true_positive_rate, l.true_negative_rate), (1.0, 1.0));
    }

    #[test]
    fn positives_below() {
        let l = learn_threshold(&[100.0, 90.0, 95.0], &[150.0, 170.0, 160.0, 180.0], 0.1).unwrap();
        assert_eq!(l.side, Side::Below);
        assert_eq!(l.threshold, 125.0);
        assert_eq!(l.stay, 137.5);
        assert!(l.stay > l.on);
    }

    #[test]
    fn overlap_maximises_balanced_accuracy() {
        // one outlier negative among the positives; many negatives below
        let pos = [5.0, 6.0, 7.0, 8.0];
        let neg = [0.0, 1.0, 2.0, 3.0, 6.5];
        let l = learn_threshold(&pos, &neg, 0.2).unwrap();
        assert_eq!(l.side, Side::Above);
        assert_eq!(l.threshold, 4.0);
        assert_eq!(l.true_positive_rate, 1.0);
        assert_eq!(l.true_negative_rate, 0.8);
        assert!((l.balanced_accuracy - 0.9).abs() < 1e-12);
    }

    #[test]
    fn degenerate_inputs() {
        assert_eq!(learn_threshold(&[], &[1.0], 0.2), None);
        assert_eq!(learn_threshold(&[f64::NAN], &[1.0], 0.2), None);
        let l = learn_threshold(&[1.0], &[1.0], 0.2).unwrap();
        assert_eq!(l.balanced_accuracy, 0.5);
    }
}
