//! `robossis`: the command-line front end of the Robossis digital twin.

mod acquisition;
mod cli;
mod export;
mod pipeline;
mod recording;
mod robot_info;
mod run;
mod scenario_file;
mod sweep;
mod xray;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(failure) => {
            eprintln!("error: {:#}", failure.error());
            ExitCode::from(failure.exit_code())
        }
    }
}
