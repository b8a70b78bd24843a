//! The `world` binary: a thin wrapper over [`world::cli`].

fn main() -> std::process::ExitCode {
    world::cli::main_with_args(std::env::args_os())
}
