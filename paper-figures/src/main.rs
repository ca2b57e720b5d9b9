//! `paper-figures [--results DIR] [--out DIR]`: the figures of a results folder (see the
//! library's docs; `isoaccel figures` is the same command).

use std::process::ExitCode;

use clap::Parser;

/// Draw the plots, tables and contact sheets of a results folder.
#[derive(Parser, Debug)]
#[command(name = "paper-figures", version, about)]
struct Cli {
    #[command(flatten)]
    args: paper_figures::FigureArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match paper_figures::main_with(&cli.args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("paper-figures: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
