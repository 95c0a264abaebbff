//! `forcefuse plan`: write the plan (the reference a robot controller executes) of a motion
//! program for a cell, or print the default cell description.

use std::path::PathBuf;

use anyhow::{Context, bail};
use forcefuse::experiment::ExperimentOptions;
use forcefuse::plan::{CellDescription, Plan, PlanProgram};
use forcefuse::program::{Approach, CalibrationOptions, FreeContactOptions, Schedule};

use super::simulate::ProgramKind;

#[derive(clap::Args, Debug)]
pub struct PlanArgs {
    /// Motion program (default with --print-default-cell: calibration).
    #[arg(long, value_enum)]
    program: Option<ProgramKind>,
    /// Approach of the free-contact or experiment program: x, y, z or oblique.
    #[arg(long)]
    axis: Option<Approach>,
    /// Cell description (default: the default scenario's cell for the program; see
    /// --print-default-cell).
    #[arg(long, value_name = "CELL.toml")]
    cell: Option<PathBuf>,
    /// Print the default cell description (of --program, default calibration) and exit.
    #[arg(long, conflicts_with_all = ["cell", "output", "force"])]
    print_default_cell: bool,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
    /// Output plan (CSV); `-` writes it to standard output (the summary then goes to standard
    /// error).
    #[arg(short = 'o', long = "output", value_name = "PLAN.csv")]
    output: Option<PathBuf>,
}

/// The program and its approach from the arguments.
fn program(args: &PlanArgs, kind: ProgramKind) -> anyhow::Result<PlanProgram> {
    Ok(match kind {
        ProgramKind::Calibration | ProgramKind::CalibrationCompact => {
            if args.axis.is_some() {
                bail!("--axis applies to --program free-contact and experiment only");
            }
            PlanProgram::Calibration
        }
        ProgramKind::FreeContact | ProgramKind::Experiment => {
            let Some(approach) = args.axis else {
                bail!("this program needs --axis x|y|z|oblique");
            };
            if kind == ProgramKind::FreeContact {
                PlanProgram::FreeContact(approach)
            } else {
                PlanProgram::Experiment(approach)
            }
        }
    })
}

pub fn run(args: &PlanArgs) -> anyhow::Result<()> {
    if args.print_default_cell {
        let kind = program(args, args.program.unwrap_or(ProgramKind::Calibration))?;
        print!(
            "{}",
            CellDescription::default_for(kind)?.to_commented_toml()
        );
        return Ok(());
    }
    let Some(kind) = args.program else {
        bail!(
            "nothing to do: pass --program calibration|calibration-compact|free-contact|experiment, or --print-default-cell"
        );
    };
    let kind = program(args, kind)?;
    let Some(output) = &args.output else {
        bail!("--program needs -o PLAN.csv");
    };
    let inputs: Vec<&std::path::Path> = args.cell.iter().map(PathBuf::as_path).collect();
    super::check_outputs(&inputs, &[output], args.force)?;
    let cell = match &args.cell {
        Some(path) => {
            CellDescription::load(path).with_context(|| format!("reading {}", path.display()))?
        }
        None => CellDescription::default_for(kind)?,
    };
    let plan = match kind {
        PlanProgram::Calibration => {
            let options = CalibrationOptions {
                schedule: args
                    .program
                    .map_or(Schedule::Compact, ProgramKind::schedule),
                ..CalibrationOptions::default()
            };
            Plan::calibration(&cell, &options)?
        }
        PlanProgram::FreeContact(approach) => {
            Plan::free_contact(&cell, &FreeContactOptions::approach(approach))?
        }
        PlanProgram::Experiment(approach) => {
            Plan::free_contact(&cell, &ExperimentOptions::paper(approach).trajectory)?
        }
    };
    let to_stdout = super::is_stdio(output);
    if to_stdout {
        plan.write_csv(std::io::stdout().lock())
            .context("writing the plan to standard output")?;
    } else {
        plan.write(output)
            .with_context(|| format!("writing {}", output.display()))?;
    }
    let guarded = plan
        .rows
        .iter()
        .filter(|r| r.guard_force_n.is_some())
        .count();
    let summary = format!(
        "wrote {} ({} rows, {:.3} s at h = {} s; {} guarded rows)",
        output.display(),
        plan.rows.len(),
        plan.duration_s(),
        plan.sample_period_s,
        guarded
    );
    if to_stdout {
        eprintln!("{summary}");
    } else {
        println!("{summary}");
    }
    Ok(())
}
