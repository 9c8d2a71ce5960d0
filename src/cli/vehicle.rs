//! `flightrisk vehicle`: the vehicle manifests of `vehicles/`.

use super::Paths;
use anyhow::Result;
use clap::Subcommand;
use std::path::PathBuf;

#[derive(Subcommand, Debug)]
pub enum VehicleCommand {
    /// Write the Matrice 100's manifest (airframe, flight profile, energy models and their
    /// figures, battery, and the envelope its training and validation flights span) from the
    /// data and models/.
    Manifest {
        #[arg(long, default_value = "models/split.json")]
        split: PathBuf,
        #[arg(long, default_value = "models")]
        models_dir: PathBuf,
        #[arg(long, default_value = "vehicles/m100/vehicle.json")]
        out: PathBuf,
    },
    /// Check a folder of flight logs for fitting a vehicle: each PX4 ULog (.ulg) is usable (its
    /// airborne time and energy) or refused with the reason (no battery current, no flight, too
    /// short, clock gaps); other files are named as not read. Fails when no log is usable.
    CheckLogs {
        #[arg(long)]
        logs: PathBuf,
    },
}

pub(super) fn run(paths: &Paths, cmd: VehicleCommand) -> Result<()> {
    match cmd {
        VehicleCommand::Manifest {
            split,
            models_dir,
            out,
        } => {
            let manifest = crate::train::vehicle_manifest::m100(
                &paths.m100_dir(),
                &super::model::read_split(&split)?,
                &split.display().to_string(),
                &models_dir,
            )?;
            super::write_json(&out, &manifest)?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
        VehicleCommand::CheckLogs { logs } => check_logs(&logs),
    }
}

/// One line per file of `dir`, in name order.
fn check_logs(dir: &std::path::Path) -> Result<()> {
    use anyhow::Context;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let mut usable = 0;
    for f in &files {
        let name = f.file_name().unwrap_or_default().to_string_lossy();
        if f.extension().is_none_or(|e| e != "ulg") {
            println!("{name}: not read: only PX4 ULog (.ulg) files are read so far");
            continue;
        }
        match crate::train::ulog::read_power_log(f) {
            Ok(log) => {
                usable += 1;
                println!(
                    "{name}: usable: {:.1} s airborne, {:.2} kJ, mean {:.0} W, {} pack(s){}",
                    log.airborne_s,
                    log.airborne_energy_kj,
                    log.mean_power_w(),
                    log.packs,
                    if log.complete {
                        ""
                    } else {
                        ", the file truncated"
                    }
                );
            }
            Err(why) => println!("{name}: refused: {why}"),
        }
    }
    anyhow::ensure!(usable > 0, "no usable log in {}", dir.display());
    Ok(())
}
