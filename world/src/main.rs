//! The `world` binary: a thin wrapper over [`world::cli`].

#![forbid(unsafe_code)]

fn main() -> std::process::ExitCode {
    world::cli::main_with_args(std::env::args_os())
}
