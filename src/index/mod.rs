//! The inverted-list index (paper §5.1–5.2, algorithms.md §5–6): in progress.
