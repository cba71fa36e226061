//! F-segmentation (paper §5.1, algorithms.md §5): in progress.
