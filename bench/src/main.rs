//! The `patrolbench` command line: a thin dispatch over the library.

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "patrolbench", version, about = "Multi-robot dynamic task allocation bench")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Rebuild the figures (figures/*.svg) and index.html of a run folder from its raw files
    /// (summary.json, visits.csv, timeseries.csv) and print the Table-3 table.
    Report {
        /// The run folder.
        dir: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Report { dir } => match patrolbench::report::build_report(&dir) {
            Ok(report) => {
                print!("{}", patrolbench::report::table3_text(&report.summary));
                println!("report: {}", report.index.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("patrolbench report: {e}");
                ExitCode::FAILURE
            }
        },
    }
}
