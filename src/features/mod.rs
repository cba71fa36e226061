//! Relational features (in progress).
