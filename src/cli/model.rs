//! `flightrisk model` (the split, training, the report, the Liu fit) and `flightrisk
//! validate` (the real flights replayed).

use super::{Paths, write_json};
use crate::train::{data, split};
use anyhow::{Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Write the fixed train/validation/test split of the Matrice 100 flights.
    Split {
        #[arg(long, default_value = "models/split.json")]
        out: PathBuf,
        #[arg(long, default_value_t = 42)]
        seed: u64,
    },
    /// Evaluate the shipped models and rewrite models/REPORT.md, per-flight.csv and the plots
    /// (no training).
    #[cfg(feature = "train")]
    Report {
        #[arg(long, default_value = "models/split.json")]
        split: PathBuf,
        #[arg(long, default_value = "models")]
        models_dir: PathBuf,
        /// TrueType font for the plots' text (default: the embedded DejaVu Sans).
        #[arg(long)]
        font: Option<PathBuf>,
    },
    /// The cross-payload hold-out: train an s-TCN and a Liu fit on the 0 and 250 g training and
    /// validation flights, score every way of answering for the 500 g test and random-route
    /// flights beside the shipped s-TCN, and write the table (models/PAYLOAD-HOLDOUT.md).
    #[cfg(feature = "train")]
    PayloadHoldout {
        #[arg(long, default_value = "models/split.json")]
        split: PathBuf,
        /// The shipped s-TCN's manifest, the reference.
        #[arg(long, default_value = "models/s-tcn.json")]
        shipped: PathBuf,
        #[arg(long, default_value = "models/PAYLOAD-HOLDOUT.md")]
        out: PathBuf,
        #[arg(long, default_value_t = 42)]
        seed: u64,
        /// Cap on epochs (early stopping usually ends sooner).
        #[arg(long, default_value_t = 120)]
        max_epochs: usize,
    },
    /// Train the s-TCN and b-TCN on the split and export them to ONNX, train the LSTM baselines,
    /// evaluate everything beside the Liu model, and write models/REPORT.md, per-flight.csv and
    /// the plots.
    #[cfg(feature = "train")]
    Train(TrainArgs),
    /// Fit the Liu 2017 model on the training flights and write its manifest with metrics.
    FitLiu {
        #[arg(long, default_value = "models/split.json")]
        split: PathBuf,
        #[arg(long, default_value = "models/liu.json")]
        out: PathBuf,
    },
}

/// The networks `model train` fits.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Arch {
    /// The small TCN (16 filters), the shipped model.
    STcn,
    /// The big TCN (64 filters).
    BTcn,
    /// The small LSTM baseline (3 layers of 16).
    SLstm,
    /// The big LSTM baseline (3 layers of 64).
    BLstm,
    All,
}

impl Arch {
    /// Whether training `self` includes `net`.
    pub fn includes(self, net: Arch) -> bool {
        self == Arch::All || self == net
    }

    /// The network's name in models/ (`s-tcn`, ...).
    pub fn name(self) -> &'static str {
        match self {
            Arch::STcn => "s-tcn",
            Arch::BTcn => "b-tcn",
            Arch::SLstm => "s-lstm",
            Arch::BLstm => "b-lstm",
            Arch::All => "all",
        }
    }
}

/// The TCNs and their filters; the LSTMs and their units.
#[cfg(feature = "train")]
const TCNS: [(Arch, usize); 2] = [(Arch::STcn, 16), (Arch::BTcn, 64)];
#[cfg(feature = "train")]
const LSTMS: [(Arch, usize); 2] = [(Arch::SLstm, 16), (Arch::BLstm, 64)];

#[derive(Args, Debug)]
pub struct TrainArgs {
    #[arg(long, default_value = "models/split.json")]
    pub split: PathBuf,
    #[arg(long, default_value = "models")]
    pub models_dir: PathBuf,
    /// Which networks.
    #[arg(long, value_enum, default_value_t = Arch::All)]
    pub arch: Arch,
    /// Cap on epochs (early stopping usually ends sooner).
    #[arg(long, default_value_t = 120)]
    pub max_epochs: usize,
    #[arg(long, default_value_t = 42)]
    pub seed: u64,
    /// TrueType font for the plots' text (default: the embedded DejaVu Sans).
    #[arg(long)]
    pub font: Option<PathBuf>,
    /// Train the TCNs on the anemometer readings turned back into the true air-relative
    /// velocity (the calibrated sensor model inverted), named `<arch>-true-air`: the
    /// alternative to simulating the sensor. Replay them with `validate --ideal-anemometer`.
    #[arg(long)]
    pub true_airspeed: bool,
}

#[derive(Args, Debug)]
pub struct ValidateArgs {
    #[arg(long, default_value = "models/split.json")]
    pub split: PathBuf,
    /// Energy model manifests.
    #[arg(long, default_values = ["models/s-tcn.json", "models/b-tcn.json", "models/liu.json"])]
    pub models: Vec<PathBuf>,
    /// Runs per flight (calm and estimated wind).
    #[arg(long, default_value_t = 8)]
    pub runs: usize,
    /// Runs per flight with the wind distribution and turbulence.
    #[arg(long, default_value_t = 100)]
    pub distribution_runs: usize,
    #[arg(long, default_value_t = 7)]
    pub seed: u64,
    /// Fit the flight profile on the training and validation flights and write
    /// models/flight-profile.json instead (rebuild, then validate, to use it).
    #[arg(long)]
    pub calibrate: bool,
    /// Fit each model's prediction error (the spread of real flights beyond the simulated
    /// wind) on the same flights and write models/prediction-error.json instead (after a
    /// rebuild with the committed profile; rebuild again to use it).
    #[arg(long, conflicts_with = "calibrate")]
    pub calibrate_spread: bool,
    /// Print a summary per model, profile, wind and set instead of writing the report.
    #[arg(long)]
    pub summary: bool,
    /// Feed the energy models the true air-relative velocity instead of the profile's
    /// simulated anemometer (for models trained with `model train --true-airspeed`).
    #[arg(long)]
    pub ideal_anemometer: bool,
}

pub(super) fn read_split(path: &Path) -> Result<split::Split> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

pub(super) fn run(paths: &Paths, cmd: ModelCommand) -> Result<()> {
    match cmd {
        ModelCommand::Split { out, seed } => {
            let ids = data::flight_ids(&paths.m100_dir())?;
            let s = split::make_split(&ids, seed);
            write_json(&out, &s)?;
            eprintln!(
                "{} train, {} validation, {} test, {} random -> {}",
                s.train.len(),
                s.validation.len(),
                s.test.len(),
                s.random.len(),
                out.display()
            );
            Ok(())
        }
        ModelCommand::FitLiu { split, out } => fit_liu(paths, &split, &out),
        #[cfg(feature = "train")]
        ModelCommand::Train(args) => train(paths, &args),
        #[cfg(feature = "train")]
        ModelCommand::PayloadHoldout {
            split,
            shipped,
            out,
            seed,
            max_epochs,
        } => payload_holdout(paths, &split, &shipped, &out, seed, max_epochs),
        #[cfg(feature = "train")]
        ModelCommand::Report {
            split,
            models_dir,
            font,
        } => {
            use crate::train::pipeline;
            let sets = pipeline::load_sets(&paths.m100_dir(), &read_split(&split)?)?;
            pipeline::report(
                &models_dir,
                &sets,
                font.as_deref(),
                "flightrisk model report",
            )?;
            eprintln!("wrote {}", models_dir.join("REPORT.md").display());
            Ok(())
        }
    }
}

/// `flightrisk validate`: the report, or one of the calibrations it is built on.
pub(super) fn validate(paths: &Paths, args: &ValidateArgs) -> Result<()> {
    use crate::replay::report;
    let opts = report::ValidateOptions {
        data_dir: paths.m100_dir(),
        data_source: report::M100_FLIGHTS.into(),
        split: read_split(&args.split)?,
        models: args.models.clone(),
        runs: args.runs,
        distribution_runs: args.distribution_runs,
        seed: args.seed,
        ideal_anemometer: args.ideal_anemometer,
        constants: crate::replay::run::ReplayConstants::committed(),
        profile_file: crate::vehicle::calibration::CALIBRATION_FILE.into(),
        spread_file: crate::sim::PREDICTION_ERROR_FILE.into(),
    };
    if args.calibrate {
        let out = Path::new(crate::vehicle::calibration::CALIBRATION_FILE);
        report::write_calibration(&opts, out)
    } else if args.calibrate_spread {
        report::write_spread_calibration(&opts, Path::new(crate::sim::PREDICTION_ERROR_FILE))
    } else if args.summary {
        report::print_summary(&opts)
    } else {
        report::write_report(&opts, Path::new("models"), "flightrisk validate")?;
        eprintln!("wrote models/VALIDATION.md and models/replay-routes.json");
        Ok(())
    }
}

#[cfg(feature = "train")]
fn train(paths: &Paths, args: &TrainArgs) -> Result<()> {
    use crate::train::pipeline;
    use crate::train::tcn::TcnConfig;
    let split_path = &args.split;
    let mut sets = pipeline::load_sets(&paths.m100_dir(), &read_split(split_path)?)?;
    if args.true_airspeed {
        sets = sets.with_true_airspeed(&crate::vehicle::calibration::m100().anemometer);
    }
    for (arch, filters) in TCNS.into_iter().filter(|(a, _)| args.arch.includes(*a)) {
        let name = &if args.true_airspeed {
            format!("{}-true-air", arch.name())
        } else {
            arch.name().to_string()
        };
        let cfg = TcnConfig {
            filters,
            seed: args.seed,
            max_epochs: args.max_epochs,
            ..TcnConfig::default()
        };
        eprintln!("training {name} ({filters} filters)");
        pipeline::train_and_ship_tcn(
            name,
            &cfg,
            &sets,
            &args.models_dir,
            &split_path.display().to_string(),
            &format!(
                "flightrisk model train (trains {name} with seed {})",
                args.seed
            ),
            &mut |r| {
                eprintln!(
                    "{name} epoch {:3}  train loss {:.4}  validation MAPE {:.2} %  lr {:.1e}  {:.1} s",
                    r.epoch, r.train_loss, r.validation_mape_percent, r.learning_rate, r.seconds
                );
                std::ops::ControlFlow::Continue(())
            },
        )?;
    }
    if args.true_airspeed {
        // The experiment's models are replayed by `validate`, not reported beside the shipped.
        return Ok(());
    }
    for (arch, units) in LSTMS.into_iter().filter(|(a, _)| args.arch.includes(*a)) {
        let name = arch.name();
        let cfg = crate::train::lstm::LstmConfig {
            units,
            seed: args.seed,
            // The LSTMs converge within 40 epochs; --max-epochs can only lower that.
            max_epochs: args.max_epochs.min(40),
            ..Default::default()
        };
        eprintln!("training {name} (3 layers of {units})");
        pipeline::train_and_evaluate_lstm(name, &cfg, &sets, &args.models_dir, &mut |r| {
            eprintln!(
                "{name} epoch {:3}  train loss {:.4}  validation MAPE {:.2} %  {:.1} s",
                r.epoch, r.train_loss, r.validation_mape_percent, r.seconds
            )
        })?;
    }
    pipeline::report(
        &args.models_dir,
        &sets,
        args.font.as_deref(),
        "flightrisk model train",
    )?;
    eprintln!("wrote {}", args.models_dir.join("REPORT.md").display());
    Ok(())
}

#[cfg(feature = "train")]
fn payload_holdout(
    paths: &Paths,
    split: &Path,
    shipped: &Path,
    out: &Path,
    seed: u64,
    max_epochs: usize,
) -> Result<()> {
    use crate::train::{payload_holdout, pipeline, tcn::TcnConfig};
    let sets = pipeline::load_sets(&paths.m100_dir(), &read_split(split)?)?;
    let model = crate::energy::load_model(shipped)?;
    let shipped_power = |f: &crate::train::data::Flight| -> anyhow::Result<Vec<f64>> {
        let seq = crate::energy::FeatureSequence {
            rows: f.rows.clone(),
            density_kgpm3: f.density_kgpm3 as f32,
            payload_kg: f.payload_kg as f32,
        };
        let p = model.predict_power_w(std::slice::from_ref(&seq))?;
        Ok(p[0].iter().map(|&v| v as f64).collect())
    };
    let cfg = TcnConfig {
        seed,
        max_epochs,
        ..TcnConfig::default()
    };
    let holdout = payload_holdout::run(&sets, &cfg, &shipped_power, &mut |r| {
        eprintln!(
            "hold-out s-tcn epoch {:3}  train loss {:.4}  validation MAPE {:.2} %  {:.1} s",
            r.epoch, r.train_loss, r.validation_mape_percent, r.seconds
        )
    })?;
    let command = format!(
        "flightrisk model payload-holdout --split {} --shipped {} --out {} --seed {seed} --max-epochs {max_epochs}",
        split.display(),
        shipped.display(),
        out.display()
    );
    std::fs::write(out, payload_holdout::markdown(&holdout, &command))?;
    eprintln!("wrote {}", out.display());
    Ok(())
}

fn fit_liu(paths: &Paths, split_path: &Path, out: &Path) -> Result<()> {
    let mut manifest = crate::train::fit_liu_manifest(&paths.m100_dir(), &read_split(split_path)?)?;
    manifest.split_file = split_path.display().to_string();
    manifest.generated_by = format!(
        "flightrisk model fit-liu --split {} --out {}",
        split_path.display(),
        out.display()
    );
    eprintln!("fitted {:?}", manifest.model.params);
    for (set, mape) in &manifest.mape_percent {
        eprintln!("{set}: MAPE {mape:.2} %");
    }
    write_json(out, &manifest)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arch_names_match_the_value_names_and_all_includes_every_net() {
        for a in Arch::value_variants() {
            let value = a.to_possible_value().unwrap();
            assert_eq!(value.get_name(), a.name());
            assert!(Arch::All.includes(*a));
        }
        assert!(Arch::STcn.includes(Arch::STcn) && !Arch::STcn.includes(Arch::BTcn));
    }

    /// A typo in `--arch` stops the command before anything is trained or rewritten.
    #[cfg(feature = "train")]
    #[test]
    fn a_misspelt_arch_is_refused_by_the_parser() {
        use clap::Parser;
        let e =
            super::super::Cli::try_parse_from(["flightrisk", "model", "train", "--arch", "s-tnc"])
                .err()
                .unwrap()
                .to_string();
        assert!(e.contains("s-tcn") && e.contains("b-lstm"), "{e}");
    }
}
