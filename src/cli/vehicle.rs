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
    }
}
