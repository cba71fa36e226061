//! Motion templates (paper §5.3–5.4, algorithms.md §7): in progress.
