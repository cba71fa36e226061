//! The one crate-wide SIMD dispatch: every kernel compiled for several
//! instruction sets (the bitmap kernels of `index::bitmaps`, the DTW of
//! [`crate::templates::matching`]) and every cost model that depends on
//! them (the plan choice of [`crate::index::SubIndexSearcher`]) asks
//! [`level`] which build to run.
//!
//! **Soundness.** Each [`Level`] names one list of target features,
//! written once in `level_features!`: the same list expands both into the
//! `#[target_feature(enable = …)]` attributes of that level's builds and
//! into the run-time detection of the level, so a level is only ever
//! chosen when *every* feature its builds enable was detected. A higher
//! level's list contains the lower one's (a unit test checks it), so any
//! level ≤ the detected one is safe to run. [`level`] never returns more
//! than [`detected`]: the `RELMO_SIMD` environment variable can only lower
//! it, and [`with_level`] refuses (panics) above it.
//!
//! **Determinism.** The builds run the same Rust source, and the compiler
//! keeps IEEE semantics whatever it targets: no fast-math, and LLVM never
//! contracts `a * b + c` into one FMA without fast-math flags, so
//! enabling `fma` changes instructions, never bits. The integer kernels
//! are exact anyway. The tests compare every level with the portable one
//! bit for bit.

use std::cell::Cell;
use std::sync::OnceLock;

/// A set of instruction-set extensions that the kernels are compiled for.
/// Ordered: a higher level needs every feature of a lower one.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Level {
    /// The baseline target of the build (SSE2 on x86-64), no detection.
    Portable,
    /// AVX2 with FMA, POPCNT and BMI2 (Haswell, Zen 1 and later).
    Avx2,
    /// AVX-512 F, BW, DQ, VL and VPOPCNTDQ on top of [`Level::Avx2`]
    /// (Ice Lake, Zen 4 and later).
    Avx512,
}

/// The target features of each level, once: `level_features!(Level, cb,
/// args…)` calls `$crate::simd::cb!([features…] args…)`. Both the
/// `#[target_feature(enable = …)]` attributes ([`target_fn!`]) and the
/// detection ([`Level::is_detected`]) and the list ([`Level::features`])
/// are generated from here, so they cannot disagree.
macro_rules! level_features {
    (Avx2, $cb:ident, $($rest:tt)*) => {
        $crate::simd::$cb!(["avx2", "fma", "popcnt", "bmi2"] $($rest)*)
    };
    (Avx512, $cb:ident, $($rest:tt)*) => {
        $crate::simd::$cb!([
            "avx512f", "avx512bw", "avx512dq", "avx512vl", "avx512vpopcntdq",
            "avx2", "fma", "popcnt", "bmi2"
        ] $($rest)*)
    };
}
pub(crate) use level_features;

/// The item that follows, with one `#[target_feature(enable = f)]` per
/// feature of the list (the callback of [`level_features!`]).
macro_rules! with_target_features {
    ([$($f:tt),*] $($item:tt)*) => {
        $(#[target_feature(enable = $f)])*
        $($item)*
    };
}
pub(crate) use with_target_features;

/// The feature list as a `&[&str]` (the callback of [`level_features!`]).
macro_rules! feature_list {
    ([$($f:tt),*]) => {
        &[$($f),*]
    };
}
pub(crate) use feature_list;

/// Whether every feature of the list is detected at run time (the callback
/// of [`level_features!`]).
macro_rules! all_detected {
    ([$($f:tt),*]) => {
        true $(&& ::std::arch::is_x86_feature_detected!($f))*
    };
}
pub(crate) use all_detected;

/// `target_fn!(Avx2, unsafe fn f(…) { … })`: the function compiled with
/// every target feature of the level. Calling it is sound only when
/// [`level`] (or [`detected`]) is at least that level.
macro_rules! target_fn {
    ($level:ident, $($item:tt)*) => {
        $crate::simd::level_features!($level, with_target_features, $($item)*);
    };
}
pub(crate) use target_fn;

/// Defines `fn $name(args) -> R` running `$kernel(args)` built for the
/// current [`level`]: the kernel (an `#[inline(always)]` function) is
/// inlined into one `unsafe fn` per level compiled with that level's
/// features ([`target_fn!`]), and into the function itself for
/// [`Level::Portable`].
macro_rules! dispatch {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty = $kernel:path) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                $crate::simd::target_fn!(Avx512, unsafe fn avx512($($arg: $ty),*) -> $ret {
                    $kernel($($arg),*)
                });
                $crate::simd::target_fn!(Avx2, unsafe fn avx2($($arg: $ty),*) -> $ret {
                    $kernel($($arg),*)
                });
                match $crate::simd::level() {
                    $crate::simd::Level::Avx512 => {
                        #[cfg(test)]
                        $crate::simd::note_ran($crate::simd::Level::Avx512);
                        // SAFETY: `level()` never exceeds the detected
                        // level, and detecting Avx512 detected every
                        // feature `target_fn!(Avx512, …)` enables.
                        return unsafe { avx512($($arg),*) };
                    }
                    $crate::simd::Level::Avx2 => {
                        #[cfg(test)]
                        $crate::simd::note_ran($crate::simd::Level::Avx2);
                        // SAFETY: as above, for Avx2.
                        return unsafe { avx2($($arg),*) };
                    }
                    $crate::simd::Level::Portable => {}
                }
            }
            #[cfg(test)]
            $crate::simd::note_ran($crate::simd::Level::Portable);
            $kernel($($arg),*)
        }
    };
}
pub(crate) use dispatch;

/// Like [`dispatch!`], with a kernel of its own for each level (for kernels
/// written with `std::arch` intrinsics, which one generic source cannot
/// express): `fn $name(args) -> R` runs `$portable(args)` (a safe fn of the
/// baseline target), `$avx2(args)` or `$avx512(args)` as [`level`] says.
///
/// **Contract** (what makes the `unsafe` calls sound): `$avx2` is an
/// `unsafe fn` defined with `target_fn!(Avx2, …)` (so it enables no feature
/// beyond [`Level::Avx2`]'s list), `$avx512` one defined with
/// `target_fn!(Avx512, …)` or `target_fn!(Avx2, …)` (every Avx2 feature is
/// an Avx512 one); neither has any other precondition. Each runs only when
/// [`level`], which never exceeds [`detected`], is at least its level.
macro_rules! dispatch_kernels {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) -> $ret:ty {
        portable: $portable:path, avx2: $avx2:path, avx512: $avx512:path $(,)?
    }) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                match $crate::simd::level() {
                    $crate::simd::Level::Avx512 => {
                        #[cfg(test)]
                        $crate::simd::note_ran($crate::simd::Level::Avx512);
                        // SAFETY: `level()` never exceeds the detected level,
                        // and `$avx512` enables only Avx512 (or Avx2)
                        // features (the macro's contract).
                        return unsafe { $avx512($($arg),*) };
                    }
                    $crate::simd::Level::Avx2 => {
                        #[cfg(test)]
                        $crate::simd::note_ran($crate::simd::Level::Avx2);
                        // SAFETY: as above, for Avx2.
                        return unsafe { $avx2($($arg),*) };
                    }
                    $crate::simd::Level::Portable => {}
                }
            }
            #[cfg(test)]
            $crate::simd::note_ran($crate::simd::Level::Portable);
            $portable($($arg),*)
        }
    };
}
pub(crate) use dispatch_kernels;

impl Level {
    /// Every level, lowest first.
    pub const ALL: [Level; 3] = [Level::Portable, Level::Avx2, Level::Avx512];

    /// The name used by `RELMO_SIMD`: `portable`, `avx2` or `avx512`.
    pub fn name(self) -> &'static str {
        match self {
            Level::Portable => "portable",
            Level::Avx2 => "avx2",
            Level::Avx512 => "avx512",
        }
    }

    /// The level named `name` (as [`Level::name`], any case).
    pub fn from_name(name: &str) -> Option<Level> {
        Level::ALL
            .into_iter()
            .find(|l| l.name().eq_ignore_ascii_case(name.trim()))
    }

    /// The target features that this level's builds enable and that its
    /// detection requires (none for [`Level::Portable`]).
    pub fn features(self) -> &'static [&'static str] {
        match self {
            Level::Portable => &[],
            Level::Avx2 => level_features!(Avx2, feature_list,),
            Level::Avx512 => level_features!(Avx512, feature_list,),
        }
    }

    /// Whether the CPU and OS support every feature of the level (run-time
    /// detection, not cached; see [`detected`]).
    pub fn is_detected(self) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            match self {
                Level::Portable => true,
                Level::Avx2 => level_features!(Avx2, all_detected,),
                Level::Avx512 => level_features!(Avx512, all_detected,),
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        {
            self == Level::Portable
        }
    }
}

impl std::fmt::Display for Level {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The highest level whose features (and those of every lower level) the
/// CPU supports; detected once.
pub fn detected() -> Level {
    static DETECTED: OnceLock<Level> = OnceLock::new();
    *DETECTED.get_or_init(|| {
        Level::ALL
            .into_iter()
            .take_while(|l| l.is_detected())
            .last()
            .unwrap_or(Level::Portable)
    })
}

/// The environment variable that caps the level: `portable`, `avx2` or
/// `avx512` (read once).
pub const ENV_VAR: &str = "RELMO_SIMD";

/// The level kernels run at unless [`with_level`] forces one: [`detected`],
/// capped by `RELMO_SIMD` (which can lower it, never raise it). An
/// unknown value of the variable gives [`Level::Portable`] (its only use is
/// to lower the level) with a warning.
pub fn default_level() -> Level {
    static DEFAULT: OnceLock<Level> = OnceLock::new();
    *DEFAULT.get_or_init(|| {
        let cap = match std::env::var(ENV_VAR) {
            Err(std::env::VarError::NotPresent) => None,
            Ok(v) if v.trim().is_empty() => None,
            Ok(v) => Some(Level::from_name(&v).unwrap_or_else(|| {
                tracing::warn!(
                    "{ENV_VAR}={v:?} is not one of portable, avx2, avx512; using portable kernels"
                );
                Level::Portable
            })),
            Err(std::env::VarError::NotUnicode(_)) => {
                tracing::warn!("{ENV_VAR} is not UTF-8; using portable kernels");
                Some(Level::Portable)
            }
        };
        capped(detected(), cap)
    })
}

/// `detected` lowered to `cap`, never raised.
fn capped(detected: Level, cap: Option<Level>) -> Level {
    cap.map_or(detected, |c| c.min(detected))
}

thread_local! {
    /// The level forced on this thread by [`with_level`].
    static FORCED: Cell<Option<Level>> = const { Cell::new(None) };
}

/// The level the dispatched kernels run at on this thread: the one forced
/// by [`with_level`], else [`default_level`]. Never above [`detected`].
#[inline]
pub fn level() -> Level {
    FORCED.with(Cell::get).unwrap_or_else(default_level)
}

/// The levels this CPU can run, lowest first ([`Level::Portable`] ..=
/// [`detected`]), whatever `RELMO_SIMD` says: the levels tests compare.
pub fn available() -> impl Iterator<Item = Level> {
    let top = detected();
    Level::ALL.into_iter().filter(move |&l| l <= top)
}

/// Runs `f` with the kernels of this thread at `level` (for tests and
/// measurements; work `f` sends to other threads, e.g. a rayon pool, runs at
/// their own level). Nests; the previous level is restored when `f`
/// returns or panics. `level` may exceed `RELMO_SIMD` but not the CPU.
///
/// # Panics
/// When `level` is above [`detected`] (running it would be undefined
/// behaviour).
pub fn with_level<R>(level: Level, f: impl FnOnce() -> R) -> R {
    assert!(
        level <= detected(),
        "SIMD level {level} forced, but this CPU only has {}",
        detected()
    );
    struct Restore(Option<Level>);
    impl Drop for Restore {
        fn drop(&mut self) {
            FORCED.with(|c| c.set(self.0));
        }
    }
    let _restore = Restore(FORCED.with(|c| c.replace(Some(level))));
    f()
}

#[cfg(test)]
thread_local! {
    /// The build the last dispatched kernel ran on this thread (tests).
    static RAN: Cell<Option<Level>> = const { Cell::new(None) };
}

/// Records the build a dispatched kernel runs (tests only).
#[cfg(test)]
pub(crate) fn note_ran(level: Level) {
    RAN.with(|c| c.set(Some(level)));
}

/// The build the last dispatched kernel on this thread ran, cleared.
#[cfg(test)]
pub(crate) fn take_ran() -> Option<Level> {
    RAN.with(Cell::take)
}

/// Runs `run` at every level this CPU has and compares each result with
/// `want` (the portable kernel's), checking that the dispatched build was
/// the forced one (tests). Returns the levels compared.
#[cfg(test)]
pub(crate) fn compare_levels<R: PartialEq + std::fmt::Debug>(
    want: &R,
    run: impl Fn() -> R,
) -> Result<Vec<Level>, String> {
    let mut done = Vec::new();
    for l in available() {
        take_ran();
        let got = with_level(l, &run);
        match take_ran() {
            Some(ran) if ran == l => {}
            ran => return Err(format!("forced {l}, the dispatch ran {ran:?}")),
        }
        if &got != want {
            return Err(format!("{l}: {got:?}\nportable: {want:?}"));
        }
        done.push(l);
    }
    Ok(done)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Which levels this machine runs (shown with `--nocapture`).
    #[test]
    fn report_the_levels() {
        eprintln!(
            "SIMD: detected {}, default {}, compared {:?}",
            detected(),
            default_level(),
            available().collect::<Vec<_>>()
        );
    }

    /// Run-time detection of one feature by name, written out literal by
    /// literal (independent of `level_features!`).
    #[cfg(target_arch = "x86_64")]
    fn detected_by_name(name: &str) -> bool {
        match name {
            "avx2" => std::arch::is_x86_feature_detected!("avx2"),
            "fma" => std::arch::is_x86_feature_detected!("fma"),
            "popcnt" => std::arch::is_x86_feature_detected!("popcnt"),
            "bmi2" => std::arch::is_x86_feature_detected!("bmi2"),
            "avx512f" => std::arch::is_x86_feature_detected!("avx512f"),
            "avx512bw" => std::arch::is_x86_feature_detected!("avx512bw"),
            "avx512dq" => std::arch::is_x86_feature_detected!("avx512dq"),
            "avx512vl" => std::arch::is_x86_feature_detected!("avx512vl"),
            "avx512vpopcntdq" => std::arch::is_x86_feature_detected!("avx512vpopcntdq"),
            other => panic!("feature {other} of a level: add it here"),
        }
    }

    /// A level is detected exactly when every feature of its list is,
    /// checked against detection written out by hand.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn detection_requires_every_listed_feature() {
        for l in Level::ALL {
            let by_name = l.features().iter().all(|f| detected_by_name(f));
            assert_eq!(l.is_detected(), by_name, "{l}: {:?}", l.features());
        }
        assert!(Level::Avx2.features().contains(&"bmi2"));
    }

    /// Each level needs all the features of the levels below it, so every
    /// level ≤ the detected one is safe to run.
    #[test]
    fn higher_levels_include_the_lower_ones() {
        for w in Level::ALL.windows(2) {
            for f in w[0].features() {
                assert!(
                    w[1].features().contains(f),
                    "{} lacks {f} of {}",
                    w[1],
                    w[0]
                );
            }
            assert!(w[0] < w[1]);
        }
        assert!(Level::Portable.features().is_empty());
        let top = detected();
        assert!(Level::ALL.iter().all(|&l| l.is_detected() == (l <= top)));
    }

    #[test]
    fn names_round_trip_and_the_cap_only_lowers() {
        for l in Level::ALL {
            assert_eq!(Level::from_name(l.name()), Some(l));
            assert_eq!(
                Level::from_name(&format!(" {} ", l.name().to_uppercase())),
                Some(l)
            );
        }
        assert_eq!(Level::from_name("sse4"), None);
        assert_eq!(capped(Level::Avx2, Some(Level::Avx512)), Level::Avx2);
        assert_eq!(capped(Level::Avx512, Some(Level::Avx2)), Level::Avx2);
        assert_eq!(capped(Level::Avx512, None), Level::Avx512);
        assert_eq!(
            capped(Level::Portable, Some(Level::Avx512)),
            Level::Portable
        );
        assert!(default_level() <= detected());
    }

    /// Run by [`the_environment_variable_caps_the_default_level`] in a
    /// child process (the default level is read once per process): the
    /// default level is the one `RELMO_SIMD_TEST_EXPECT` names. Passes
    /// trivially without it.
    #[test]
    fn env_cap_child() {
        if let Ok(want) = std::env::var("RELMO_SIMD_TEST_EXPECT") {
            assert_eq!(default_level().name(), want);
            assert_eq!(level().name(), want);
        }
    }

    #[test]
    fn the_environment_variable_caps_the_default_level() {
        let exe = std::env::current_exe().unwrap();
        for (value, cap) in [
            ("portable", Some(Level::Portable)),
            ("AVX2", Some(Level::Avx2)),
            ("avx512", Some(Level::Avx512)),
            ("", None),
            ("sse9", Some(Level::Portable)),
        ] {
            let want = capped(detected(), cap);
            let out = std::process::Command::new(&exe)
                .args(["--exact", "simd::tests::env_cap_child", "--test-threads=1"])
                .env(ENV_VAR, value)
                .env("RELMO_SIMD_TEST_EXPECT", want.name())
                .output()
                .unwrap();
            let text = String::from_utf8_lossy(&out.stdout);
            assert!(out.status.success(), "{ENV_VAR}={value:?}: {text}");
            assert!(text.contains("1 passed"), "{ENV_VAR}={value:?}: {text}");
        }
    }

    #[test]
    fn forcing_nests_restores_and_refuses_what_the_cpu_lacks() {
        let before = level();
        for l in available() {
            with_level(l, || {
                assert_eq!(level(), l);
                with_level(Level::Portable, || assert_eq!(level(), Level::Portable));
                assert_eq!(level(), l);
            });
        }
        assert_eq!(level(), before);
        let caught = std::panic::catch_unwind(|| {
            // unwinds without the panic hook's message
            with_level(Level::Portable, || {
                std::panic::resume_unwind(Box::new("inside"))
            });
        });
        assert!(caught.is_err());
        assert_eq!(level(), before, "restored after a panic");
        if detected() < Level::Avx512 {
            let above = Level::ALL[detected() as usize + 1];
            assert!(std::panic::catch_unwind(|| with_level(above, || ())).is_err());
        }
        assert_eq!(available().last(), Some(detected()));
    }
}
