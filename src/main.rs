//! The `relmo` binary: parses the command line and hands over to [`relmo::cli`].

fn main() -> std::process::ExitCode {
    relmo::cli::main()
}
