//! `forcefuse import`: a ROS 2 bag and a topic map in, a SPEC §8 log out (see `docs/ros2.md`).

use std::path::PathBuf;

use anyhow::Context;
use forcefuse::bag::{BagMap, import_bag};

#[derive(clap::Args, Debug)]
pub struct ImportArgs {
    /// The rosbag2: an .mcap file, a .db3 (sqlite3) file, or the bag directory with its
    /// metadata.yaml.
    #[arg(value_name = "BAG")]
    bag: PathBuf,
    /// Topic map: which topic carries the wrench, the pose, the reference, the accelerometers
    /// and the phase, and the log's sample period (see docs/ros2.md).
    #[arg(long, value_name = "MAP.toml")]
    map: PathBuf,
    /// Overwrite the output if it exists.
    #[arg(long)]
    force: bool,
    /// Output log (CSV); `-` writes it to standard output (the report goes to standard error
    /// in any case).
    #[arg(short = 'o', long = "output", value_name = "LOG.csv")]
    output: PathBuf,
}

pub fn run(args: &ImportArgs) -> anyhow::Result<()> {
    super::check_outputs(
        &[args.bag.as_path(), args.map.as_path()],
        &[args.output.as_path()],
        args.force,
    )?;
    let map = BagMap::load(&args.map)?;
    let imported =
        import_bag(&args.bag, &map).with_context(|| format!("importing {}", args.bag.display()))?;
    super::write_log_arg(&args.output, &imported.log, None, args.force)?;
    let files: Vec<String> = imported
        .files
        .iter()
        .map(|f| f.display().to_string())
        .collect();
    eprintln!(
        "{} ({}): first sample at {}.{:09} s since the epoch",
        files.join(", "),
        imported.storage.name(),
        imported.start_epoch_ns.div_euclid(1_000_000_000),
        imported.start_epoch_ns.rem_euclid(1_000_000_000)
    );
    eprint!("{}", imported.report);
    eprintln!("wrote {}", args.output.display());
    Ok(())
}
