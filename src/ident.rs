//! Output-error identification by the prediction-error method (SPEC §3, paper (10), (26)).
