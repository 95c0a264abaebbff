//! Linear time-invariant models: state space, `B(q)/F(q)` polynomials, zero-order hold.
