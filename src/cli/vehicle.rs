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
    /// Check a folder of flight logs for fitting a vehicle: each PX4 ULog (.ulg) and ArduPilot
    /// DataFlash log (.bin) is usable (its airborne time and energy) or refused with the reason
    /// (no battery current, no flight, too short, clock gaps); other files are named as not
    /// read. Fails when no log is usable.
    CheckLogs {
        #[arg(long)]
        logs: PathBuf,
    },
    /// Fit a vehicle package from its own flights (the Matrice 100 CSV layout: flights/<id>.csv
    /// and flight-sheet.csv): the flight profile, an s-TCN and the Liu baseline, each model's
    /// prediction-error spread, the replay report on the held-out flights (VALIDATION.md) and
    /// the manifest (vehicle.json). Flights that cannot be used are named with the reason and
    /// left out.
    #[cfg(feature = "train")]
    Fit(FitArgs),
}

#[cfg(feature = "train")]
#[derive(clap::Args, Debug)]
pub struct FitArgs {
    /// The flights' folder.
    #[arg(long)]
    pub logs: PathBuf,
    /// The vehicle's name: 1 to 40 lower-case letters, digits and '-'.
    #[arg(long, value_parser = super::windfield::parse_site_name)]
    pub name: String,
    /// Its title in the registry (default: the name).
    #[arg(long)]
    pub title: Option<String>,
    /// What the flights are (their source and licence), as the replay report and the
    /// manifest name them (default: "the flights in LOGS").
    #[arg(long)]
    pub data_source: Option<String>,
    /// The package folder (default: vehicles/NAME, where `serve` and `assess` find it: a
    /// package is served from a folder of its vehicles folder named as the vehicle).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The train/validation/test split by flight id (default: the protocol's split of the
    /// folder's flights with --seed, written to the package).
    #[arg(long)]
    pub split: Option<PathBuf>,
    /// Seed of the split and of the TCN's training.
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    /// Cap on the TCN's epochs (early stopping usually ends sooner).
    #[arg(long, default_value_t = 120)]
    pub max_epochs: usize,
    /// Replay runs per flight in calm and estimated wind.
    #[arg(long, default_value_t = 8)]
    pub runs: usize,
    /// Replay runs per flight in the wind distribution.
    #[arg(long, default_value_t = 100)]
    pub distribution_runs: usize,
    /// Seed of the replays.
    #[arg(long, default_value_t = 7)]
    pub replay_seed: u64,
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
        #[cfg(feature = "train")]
        VehicleCommand::Fit(args) => fit(&args),
    }
}

/// `vehicle fit`: the package, and a line per step and refused flight.
#[cfg(feature = "train")]
fn fit(args: &FitArgs) -> Result<()> {
    use crate::train::{split, vehicle_fit};
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("vehicles").join(&args.name));
    let split = match &args.split {
        Some(path) => super::model::read_split(path)?,
        None => split::make_split(&crate::train::data::flight_ids(&args.logs)?, args.seed),
    };
    let mut command = format!(
        "flightrisk vehicle fit --logs {} --name {} --out {}",
        args.logs.display(),
        args.name,
        out.display()
    );
    if let Some(path) = &args.split {
        command += &format!(" --split {}", path.display());
    }
    if let Some(source) = &args.data_source {
        command += &format!(" --data-source {source:?}");
    }
    command += &format!(
        " --seed {} --max-epochs {} --runs {} --distribution-runs {} --replay-seed {}",
        args.seed, args.max_epochs, args.runs, args.distribution_runs, args.replay_seed
    );
    let opts = vehicle_fit::FitOptions {
        logs_dir: args.logs.clone(),
        data_source: args
            .data_source
            .clone()
            .unwrap_or_else(|| format!("the flights in {}", args.logs.display())),
        name: args.name.clone(),
        title: args.title.clone().unwrap_or_else(|| args.name.clone()),
        out_dir: out.clone(),
        split,
        tcn: crate::train::tcn::TcnConfig {
            seed: args.seed,
            max_epochs: args.max_epochs,
            ..Default::default()
        },
        runs: args.runs,
        distribution_runs: args.distribution_runs,
        replay_seed: args.replay_seed,
        command,
    };
    let control = &mut vehicle_fit::FitControl {
        cancel: &std::sync::atomic::AtomicBool::new(false),
        on_step: &mut |_, step| eprintln!("{step}"),
        on_epoch: &mut |r| {
            eprintln!(
                "s-tcn epoch {:3}  train loss {:.4}  validation MAPE {:.2} %  {:.1} s",
                r.epoch, r.train_loss, r.validation_mape_percent, r.seconds
            )
        },
    };
    let outcome = vehicle_fit::fit(&opts, control)?;
    eprintln!(
        "wrote {} ({} flights refused); its replay report: {}; routes name it as \"vehicle\": {{\"name\": \"{}\"}}",
        out.join(vehicle_fit::MANIFEST_FILE).display(),
        outcome.refused.len(),
        out.join(&outcome.manifest.validation_report).display(),
        outcome.manifest.name
    );
    Ok(())
}

/// One line per file of `dir`, in name order (a reader that closes the pipe early, as `head`
/// does, ends the listing, not the process).
fn check_logs(dir: &std::path::Path) -> Result<()> {
    use anyhow::Context;
    use std::io::Write;
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("reading {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    let mut usable = 0;
    let mut out = std::io::stdout().lock();
    for f in &files {
        let name = f.file_name().unwrap_or_default().to_string_lossy();
        let line = match check_log(f) {
            None => format!(
                "{name}: not read: only PX4 ULog (.ulg) and ArduPilot DataFlash (.bin) logs are read"
            ),
            Some(Ok(log)) => {
                usable += 1;
                format!(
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
                )
            }
            Some(Err(why)) => format!("{name}: refused: {why}"),
        };
        match writeln!(out, "{line}") {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
            r => r?,
        }
    }
    anyhow::ensure!(usable > 0, "no usable log in {}", dir.display());
    Ok(())
}

/// The log at `path` read by its format's reader (by extension); `None` for other files.
fn check_log(
    path: &std::path::Path,
) -> Option<Result<crate::train::log_checks::PowerLog, crate::train::log_checks::Refusal>> {
    let ext = path.extension()?.to_string_lossy().to_ascii_lowercase();
    match ext.as_str() {
        "ulg" => Some(crate::train::ulog::read_power_log(path)),
        "bin" => Some(crate::train::dataflash::read_power_log(path)),
        _ => None,
    }
}
