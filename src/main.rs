//! `flightrisk` command line: wires configuration to the library; no logic of its own.

use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use flightrisk::assess::{AssessContext, Limits, assess, dto::AssessmentRequest};
use flightrisk::site::SiteCatalog;
use flightrisk::train::{self, data, split};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "flightrisk",
    version,
    about = "Flight energy risk (CVaR) of multirotor routes"
)]
struct Cli {
    /// Folder with the shared data (m100-energy/, windfields/hawkins/).
    #[arg(
        long,
        global = true,
        env = "FLIGHTRISK_DATA_DIR",
        default_value = "../shared/data"
    )]
    data_dir: PathBuf,
    /// Folder of site folders (each with a site.json) to load besides the data directory's.
    #[arg(
        long,
        global = true,
        env = "FLIGHTRISK_WINDFIELDS_DIR",
        default_value = "windfields"
    )]
    windfields_dir: PathBuf,
    /// Energy model manifest to load.
    #[arg(
        long,
        global = true,
        env = "FLIGHTRISK_MODEL",
        default_value = "models/s-tcn.json"
    )]
    model: PathBuf,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Assess the routes of a request (the body of POST /v1/assessments) and print the result JSON.
    Assess {
        /// Request file, or - for standard input.
        request: PathBuf,
        /// Override every route's run count.
        #[arg(long)]
        runs: Option<u64>,
        /// Override every route's seed.
        #[arg(long)]
        seed: Option<u64>,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Compact output instead of pretty JSON.
        #[arg(long)]
        compact: bool,
    },
    /// Coverage sweep: out-and-back missions to goals around a take-off point, their CVaR, and
    /// the coverable area; writes DIR/sweep.json, DIR/sweep.png and, on geo-referenced sites,
    /// DIR/sweep.geojson.
    Sweep {
        /// Sweep request file.
        request: PathBuf,
        #[arg(long)]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// Run the HTTP service on the loaded model and wind fields (JSON logs on stderr).
    Serve(Box<flightrisk::config::ServeArgs>),
    /// Print the OpenAPI document (the committed openapi/flightrisk.json).
    Openapi,
    /// Wind-field tooling.
    #[command(subcommand)]
    Windfield(WindfieldCommand),
    /// Energy-model tooling.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Replay the real Matrice 100 flights through the engine, compare predicted with measured
    /// energy and flight time, and write models/VALIDATION.md and models/replay-routes.json.
    Validate {
        #[arg(long, default_value = "models/split.json")]
        split: PathBuf,
        /// Energy model manifests.
        #[arg(long, default_values = ["models/s-tcn.json", "models/b-tcn.json", "models/liu.json"])]
        models: Vec<PathBuf>,
        /// Runs per flight (calm and estimated wind).
        #[arg(long, default_value_t = 8)]
        runs: usize,
        /// Runs per flight with the wind distribution and turbulence.
        #[arg(long, default_value_t = 100)]
        distribution_runs: usize,
        #[arg(long, default_value_t = 7)]
        seed: u64,
        /// Fit the flight profile on the training and validation flights and write
        /// models/flight-profile.json instead (rebuild, then validate, to use it).
        #[arg(long)]
        calibrate: bool,
        /// Fit each model's prediction error (the spread of real flights beyond the simulated
        /// wind) on the same flights and write models/prediction-error.json instead (after a
        /// rebuild with the committed profile; rebuild again to use it).
        #[arg(long, conflicts_with = "calibrate")]
        calibrate_spread: bool,
        /// Print a summary per model, profile, wind and set instead of writing the report.
        #[arg(long)]
        summary: bool,
        /// Feed the energy models the true air-relative velocity instead of the profile's
        /// simulated anemometer (for models trained with `model train --true-airspeed`).
        #[arg(long)]
        ideal_anemometer: bool,
    },
}

#[derive(Subcommand)]
enum WindfieldCommand {
    /// Compute a shipped site's wind fields with OpenFOAM (apt-get install openfoam) and write
    /// its site folder.
    Build {
        /// campus or city.
        site: String,
        /// A seconds-long smoke case (2 buildings, 2 directions, coarse mesh, 10 iterations).
        #[arg(long)]
        tiny: bool,
        /// Site folder to write (default windfields/<site>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Where the OpenFOAM cases are written.
        #[arg(long, default_value = "target/cfd")]
        work: PathBuf,
        /// Cases run at once (default: cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Convert wind fields others produced into a site folder.
    #[command(subcommand)]
    Import(ImportCommand),
    /// PNG map of a site folder's horizontal wind at one height for one inlet direction.
    Plot {
        /// Site folder (with site.json).
        site: PathBuf,
        /// Inlet direction the wind comes from, degrees.
        #[arg(long)]
        direction: f64,
        /// Height above ground, m.
        #[arg(long, default_value_t = 20.0)]
        height: f64,
        #[arg(long)]
        out: PathBuf,
        /// TrueType font for the plots' text (default: the embedded DejaVu Sans).
        #[arg(long)]
        font: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
enum ImportCommand {
    /// The external hawkins CFD map of the data directory (x North / y West, one slice).
    Hawkins {
        #[arg(long)]
        out: PathBuf,
    },
    /// One VTK structured grid per inlet direction (legacy .vtk or XML .vti/.vtr; coordinates
    /// in the site's ENU metres).
    Vtk {
        /// Site name.
        #[arg(long)]
        name: String,
        /// DEG=FILE: the field for wind from DEG degrees (repeat, at least twice).
        #[arg(long = "direction", required = true)]
        directions: Vec<String>,
        /// Point array holding the velocity (default: the first 3-component one).
        #[arg(long)]
        array: Option<String>,
        /// Inlet speed the fields were computed for, m/s.
        #[arg(long)]
        reference_speed_mps: f64,
        #[arg(long, default_value_t = 10.0)]
        reference_height_m: f64,
        #[arg(long, default_value_t = 0.1)]
        roughness_length_m: f64,
        /// WGS84 origin of the ENU frame: LAT,LON,HEIGHT.
        #[arg(long)]
        geo_origin: Option<String>,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum ModelCommand {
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
    /// Train the s-TCN and b-TCN on the split and export them to ONNX, train the LSTM baselines,
    /// evaluate everything beside the Liu model, and write models/REPORT.md, per-flight.csv and
    /// the plots.
    #[cfg(feature = "train")]
    Train {
        #[arg(long, default_value = "models/split.json")]
        split: PathBuf,
        #[arg(long, default_value = "models")]
        models_dir: PathBuf,
        /// Which networks: s-tcn, b-tcn, s-lstm, b-lstm, or all.
        #[arg(long, default_value = "all")]
        arch: String,
        /// Cap on epochs (early stopping usually ends sooner).
        #[arg(long, default_value_t = 120)]
        max_epochs: usize,
        #[arg(long, default_value_t = 42)]
        seed: u64,
        /// TrueType font for the plots' text (default: the embedded DejaVu Sans).
        #[arg(long)]
        font: Option<PathBuf>,
        /// Train the TCNs on the anemometer readings turned back into the true air-relative
        /// velocity (the calibrated sensor model inverted), named `<arch>-true-air`: the
        /// alternative to simulating the sensor. Replay them with `validate --anemometer ideal`.
        #[arg(long)]
        true_airspeed: bool,
    },
    /// Fit the Liu 2017 model on the training flights and write its manifest with metrics.
    FitLiu {
        #[arg(long, default_value = "models/split.json")]
        split: PathBuf,
        #[arg(long, default_value = "models/liu.json")]
        out: PathBuf,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    flightrisk::telemetry::init(if matches!(cli.command, Command::Serve(_)) {
        flightrisk::telemetry::Output::Service
    } else {
        flightrisk::telemetry::Output::Tool
    });
    match cli.command {
        Command::Serve(args) => serve(&cli.data_dir, &cli.windfields_dir, &cli.model, &args),
        Command::Windfield(WindfieldCommand::Build {
            site,
            tiny,
            out,
            work,
            jobs,
        }) => {
            let spec = flightrisk::cfd::shipped_site(&site, tiny)
                .with_context(|| format!("unknown site '{site}'; known: campus, city"))?;
            let out = out.unwrap_or_else(|| PathBuf::from("windfields").join(&spec.name));
            let jobs =
                jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let command = format!(
                "flightrisk windfield build {site}{}",
                if tiny { " --tiny" } else { "" }
            );
            let m = flightrisk::cfd::build_site(&spec, &work, &out, jobs, &command)?;
            eprintln!(
                "wrote {} ({} directions)",
                out.join("site.json").display(),
                m.fields.len()
            );
            Ok(())
        }
        Command::Windfield(WindfieldCommand::Import(cmd)) => import_windfield(&cli.data_dir, cmd),
        Command::Windfield(WindfieldCommand::Plot {
            site,
            direction,
            height,
            out,
            font,
        }) => {
            flightrisk::plotting::use_font(font.as_deref())?;
            let site = flightrisk::site::format::load_site_dir(&site)?;
            flightrisk::cfd::plot::plot_wind(&out, &site, direction, height)?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
        Command::Sweep {
            request,
            out,
            threads,
        } => run_sweep_cli(
            &cli.data_dir,
            &cli.windfields_dir,
            &cli.model,
            &request,
            &out,
            threads,
        ),
        Command::Validate {
            split,
            models,
            runs,
            distribution_runs,
            seed,
            calibrate,
            calibrate_spread,
            summary,
            ideal_anemometer,
        } => {
            let opts = flightrisk::replay::report::ValidateOptions {
                data_dir: cli.data_dir.join("m100-energy"),
                split: read_split(&split)?,
                models,
                runs,
                distribution_runs,
                seed,
                ideal_anemometer,
            };
            if calibrate {
                let out = Path::new(flightrisk::vehicle::calibration::CALIBRATION_FILE);
                flightrisk::replay::report::write_calibration(&opts, out)
            } else if calibrate_spread {
                let out = Path::new(flightrisk::sim::PREDICTION_ERROR_FILE);
                flightrisk::replay::report::write_spread_calibration(&opts, out)
            } else if summary {
                flightrisk::replay::report::print_summary(&opts)
            } else {
                flightrisk::replay::report::write_report(
                    &opts,
                    Path::new("models"),
                    "flightrisk validate",
                )?;
                eprintln!("wrote models/VALIDATION.md and models/replay-routes.json");
                Ok(())
            }
        }
        Command::Openapi => {
            print!("{}", flightrisk::api::openapi::openapi_json());
            Ok(())
        }
        Command::Assess {
            request,
            runs,
            seed,
            threads,
            compact,
        } => run_assess(
            &cli.data_dir,
            &cli.windfields_dir,
            &cli.model,
            &request,
            runs,
            seed,
            threads,
            compact,
        ),
        Command::Model(ModelCommand::Split { out, seed }) => {
            let ids = data::flight_ids(&cli.data_dir.join("m100-energy"))?;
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
        Command::Model(ModelCommand::FitLiu { split, out }) => fit_liu(&cli.data_dir, &split, &out),
        #[cfg(feature = "train")]
        Command::Model(ModelCommand::Train {
            split,
            models_dir,
            arch,
            max_epochs,
            seed,
            font,
            true_airspeed,
        }) => train_models(
            &cli.data_dir,
            &split,
            &models_dir,
            &arch,
            max_epochs,
            seed,
            font.as_deref(),
            true_airspeed,
        ),
        #[cfg(feature = "train")]
        Command::Model(ModelCommand::Report {
            split,
            models_dir,
            font,
        }) => {
            let sets = flightrisk::train::pipeline::load_sets(
                &cli.data_dir.join("m100-energy"),
                &read_split(&split)?,
            )?;
            flightrisk::train::pipeline::report(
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

#[allow(clippy::too_many_arguments)]
fn run_assess(
    data_dir: &Path,
    windfields_dir: &Path,
    model: &Path,
    request: &Path,
    runs: Option<u64>,
    seed: Option<u64>,
    threads: Option<usize>,
    compact: bool,
) -> Result<()> {
    let text = if request == Path::new("-") {
        std::io::read_to_string(std::io::stdin())?
    } else {
        std::fs::read_to_string(request)
            .with_context(|| format!("reading {}", request.display()))?
    };
    let mut req: AssessmentRequest = serde_json::from_str(&text).context("parsing the request")?;
    for r in &mut req.routes {
        r.runs = runs.unwrap_or(r.runs);
        r.seed = seed.unwrap_or(r.seed);
    }
    let ctx = AssessContext {
        sites: Arc::new(SiteCatalog::load(data_dir, windfields_dir)?),
        model: flightrisk::energy::load_model(model)?,
        limits: Limits {
            max_runs_per_route: flightrisk::sim::RunCount::MAX,
            ..Limits::default()
        },
    };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        pool = pool.num_threads(t);
    }
    let pool = pool.build()?;
    let bar = std::io::stderr().is_terminal().then(|| {
        let total = req.routes.iter().map(|r| r.runs).sum::<u64>();
        indicatif::ProgressBar::new(total)
    });
    let progress = |done: usize, _total: usize| {
        if let Some(b) = &bar {
            b.set_position(done as u64);
        }
    };
    let result = pool.install(|| assess(&req, &ctx, &progress));
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let response = match result {
        Ok(r) => r,
        Err(e) => bail!("{e}"),
    };
    let out = if compact {
        serde_json::to_string(&response)?
    } else {
        serde_json::to_string_pretty(&response)?
    };
    println!("{out}");
    Ok(())
}

fn import_windfield(data_dir: &Path, cmd: ImportCommand) -> Result<()> {
    use flightrisk::site::format::write_site_dir;
    let (out, manifest) = match cmd {
        ImportCommand::Hawkins { out } => {
            let dir = data_dir.join("windfields/hawkins");
            let map = flightrisk::wind::hawkins::read_hawkins(&dir)?;
            let m = write_site_dir(
                &out,
                "hawkins",
                "external CFD map of the CVaR energy-risk paper's case study (CMU AirLab, \
                 BSD-4-Clause): one horizontal slice, 36 inlet directions, 10 m grid",
                None,
                &map.field,
                &[],
                10.0,
                0.1,
                serde_json::json!({
                    "produced_by": "external (CMU AirLab), converted by flightrisk",
                    "command": "flightrisk windfield import hawkins",
                    "source": dir.display().to_string(),
                }),
            )?;
            (out, m)
        }
        ImportCommand::Vtk {
            name,
            directions,
            array,
            reference_speed_mps,
            reference_height_m,
            roughness_length_m,
            geo_origin,
            out,
        } => {
            let mut pairs: Vec<(f64, PathBuf)> = directions
                .iter()
                .map(|d| {
                    let (deg, file) = d
                        .split_once('=')
                        .with_context(|| format!("--direction {d}: expected DEG=FILE"))?;
                    Ok((deg.trim().parse::<f64>()?, PathBuf::from(file)))
                })
                .collect::<Result<_>>()?;
            pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
            let grids = pairs
                .iter()
                .map(|(_, f)| flightrisk::wind::vtk::read_vtk(f, array.as_deref()))
                .collect::<Result<Vec<_>, _>>()?;
            let field = flightrisk::wind::DirectionalField::new(
                pairs.iter().map(|p| p.0).collect(),
                grids,
                reference_speed_mps,
            )?;
            let origin = geo_origin
                .map(|g| -> Result<flightrisk::math::GeoOrigin> {
                    let v: Vec<f64> = g
                        .split(',')
                        .map(|x| x.trim().parse::<f64>())
                        .collect::<Result<_, _>>()?;
                    let [lat_deg, lon_deg, height_m] = v[..] else {
                        bail!("--geo-origin: expected LAT,LON,HEIGHT");
                    };
                    Ok(flightrisk::math::GeoOrigin {
                        lat_deg,
                        lon_deg,
                        height_m,
                    })
                })
                .transpose()?;
            let m = write_site_dir(
                &out,
                &name,
                "imported from VTK",
                origin,
                &field,
                &[],
                reference_height_m,
                roughness_length_m,
                serde_json::json!({
                    "produced_by": "VTK files, converted by flightrisk",
                    "command": format!("flightrisk windfield import vtk --name {name} ..."),
                    "files": pairs.iter().map(|(d, f)| format!("{d}={}", f.display())).collect::<Vec<_>>(),
                }),
            )?;
            (out, m)
        }
    };
    eprintln!(
        "wrote {} ({} directions)",
        out.join("site.json").display(),
        manifest.fields.len()
    );
    Ok(())
}

fn run_sweep_cli(
    data_dir: &Path,
    windfields_dir: &Path,
    model: &Path,
    request: &Path,
    out: &Path,
    threads: Option<usize>,
) -> Result<()> {
    let text = std::fs::read_to_string(request)
        .with_context(|| format!("reading {}", request.display()))?;
    let req: flightrisk::sweep::SweepRequest =
        serde_json::from_str(&text).context("parsing the sweep request")?;
    let ctx = AssessContext {
        sites: Arc::new(SiteCatalog::load(data_dir, windfields_dir)?),
        model: flightrisk::energy::load_model(model)?,
        limits: Limits::default(),
    };
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        pool = pool.num_threads(t);
    }
    let pool = pool.build()?;
    let bar = std::io::stderr()
        .is_terminal()
        .then(|| indicatif::ProgressBar::new(req.goals as u64));
    let progress = |done: usize, total: usize| {
        if let Some(b) = &bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }
    };
    let result = pool.install(|| flightrisk::sweep::run_sweep(&req, &ctx, &progress))?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    std::fs::create_dir_all(out)?;
    write_json(&out.join("sweep.json"), &result)?;
    let site = ctx.sites.get(&req.site).context("the sweep's site")?;
    std::fs::write(
        out.join("sweep.png"),
        flightrisk::sweep::sweep_png(&result, &site)?,
    )?;
    if let Some(origin) = site.geo_origin {
        write_json(
            &out.join("sweep.geojson"),
            &flightrisk::sweep::sweep_geojson(&result, &origin),
        )?;
    }
    eprintln!(
        "{} goals: {:.0} % within CVaR {}, coverage {:.4} km^2; {:.1} s ({:.1} CPU s planning) -> {}",
        result.goals.len(),
        100.0 * result.covered_goal_fraction,
        result.risk_limit,
        result.coverage_km2,
        result.timing.wall_s,
        result.timing.planning_cpu_s,
        out.join("sweep.json").display()
    );
    Ok(())
}

fn serve(
    data_dir: &Path,
    windfields_dir: &Path,
    model: &Path,
    args: &flightrisk::config::ServeArgs,
) -> Result<()> {
    let config = flightrisk::config::ServerConfig::resolve(args)?;
    let manifest: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(model).with_context(|| format!("reading {}", model.display()))?,
    )
    .with_context(|| format!("parsing {}", model.display()))?;
    let ctx = AssessContext {
        sites: Arc::new(SiteCatalog::load(data_dir, windfields_dir)?),
        model: flightrisk::energy::load_model(model)?,
        limits: config.limits(),
    };
    tracing::info!(
        model = %ctx.model.info().name,
        runtime = %ctx.model.info().runtime,
        sites = ?ctx.sites.names(),
        "model and wind fields loaded"
    );
    tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()?
        .block_on(async move {
            let server = flightrisk::api::start(config, ctx, manifest).await?;
            server.run_until(flightrisk::api::shutdown_signal()).await?;
            Ok(())
        })
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(path, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

fn read_split(path: &Path) -> Result<split::Split> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    Ok(serde_json::from_str(&text)?)
}

#[cfg(feature = "train")]
#[allow(clippy::too_many_arguments)]
fn train_models(
    data_dir: &Path,
    split_path: &Path,
    models_dir: &Path,
    arch: &str,
    max_epochs: usize,
    seed: u64,
    font: Option<&Path>,
    true_airspeed: bool,
) -> Result<()> {
    use flightrisk::train::pipeline;
    use flightrisk::train::tcn::TcnConfig;
    let mut sets = pipeline::load_sets(&data_dir.join("m100-energy"), &read_split(split_path)?)?;
    if true_airspeed {
        sets = sets.with_true_airspeed(&flightrisk::vehicle::calibration::m100().anemometer);
    }
    for (arch_name, filters) in [("s-tcn", 16), ("b-tcn", 64)] {
        if arch != "all" && arch != arch_name {
            continue;
        }
        let name = &if true_airspeed {
            format!("{arch_name}-true-air")
        } else {
            arch_name.to_string()
        };
        let cfg = TcnConfig {
            filters,
            seed,
            max_epochs,
            ..TcnConfig::default()
        };
        eprintln!("training {name} ({filters} filters)");
        pipeline::train_and_ship_tcn(
            name,
            &cfg,
            &sets,
            models_dir,
            &split_path.display().to_string(),
            &mut |r| {
                eprintln!(
                    "{name} epoch {:3}  train loss {:.4}  validation MAPE {:.2} %  lr {:.1e}  {:.1} s",
                    r.epoch, r.train_loss, r.validation_mape_percent, r.learning_rate, r.seconds
                )
            },
        )?;
    }
    if true_airspeed {
        // The experiment's models are replayed by `validate`, not reported beside the shipped.
        return Ok(());
    }
    for (name, units) in [("s-lstm", 16), ("b-lstm", 64)] {
        if arch != "all" && arch != name {
            continue;
        }
        let cfg = flightrisk::train::lstm::LstmConfig {
            units,
            seed,
            // The LSTMs converge within 40 epochs; --max-epochs can only lower that.
            max_epochs: max_epochs.min(40),
            ..Default::default()
        };
        eprintln!("training {name} (3 layers of {units})");
        pipeline::train_and_evaluate_lstm(name, &cfg, &sets, models_dir, &mut |r| {
            eprintln!(
                "{name} epoch {:3}  train loss {:.4}  validation MAPE {:.2} %  {:.1} s",
                r.epoch, r.train_loss, r.validation_mape_percent, r.seconds
            )
        })?;
    }
    pipeline::report(models_dir, &sets, font, "flightrisk model train")?;
    eprintln!("wrote {}", models_dir.join("REPORT.md").display());
    Ok(())
}

fn fit_liu(data_dir: &Path, split_path: &Path, out: &Path) -> Result<()> {
    let mut manifest =
        train::fit_liu_manifest(&data_dir.join("m100-energy"), &read_split(split_path)?)?;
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
