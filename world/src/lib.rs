//! The world process library.
