//! Figures (PNG, embedded font) and the Markdown report.
