//! The `shapecorr` command-line tool. `main` calls [`run`] and maps errors to exit codes here
//! only: 0 on success, 2 on any error (message on stderr).

// `summary.json`'s parameters are one `json!` object of every option, deeper than the macro's
// default recursion limit (128).
#![recursion_limit = "256"]

mod commands;
mod pipeline_cmds;

use clap::Parser;

fn main() {
    let cli = commands::Cli::parse();
    match commands::run(cli) {
        Ok(()) => {}
        Err(e) => {
            eprintln!("shapecorr: error: {e:#}");
            std::process::exit(2);
        }
    }
}
