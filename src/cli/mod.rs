//! The `flightrisk` command line: clap types and one function per command, in the library so
//! that argument parsing and wiring are tested; `main.rs` only calls [`main`]. This is the
//! binary's layer: errors are `anyhow`, each ending in a message to a person.

mod model;
mod run;
mod vehicle;
mod windfield;

pub use model::{Arch, ModelCommand};
pub use vehicle::VehicleCommand;
pub use windfield::{ImportCommand, WindfieldCommand, parse_direction_file, parse_geo_origin};

use crate::assess::{AssessContext, Limits};
use crate::site::SiteCatalog;
use crate::vehicle::VehicleCatalog;
use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use std::path::{Path, PathBuf};
use std::sync::Arc;

#[derive(Parser)]
#[command(
    name = "flightrisk",
    version,
    about = "Flight energy risk (CVaR) of multirotor routes"
)]
pub struct Cli {
    #[command(flatten)]
    pub paths: Paths,
    #[command(subcommand)]
    pub command: Command,
}

/// Where the shared data, the site folders, the vehicle packages and the energy model are
/// (every command).
#[derive(Args, Debug, Clone)]
pub struct Paths {
    /// Folder with the shared data (m100-energy/, windfields/hawkins/).
    #[arg(
        long,
        global = true,
        env = "FLIGHTRISK_DATA_DIR",
        default_value = "../shared/data"
    )]
    pub data_dir: PathBuf,
    /// Folder of site folders (each with a site.json) to load besides the data directory's.
    #[arg(
        long,
        global = true,
        env = "FLIGHTRISK_WINDFIELDS_DIR",
        default_value = "windfields"
    )]
    pub windfields_dir: PathBuf,
    /// Folder of vehicle packages (each `NAME/vehicle.json`, as `vehicle fit` writes them) to
    /// serve besides the compiled-in Matrice 100 (whose own folder, `m100`, is skipped).
    #[arg(
        long,
        global = true,
        env = "FLIGHTRISK_VEHICLES_DIR",
        default_value = "vehicles"
    )]
    pub vehicles_dir: PathBuf,
    /// Energy model manifest to load: the Matrice 100's (a package vehicle flies its own).
    #[arg(
        long,
        global = true,
        env = "FLIGHTRISK_MODEL",
        default_value = "models/s-tcn.json"
    )]
    pub model: PathBuf,
}

impl Paths {
    /// The sites, the vehicles and the model, loaded once, with `limits`.
    pub fn context(&self, limits: Limits) -> Result<AssessContext> {
        let model = crate::energy::load_model(&self.model)?;
        Ok(AssessContext {
            sites: Arc::new(SiteCatalog::load(&self.data_dir, &self.windfields_dir)?),
            vehicles: Arc::new(VehicleCatalog::load(&self.vehicles_dir, model.clone())?),
            model,
            limits,
        })
    }

    /// The Matrice 100 flight data under the data directory.
    pub fn m100_dir(&self) -> PathBuf {
        self.data_dir.join("m100-energy")
    }

    /// Each expected data set that is not where these paths say, with what its absence
    /// costs: `serve` starts without them, and says so rather than answering 422 later.
    pub fn missing_data(&self) -> Vec<String> {
        let hawkins = crate::wind::hawkins::dir_in(&self.data_dir);
        let flights = self.m100_dir().join("flight-sheet.csv");
        let mut missing = Vec::new();
        if !crate::wind::hawkins::holds_map(&hawkins) {
            missing.push(format!(
                "no hawkins wind map at {} (--data-dir, FLIGHTRISK_DATA_DIR): site 'hawkins' \
                 and the examples that fly it are unavailable; docs/data.md says where to get it",
                hawkins.display()
            ));
        }
        if !flights.is_file() {
            missing.push(format!(
                "no Matrice 100 flights at {} (--data-dir, FLIGHTRISK_DATA_DIR): the service \
                 runs, but `validate` and `vehicle fit` on them do not; docs/data.md says where \
                 to get them",
                flights.display()
            ));
        }
        if !self.windfields_dir.is_dir() {
            missing.push(format!(
                "no site folders at {} (--windfields-dir, FLIGHTRISK_WINDFIELDS_DIR; the \
                 repository's windfields/ when started from its root): the shipped sites \
                 campus, city and helsinki-erottaja are unavailable",
                self.windfields_dir.display()
            ));
        }
        missing
    }
}

#[derive(Subcommand)]
pub enum Command {
    /// Assess the routes of a request (the body of POST /v1/assessments) and print the result JSON.
    Assess(run::AssessArgs),
    /// Coverage sweep: out-and-back missions to goals around a take-off point, their CVaR, and
    /// the coverable area; writes DIR/sweep.json, DIR/sweep.png and, on geo-referenced sites,
    /// DIR/sweep.geojson.
    Sweep(run::SweepArgs),
    /// Run the HTTP service on the loaded model and wind fields (JSON logs on stderr).
    Serve(Box<crate::config::ServeArgs>),
    /// Print the OpenAPI document (the committed openapi/flightrisk.json).
    Openapi,
    /// Wind-field tooling.
    #[command(subcommand)]
    Windfield(WindfieldCommand),
    /// Energy-model tooling.
    #[command(subcommand)]
    Model(ModelCommand),
    /// Vehicle manifests.
    #[command(subcommand)]
    Vehicle(VehicleCommand),
    /// Replay the real Matrice 100 flights through the engine, compare predicted with measured
    /// energy and flight time, and write models/VALIDATION.md and models/replay-routes.json.
    Validate(model::ValidateArgs),
}

/// Parses the arguments, sets up logging and runs the command.
pub fn main() -> Result<()> {
    let cli = Cli::parse();
    crate::telemetry::init(match cli.command {
        Command::Serve(_) => crate::telemetry::Output::Service,
        _ => crate::telemetry::Output::Tool,
    });
    run(cli)
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    let paths = &cli.paths;
    match cli.command {
        Command::Assess(args) => run::assess(paths, &args),
        Command::Sweep(args) => run::sweep(paths, &args),
        Command::Serve(args) => run::serve(paths, &args),
        Command::Openapi => {
            print!("{}", crate::api::openapi::openapi_json());
            Ok(())
        }
        Command::Windfield(cmd) => windfield::run(paths, cmd),
        Command::Model(cmd) => model::run(paths, cmd),
        Command::Vehicle(cmd) => vehicle::run(paths, cmd),
        Command::Validate(args) => model::validate(paths, &args),
    }
}

/// Writes pretty JSON with a final newline, creating the folder.
fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(path, serde_json::to_string_pretty(value)? + "\n")
        .with_context(|| format!("writing {}", path.display()))
}

/// A file's text, or standard input for `-`.
fn read_input(path: &Path) -> Result<String> {
    if path == Path::new("-") {
        Ok(std::io::read_to_string(std::io::stdin())?)
    } else {
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn the_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn global_paths_come_before_or_after_the_command() {
        let cli = Cli::try_parse_from([
            "flightrisk",
            "assess",
            "req.json",
            "--model",
            "models/liu.json",
        ])
        .unwrap();
        assert_eq!(cli.paths.model, Path::new("models/liu.json"));
        let Command::Assess(a) = cli.command else {
            panic!("not assess")
        };
        assert_eq!(a.request.as_deref(), Some(Path::new("req.json")));
    }

    /// Every expected data set that is missing is named with the path looked at; none is
    /// named where all are present (the data folder and the repository's windfields/).
    #[test]
    fn missing_data_sets_are_each_named() {
        let empty = std::env::temp_dir().join(format!("flightrisk-no-data-{}", std::process::id()));
        std::fs::create_dir_all(&empty).unwrap();
        let paths = |data: &Path, windfields: &Path| {
            let cli = Cli::try_parse_from(["flightrisk", "serve"]).unwrap();
            Paths {
                data_dir: data.to_path_buf(),
                windfields_dir: windfields.to_path_buf(),
                ..cli.paths
            }
        };
        let none = paths(&empty, &empty.join("windfields")).missing_data();
        assert_eq!(none.len(), 3, "{none:#?}");
        for (said, what) in none.iter().zip(["hawkins", "m100-energy", "windfields"]) {
            assert!(
                said.contains(what) && said.contains(&empty.display().to_string()),
                "{said}"
            );
        }
        std::fs::remove_dir_all(&empty).unwrap();
        if let Some(m100) = crate::vehicle_upload::tests::m100_dir() {
            let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
            let all = paths(m100.parent().unwrap(), &repo.join("windfields")).missing_data();
            assert!(all.is_empty(), "{all:#?}");
        }
    }
}
