//! flightrisk: how likely is a multirotor to run out of battery on a planned route?
//!
//! A guided tour of the modules, in dependency order:
//! * [`math`]: scalar aliases and THE frame convention (ENU world, FLU body), geodesy.
//! * [`geometry`]: buildings as prisms, exact point and segment tests (validation, planner,
//!   CFD meshes alike).
//! * [`vehicle`]: Matrice 100 parameters, dynamics with attitude lag, route-following controller.
//! * [`wind`]: steady site fields (CFD per inlet direction, uniform), inlet sampling, Dryden
//!   turbulence, the hawkins importer.
//! * [`site`]: a site's wind, extent, geo reference and buildings, and the catalogue of sites.
//! * [`energy`]: the energy-model trait, features from a simulated flight, the Liu 2017 model.
//! * [`sim`]: routes, scenarios, one simulated flight, the seeded parallel Monte Carlo.
//! * [`mission`]: mission files (QGroundControl `.plan`, `QGC WPL 110`, GeoJSON) into route
//!   points, refusing what a route cannot say.
//! * [`plan`]: BIT* path planning around buildings (depends on math and geometry only).
//! * [`risk`]: risk profile, VaR/CVaR, histograms, summaries (pure functions).
//! * [`train`]: the Matrice 100 flight data, the fixed split, model fitting.
//! * [`replay`]: the real flights flown again (recovered routes, wind estimates), the
//!   calibration of the `dji_waypoint` profile, `models/VALIDATION.md`.
//! * [`sweep`]: coverage sweeps: out-and-back missions to many goals, CVaR maps, coverage.
//! * [`assess`]: the request/response schema shared by the CLI and the HTTP API, and the
//!   assessment use case that ties the above together.
//! * [`cfd`]: OpenFOAM cases that build a site's wind fields (tooling, like `train`).
//! * [`site_build`]: a site from an operator's buildings file, built and installed into the
//!   running catalogue (the CLI's `windfield build --buildings` and `POST /v1/sites`).
//! * [`cli`]: the `flightrisk` commands; `main.rs` only calls [`cli::main`].
//! * [`store`]: the SQLite job store (the only SQL).
//! * [`jobs`]: the rayon offload for async callers, durable job workers.
//! * [`api`]: the axum HTTP service, problem+json errors, auth, metrics, OpenAPI.
//! * [`error`]: the one error type of the use cases, with typed sources.
//! * [`config`]: service settings from flags, environment and TOML.
//! * [`telemetry`]: the logging set-up of the service and of the tools.
//! * [`json_number`]: whole numbers as JSON may carry them (`50` or `50.0`).
//!
//! The domain core (math, geometry, vehicle, wind, site, energy, sim, risk, plan, mission) knows nothing of HTTP, tokio
//! or OpenAPI; `assess::dto`, `sweep::dto` and `site_build::dto` are the wire schema and carry the OpenAPI derives.
//! `ARCHITECTURE.md` at the top of the repository maps the layers and where a change goes.

pub mod api;
pub mod assess;
pub mod cfd;
pub mod cli;
pub mod config;
pub mod energy;
pub mod error;
mod folders;
pub mod geometry;
pub mod jobs;
pub mod json_budget;
pub mod json_number;
pub mod math;
pub mod mission;
pub mod plain_words;
pub mod plan;
pub mod plotting;
pub mod replay;
pub mod result_kind;
pub mod risk;
pub mod sim;
pub mod site;
pub mod site_build;
pub mod store;
pub mod strict_json;
pub mod sweep;
pub mod telemetry;
pub mod train;
pub mod vehicle;
pub mod vehicle_upload;
pub mod wind;
