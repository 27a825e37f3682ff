//! `cotrack`: run scenarios in process (`sim`), redraw figures (`report`), benchmark (`bench`).

fn main() -> std::process::ExitCode {
    cotrack::cli::main()
}
