//! `forcefuse scenario`: print the embedded default scenario, or check a scenario file.

use std::path::PathBuf;

use anyhow::{Context, bail};
use forcefuse::scenario::{DEFAULT_SCENARIO_TOML, Scenario};

#[derive(clap::Args, Debug)]
pub struct ScenarioArgs {
    /// Print the embedded default scenario (the paper's cell) to standard output, every key
    /// with its unit; the optional keys beyond the observer's model class commented out at their
    /// defaults.
    #[arg(long)]
    print_default: bool,
    /// Parse and validate a scenario file.
    #[arg(long, value_name = "S.toml", conflicts_with = "print_default")]
    check: Option<PathBuf>,
}

pub fn run(args: &ScenarioArgs) -> anyhow::Result<()> {
    if args.print_default {
        print!("{DEFAULT_SCENARIO_TOML}");
        return Ok(());
    }
    let Some(path) = &args.check else {
        bail!("nothing to do: pass --print-default or --check S.toml");
    };
    let scenario = Scenario::load(path).with_context(|| format!("checking {}", path.display()))?;
    println!(
        "{}: valid ({} accelerometer(s), h = {} s, {} substeps, tool {} kg)",
        path.display(),
        scenario.accelerometer.len(),
        scenario.sample_period_s,
        scenario.substeps,
        scenario.tool.mass_kg
    );
    Ok(())
}
