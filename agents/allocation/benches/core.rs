//! Criterion benchmarks of the allocation core (filled in below).
fn main() {}
