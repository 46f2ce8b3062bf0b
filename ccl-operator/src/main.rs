//! `ccl-operator`: parse the command line and hand over to the library.

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = ccl_operator::Cli::parse();
    ccl_operator::main(cli)
}
