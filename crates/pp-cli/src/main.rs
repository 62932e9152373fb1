//! `pp`: fit, evaluate and apply predictive projections (Sprague, IJCAI 2009) on `.npy` or
//! `.csv` files.
//!
//! ```text
//! pp objective --states S --next-states S2 --actions A --matrix M [--repeat N]   # JSON on stdout
//! pp fit --states S --next-states S2 --actions A --n-components 2 --out map.json
//! pp baseline linear --states S --next-states S2 --actions A --n-components 2 --out map.json  # or pca, tica
//! pp transform --map map.json --states S --out z.csv
//! ```
//!
//! Every error is one line on stderr naming the file or flag it concerns, with exit status 2.
mod commands;

use pp_cli::{error, io};

use clap::{Parser, Subcommand};
use std::io::Write;
use std::process::ExitCode;

/// Predictive projections: learn a small state space in which the current state predicts
/// the next one under soft nearest-neighbour regression.
#[derive(Debug, Parser)]
#[command(name = "pp", version, about)]
struct Cli {
    /// What to do.
    #[command(subcommand)]
    command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
enum Command {
    /// Evaluate the objective and its gradient at a given matrix; prints one JSON object.
    Objective(commands::ObjectiveArgs),
    /// Fit a projection and write the state map (whitening, A, scaling) as JSON.
    Fit(Box<commands::FitArgs>),
    /// Compute a closed-form linear projection (PCA, TICA or the linear predictive
    /// projection) and write its state map as JSON, for `pp transform`.
    Baseline(commands::BaselineArgs),
    /// Map states through a fitted state map; writes n x d.
    Transform(commands::TransformArgs),
}

/// Exit status of every failure: bad input, bad flags, unreadable or unwritable files.
const FAILURE: u8 = 2;

/// Renders a clap error as one line: its message without the usage block and the blank lines.
fn one_line(err: &clap::Error) -> String {
    let text = err.render().to_string();
    let parts: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .collect();
    format!("{} (see --help)", parts.join(" "))
}

/// Prints `line` on stdout; a closed pipe is an error, not a panic.
fn print_line(line: String) -> error::Result<()> {
    let mut out = std::io::stdout().lock();
    writeln!(out, "{line}")
        .and_then(|()| out.flush())
        .map_err(|e| error::CliError::Output { what: "stdout", message: format!("cannot write the result: {e}") })
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(err) if !err.use_stderr() => err.exit(), // --help, --version
        Err(err) => {
            eprintln!("{}", one_line(&err));
            return ExitCode::from(FAILURE);
        }
    };
    let result = match &cli.command {
        Command::Objective(args) => commands::objective(args).and_then(print_line),
        Command::Fit(args) => commands::fit(args),
        Command::Baseline(args) => commands::baseline(args),
        Command::Transform(args) => commands::transform(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(err) => {
            eprintln!("error: {err}");
            ExitCode::from(FAILURE)
        }
    }
}
