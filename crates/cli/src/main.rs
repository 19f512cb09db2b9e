//! `wsmap`: manipulability and singularity maps of robot mechanisms.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod error;
mod eval;
mod output;

pub use error::CliError;

#[derive(Parser)]
#[command(
    name = "wsmap",
    version,
    about = "Manipulability and singularity maps of general constrained mechanisms"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Evaluate the configurations listed in a CSV file and print one row of results per configuration.
    Eval(eval::EvalArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Eval(args) => eval::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("wsmap: error: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
