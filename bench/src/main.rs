//! The `patrolbench` binary: a thin wrapper over [`patrolbench::cli`].

fn main() -> std::process::ExitCode {
    patrolbench::cli::main()
}
