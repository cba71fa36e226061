//! Hysteresis: the "robust" boolean features of algorithms.md §4
//! (toolbox `features_combine_robust.m`).
//!
//! Each feature's real-valued signal is tested twice per frame: against the
//! strict **on** threshold and the lax **stay** threshold. The state starts
//! at 0 before the first frame, switches on at the first frame whose on-test
//! holds, and stays on until the first frame whose stay-test fails (0 at that
//! frame). Always run at the file's native rate, before any decimation (§5).

/// A comparison of a real value against a threshold (Table 1's "on"/"stay" columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Test {
    /// value > θ
    Gt(f64),
    /// value ≥ θ
    Ge(f64),
    /// value < θ
    Lt(f64),
    /// value ≤ θ
    Le(f64),
    /// lo ≤ value ≤ hi
    Within(f64, f64),
}

impl Test {
    /// Whether `v` passes. `NaN` never passes (a degenerate plane or segment
    /// gives a `NaN` quantity and the feature stays off, as in the toolbox).
    #[inline]
    pub fn holds(self, v: f64) -> bool {
        match self {
            Test::Gt(t) => v > t,
            Test::Ge(t) => v >= t,
            Test::Lt(t) => v < t,
            Test::Le(t) => v <= t,
            Test::Within(lo, hi) => lo <= v && v <= hi,
        }
    }

    /// The same comparison with every threshold multiplied by `scale`
    /// (from body units to the motion's own units).
    pub fn scaled(self, scale: f64) -> Test {
        match self {
            Test::Gt(t) => Test::Gt(t * scale),
            Test::Ge(t) => Test::Ge(t * scale),
            Test::Lt(t) => Test::Lt(t * scale),
            Test::Le(t) => Test::Le(t * scale),
            Test::Within(lo, hi) => Test::Within(lo * scale, hi * scale),
        }
    }
}

/// The §4 state machine: `s(−1) = 0`; `s(t) = on(t)` if `s(t−1) = 0`, else `stay(t)`.
/// Calls `emit(t, s(t))` for every frame of `values`, in order.
#[inline]
pub fn run(values: &[f64], on: Test, stay: Test, mut emit: impl FnMut(usize, bool)) {
    let mut state = false;
    for (t, &v) in values.iter().enumerate() {
        state = if state { stay.holds(v) } else { on.holds(v) };
        emit(t, state);
    }
}

/// [`run`] collected into a vector of booleans.
pub fn robust(values: &[f64], on: Test, stay: Test) -> Vec<bool> {
    let mut out = Vec::with_capacity(values.len());
    run(values, on, stay, |_, s| out.push(s));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn appendix_c3_trace() {
        let hl = 0.27;
        let signal: Vec<f64> = [0.0, 1.5, 1.9, 1.5, 1.2, 1.9]
            .iter()
            .map(|v| v * hl)
            .collect();
        let got = robust(&signal, Test::Gt(1.8 * hl), Test::Gt(1.3 * hl));
        assert_eq!(got, vec![false, false, true, true, false, true]);
    }

    #[test]
    fn range_tests_and_nan() {
        let on = Test::Within(0.0, 110.0);
        let stay = Test::Within(0.0, 120.0);
        let got = robust(
            &[130.0, 115.0, 100.0, 119.0, 121.0, f64::NAN, 50.0],
            on,
            stay,
        );
        assert_eq!(got, vec![false, false, true, true, false, false, true]);
        assert!(!Test::Ge(0.0).holds(f64::NAN));
        assert_eq!(Test::Lt(-0.4).scaled(2.0), Test::Lt(-0.8));
    }

    proptest! {
        /// Inside the band (stay holds, on does not) the state never changes;
        /// outside it, it follows the signal.
        #[test]
        fn never_toggles_inside_the_band(values in proptest::collection::vec(-1.0f64..3.0, 1..200)) {
            let (on, stay) = (Test::Ge(1.8), Test::Ge(1.3));
            let s = robust(&values, on, stay);
            for t in 0..values.len() {
                let prev = t > 0 && s[t - 1];
                if on.holds(values[t]) {
                    prop_assert!(s[t]);
                } else if !stay.holds(values[t]) {
                    prop_assert!(!s[t]);
                } else {
                    prop_assert_eq!(s[t], prev);
                }
            }
        }
    }
}
