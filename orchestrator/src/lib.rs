//! The `cotrack` command line: one subcommand per file under `cmd/`, each parsing its flags
//! and calling the layers below (cotrack-experiment, cotrack-runtime, cotrack-compose); flags
//! several commands share are in [`args`]. A library so that the binary's `main` is one line.
//!
//! ```no_run
//! std::process::exit(if cotrack::cli::main() == std::process::ExitCode::SUCCESS { 0 } else { 1 });
//! ```

pub mod args;
pub mod cli;
pub mod cmd;
