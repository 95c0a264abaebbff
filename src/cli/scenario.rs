//! `forcefuse scenario`: print the embedded default scenario or paper cell, or check a scenario
//! file.

use std::path::PathBuf;

use anyhow::{Context, bail};
use forcefuse::scenario::{DEFAULT_SCENARIO_TOML, PAPER_CELL_SCENARIO_TOML, Scenario};

#[derive(clap::Args, Debug)]
pub struct ScenarioArgs {
    /// Print the embedded default scenario (the paper's cell) to standard output, every key
    /// with its unit; the optional keys beyond the observer's model class commented out at their
    /// defaults.
    #[arg(long)]
    print_default: bool,
    /// Print the embedded paper cell (the default cell with the compliant tool mount between the
    /// wrist sensor and the tool body, the one `forcefuse demo` runs beside the default).
    #[arg(long, conflicts_with = "print_default")]
    print_paper_cell: bool,
    /// Parse and validate a scenario file.
    #[arg(long, value_name = "S.toml", conflicts_with_all = ["print_default", "print_paper_cell"])]
    check: Option<PathBuf>,
}

pub fn run(args: &ScenarioArgs) -> anyhow::Result<()> {
    if args.print_default {
        print!("{DEFAULT_SCENARIO_TOML}");
        return Ok(());
    }
    if args.print_paper_cell {
        print!("{PAPER_CELL_SCENARIO_TOML}");
        return Ok(());
    }
    let Some(path) = &args.check else {
        bail!("nothing to do: pass --print-default, --print-paper-cell or --check S.toml");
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
