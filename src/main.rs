//! The `forcefuse` command-line tool. Without a subcommand it runs the demo.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
