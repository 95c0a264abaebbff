//! Command-line interface: one file per subcommand.

mod demo;
mod scenario;
mod simulate;

use clap::{Parser, Subcommand};

/// Self-calibrating 3D contact-force observer.
#[derive(Parser, Debug)]
#[command(name = "forcefuse", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// The demo (the default): simulated self-calibration, the paper's experiments, figures and
    /// a report in one directory.
    Demo(demo::DemoArgs),
    /// Run a motion program on the simulated cell and write the log (with ground truth).
    Simulate(simulate::SimulateArgs),
    /// Print or check scenario files.
    Scenario(scenario::ScenarioArgs),
}

pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        None => demo::run(&demo::DemoArgs::defaults()),
        Some(Command::Demo(args)) => demo::run(&args),
        Some(Command::Simulate(args)) => simulate::run(&args),
        Some(Command::Scenario(args)) => scenario::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
