//! The `shapecorr` command-line tool. `main` calls [`run`] and maps errors to exit codes here
//! only: 0 on success, 2 on any error (message on stderr).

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
