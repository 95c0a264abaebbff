//! How an observer is judged (SPEC §9).
