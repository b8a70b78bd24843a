//! The agent process library.
