//! `ipercept`: interactive perception of articulated objects from the command line.

use clap::{CommandFactory, Parser, Subcommand};

/// Interactive perception of articulated objects: rigid bodies, their motion and the joints between them.
#[derive(Debug, Parser)]
#[command(name = "ipercept", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command {
        None => {
            Cli::command().print_help()?;
            Ok(())
        }
        Some(command) => match command {},
    }
}
