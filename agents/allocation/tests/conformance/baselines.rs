//! DTAG, DTAP and DTAS conformance (docs/baselines.md), and rules shared by every method.
