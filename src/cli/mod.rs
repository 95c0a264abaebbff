//! Command-line interface: one file per subcommand.

mod calibrate;
mod demo;
mod observe;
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
    /// Run the self-calibration procedure on a calibration log and write the calibration file.
    Calibrate(calibrate::CalibrateArgs),
    /// Print or check scenario files.
    Scenario(scenario::ScenarioArgs),
    /// Estimate the contact force offline over a log: the observer and every baseline.
    Observe(observe::ObserveArgs),
}

pub fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result: anyhow::Result<()> = match cli.command {
        None => demo::run(&demo::DemoArgs::defaults()),
        Some(Command::Demo(args)) => demo::run(&args),
        Some(Command::Simulate(args)) => simulate::run(&args),
        Some(Command::Scenario(args)) => scenario::run(&args),
        Some(Command::Calibrate(args)) => calibrate::run(&args),
        Some(Command::Observe(args)) => observe::run(&args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
