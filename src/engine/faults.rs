//! Named fault points for tests: a [`hit`] panics when its point is armed.
//!
//! Tests arm points in-process ([`arm`], [`arm_times`]) or, against the
//! binary, with the environment variable `RELMO_FAULTS` read when the
//! engine opens ([`arm_from_env`]): a comma-separated list of names, each
//! optionally `name:N` to fire on the next N hits only (`cpu.panic:1`
//! makes exactly one CPU task panic). Unarmed, a [`hit`] is one relaxed
//! atomic load.
//!
//! Fault points (the name says where):
//!
//! * `cpu.panic`: at the start of every closure run by
//!   [`Engine::cpu`](super::Engine::cpu) and
//!   [`Engine::cpu_cancellable`](super::Engine::cpu_cancellable);
//! * `blocking.panic`: at the start of every
//!   [`Engine::blocking`](super::Engine::blocking) closure;
//! * `index.write_locked`: while the index's writer lock is held to build
//!   a query snapshot (the publisher, after a change);
//! * `ingest.*`: the ingest path (`ingest.accept`, `ingest.item`).
//!
//! Points are process-wide: tests that arm them in one test binary must not
//! run concurrently with other tests of that binary that reach the same
//! points.

use std::sync::atomic::{AtomicBool, Ordering};

use parking_lot::Mutex;

/// Any point armed? The fast path of [`hit`] reads only this.
static ANY: AtomicBool = AtomicBool::new(false);
/// Armed points and how many more hits fire (`None`: every hit).
static ARMED: Mutex<Vec<(String, Option<u64>)>> = Mutex::new(Vec::new());

/// The variable [`arm_from_env`] reads.
pub const ENV: &str = "RELMO_FAULTS";

/// Panics if `name` is armed (module docs); otherwise a no-op costing one
/// atomic load.
#[inline]
pub fn hit(name: &str) {
    if ANY.load(Ordering::Relaxed) && fire(name) {
        panic!("fault point {name} fired (armed by a test or {ENV})");
    }
}

/// Consumes one firing of `name` if it is armed, without panicking: for
/// fault points that fail some other way (an error, a delay). `false`
/// (one atomic load) when nothing is armed.
pub fn fire(name: &str) -> bool {
    if !ANY.load(Ordering::Relaxed) {
        return false;
    }
    let mut armed = ARMED.lock();
    let Some(i) = armed.iter().position(|(n, _)| n == name) else {
        return false;
    };
    match &mut armed[i].1 {
        None => {}
        Some(left) => {
            *left -= 1;
            if *left == 0 {
                armed.swap_remove(i);
                ANY.store(!armed.is_empty(), Ordering::Relaxed);
            }
        }
    }
    true
}

/// Arms `name`: every later [`hit`] of it panics until [`disarm`].
pub fn arm(name: &str) {
    set(name, None);
}

/// Arms `name` for its next `n` hits (0 disarms it).
pub fn arm_times(name: &str, n: u64) {
    if n == 0 {
        disarm(name);
    } else {
        set(name, Some(n));
    }
}

/// Arms `name` for its next hit only.
pub fn arm_once(name: &str) {
    arm_times(name, 1);
}

fn set(name: &str, times: Option<u64>) {
    let mut armed = ARMED.lock();
    armed.retain(|(n, _)| n != name);
    armed.push((name.to_string(), times));
    ANY.store(true, Ordering::Relaxed);
}

/// Disarms `name`.
pub fn disarm(name: &str) {
    let mut armed = ARMED.lock();
    armed.retain(|(n, _)| n != name);
    ANY.store(!armed.is_empty(), Ordering::Relaxed);
}

/// Disarms every point.
pub fn disarm_all() {
    ARMED.lock().clear();
    ANY.store(false, Ordering::Relaxed);
}

/// `true` while `name` is armed.
pub fn is_armed(name: &str) -> bool {
    ANY.load(Ordering::Relaxed) && ARMED.lock().iter().any(|(n, _)| n == name)
}

/// Arms the points listed in `spec` (the `RELMO_FAULTS` syntax: `a,b:2`).
/// Returns the names armed, or the first malformed entry.
pub fn arm_spec(spec: &str) -> Result<Vec<String>, String> {
    let mut parsed = Vec::new();
    for item in spec.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        let (name, times) = match item.split_once(':') {
            Some((n, t)) => match t.trim().parse::<u64>() {
                Ok(t) => (n.trim(), Some(t)),
                Err(_) => return Err(item.to_string()),
            },
            None => (item, None),
        };
        if name.is_empty() {
            return Err(item.to_string());
        }
        parsed.push((name.to_string(), times));
    }
    for (name, times) in &parsed {
        match times {
            None => arm(name),
            Some(t) => arm_times(name, *t),
        }
    }
    Ok(parsed.into_iter().map(|(n, _)| n).collect())
}

/// Arms the points of `RELMO_FAULTS` once per process (later calls do
/// nothing), warning loudly: they are for tests.
pub fn arm_from_env() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let Ok(spec) = std::env::var(ENV) else {
            return;
        };
        match arm_spec(&spec) {
            Ok(names) if !names.is_empty() => tracing::warn!(
                faults = %names.join(","),
                "{ENV} armed test fault points: requests reaching them will fail"
            ),
            Ok(_) => {}
            Err(bad) => tracing::warn!(entry = %bad, "{ENV}: ignoring a malformed entry list"),
        }
    });
}

/// A panic caught on the CPU pool or a blocking thread (`what`): logged,
/// counted, and turned into the [`Error::Internal`](super::Error::Internal)
/// its request is answered with (500 `internal`; the message stays in the
/// log).
pub fn contained(
    what: &str,
    counters: &super::metrics::CpuCounters,
    payload: Box<dyn std::any::Any + Send>,
) -> super::Error {
    let msg = panic_message(payload.as_ref());
    counters.panicked();
    tracing::error!(panic = %msg, "a {what} task panicked; its request gets 500");
    super::Error::Internal(format!("a {what} task panicked: {msg}"))
}

/// The message of a panic payload (`panic!` with a literal or a format).
pub fn panic_message(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        (*s).to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "a panic without a message".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    // The points here are private to these tests (the table is global).
    #[test]
    fn armed_points_fire_the_given_number_of_times() {
        hit("faults.test.never-armed");
        arm_times("faults.test.a", 2);
        assert!(is_armed("faults.test.a"));
        assert!(fire("faults.test.a"));
        assert!(std::panic::catch_unwind(|| hit("faults.test.a")).is_err());
        assert!(!is_armed("faults.test.a"));
        hit("faults.test.a");
        arm("faults.test.b");
        for _ in 0..3 {
            assert!(fire("faults.test.b"));
        }
        disarm("faults.test.b");
        assert!(!fire("faults.test.b"));
    }

    #[test]
    fn the_env_syntax_parses() {
        assert_eq!(
            arm_spec(" faults.test.c:1, faults.test.d ").unwrap(),
            ["faults.test.c", "faults.test.d"]
        );
        assert!(fire("faults.test.c"));
        assert!(!fire("faults.test.c"));
        assert!(fire("faults.test.d"));
        disarm("faults.test.d");
        assert_eq!(arm_spec("x:y").unwrap_err(), "x:y");
        assert_eq!(arm_spec(":3").unwrap_err(), ":3");
    }
}
