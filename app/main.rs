//! The `sous` command line.

fn main() -> std::process::ExitCode {
    sous::cli::run()
}
