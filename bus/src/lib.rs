//! The bus: everything that crosses a process boundary.
