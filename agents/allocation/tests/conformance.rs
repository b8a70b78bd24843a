//! Conformance tests: one scripted, in-process test per mechanism of the paper (SAUDE) and of the
//! reference implementation (DTAG, DTAP, DTAS), named after the paper's step or the reference's
//! rule. Each computes its expected value by hand on a tiny graph in its comment.

#[path = "conformance/saude.rs"]
mod saude;

#[path = "conformance/baselines.rs"]
mod baselines;
