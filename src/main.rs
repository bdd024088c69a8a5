//! `robossis`: the command-line front end of the Robossis digital twin.

mod cli;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = cli::Cli::parse();
    match cli::run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        // The one place where a failure becomes an exit code (see `robossis --help`).
        Err(error) => {
            // What the command had to show (a run's summary) goes to standard output whatever
            // the exit code; the failure, last, to standard error.
            if let Some(output) = &error.output {
                use std::io::Write;
                let mut out = std::io::stdout().lock();
                let _ = out.write_all(output.as_bytes()).and_then(|()| out.flush());
            }
            eprintln!("error: {}", error.chain());
            ExitCode::from(error.exit_code())
        }
    }
}
