//! The `agent` binary: a thin wrapper over [`agents::cli`].

fn main() -> std::process::ExitCode {
    agents::cli::main_with_args(std::env::args_os())
}
