//! The `forcefuse` command-line tool. Without a subcommand it runs the demo.

mod cli;

fn main() -> std::process::ExitCode {
    // A closed pipe (`forcefuse … | head`) ends the program quietly, as for any Unix tool,
    // instead of a panic on the next print.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    cli::main()
}
