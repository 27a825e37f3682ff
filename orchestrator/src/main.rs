//! `cotrack`: run scenarios in process (`sim`), redraw figures (`report`), benchmark (`bench`).

mod cli;
mod cmd;
mod experiment;
mod inputs;
mod output;
mod plots;
mod scenario;

fn main() -> std::process::ExitCode {
    cli::main()
}
