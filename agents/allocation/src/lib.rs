//! The allocation core (pure, no I/O).
