//! The commands that run the engine: `assess`, `sweep` and `serve`.

use super::{Paths, read_input, write_json};
use crate::assess::Limits;
use crate::assess::dto::{AssessmentRequest, MissionDto, MissionFormatDto, RunsDto};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
#[command(group = clap::ArgGroup::new("route").required(true).multiple(true).args(["request", "mission"]))]
pub struct AssessArgs {
    /// Request file, or - for standard input; with --mission, optional (one route with the
    /// defaults).
    pub request: Option<PathBuf>,
    /// A mission file every route flies instead of its waypoints: a QGroundControl .plan,
    /// QGC WPL 110 (.waypoints, .txt) or GeoJSON (.geojson).
    #[arg(long)]
    pub mission: Option<PathBuf>,
    /// The mission file's format, where its extension does not say.
    #[arg(long, value_enum)]
    pub mission_format: Option<MissionFormatArg>,
    /// Override every route's run count.
    #[arg(long)]
    pub runs: Option<u64>,
    /// Override every route's seed.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Compact output instead of pretty JSON.
    #[arg(long)]
    pub compact: bool,
}

#[derive(Args, Debug)]
pub struct SweepArgs {
    /// Sweep request file, or - for standard input.
    pub request: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// A mission file's format on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
#[value(rename_all = "snake_case")]
pub enum MissionFormatArg {
    #[value(alias = "qgc-plan")]
    QgcPlan,
    #[value(alias = "qgc-wpl")]
    QgcWpl,
    Geojson,
}

impl From<MissionFormatArg> for MissionFormatDto {
    fn from(f: MissionFormatArg) -> Self {
        match f {
            MissionFormatArg::QgcPlan => Self::QgcPlan,
            MissionFormatArg::QgcWpl => Self::QgcWpl,
            MissionFormatArg::Geojson => Self::Geojson,
        }
    }
}

/// The request `assess` runs: the request file's (or one route of defaults), every route
/// flying the mission file when there is one.
fn assess_request(args: &AssessArgs) -> Result<AssessmentRequest> {
    let mission = args
        .mission
        .as_ref()
        .map(|path| mission_of(path, args.mission_format))
        .transpose()?;
    let mut req: AssessmentRequest = match (&args.request, &mission) {
        (Some(path), _) => crate::strict_json::parse(read_input(path)?.as_bytes())
            .with_context(|| format!("reading the request {}", path.display()))?,
        (None, Some(m)) => serde_json::from_value(serde_json::json!({"routes": [{"mission": m}]}))
            .context("a request of defaults")?,
        (None, None) => bail!("give a request file, a mission file, or both"),
    };
    ignore_callback(req.callback_url.take());
    for r in &mut req.routes {
        if let Some(m) = &mission {
            r.waypoints.clear();
            r.mission = Some(m.clone());
        }
        r.runs = args.runs.map(RunsDto::Fixed).unwrap_or(r.runs);
        r.seed = args.seed.unwrap_or(r.seed);
    }
    Ok(req)
}

/// A job body's `callback_url` read here: the command line answers at once, so nothing calls
/// back; said, not refused (a job's body runs here as it is).
fn ignore_callback(url: Option<String>) {
    if let Some(url) = url {
        eprintln!("callback_url {url} ignored: the command line prints the answer itself");
    }
}

/// A mission file as a request's mission, its format from `format` or its extension.
fn mission_of(path: &Path, format: Option<MissionFormatArg>) -> Result<MissionDto> {
    let format = match format {
        Some(f) => f.into(),
        None => crate::mission::MissionFormat::from_extension(path)
            .map(MissionFormatDto::from)
            .with_context(|| {
                format!(
                    "{}: the extension does not say the mission's format; give --mission-format",
                    path.display()
                )
            })?,
    };
    Ok(MissionDto {
        format,
        content: serde_json::Value::String(read_input(path)?),
        release_kg: None,
    })
}

/// A rayon pool of `threads` (all cores when `None`).
fn pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let mut pool = rayon::ThreadPoolBuilder::new();
    if let Some(t) = threads {
        pool = pool.num_threads(t);
    }
    Ok(pool.build()?)
}

/// A progress bar on stderr when it is a terminal (never in pipes or logs).
fn progress_bar(total: u64) -> Option<indicatif::ProgressBar> {
    std::io::stderr()
        .is_terminal()
        .then(|| indicatif::ProgressBar::new(total))
}

/// `flightrisk assess`: no per-route run limit (the caller's own machine), the service's
/// other limits.
pub fn assess(paths: &Paths, args: &AssessArgs) -> Result<()> {
    let req = assess_request(args)?;
    let ctx = paths.context(Limits {
        max_runs_per_route: crate::sim::RunCount::MAX,
        ..Limits::default()
    })?;
    let bar = progress_bar(req.routes.iter().map(|r| r.runs.max()).sum());
    let progress = |done: usize, _total: usize| {
        if let Some(b) = &bar {
            b.set_position(done as u64);
        }
    };
    let result = pool(args.threads)?.install(|| crate::assess::assess(&req, &ctx, &progress));
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let response = match result {
        Ok(r) => r,
        Err(e) => bail!("{e}"),
    };
    let out = if args.compact {
        serde_json::to_string(&response)?
    } else {
        serde_json::to_string_pretty(&response)?
    };
    println!("{out}");
    Ok(())
}

/// `flightrisk sweep`: the result JSON, the PNG map and, on geo-referenced sites, GeoJSON.
pub fn sweep(paths: &Paths, args: &SweepArgs) -> Result<()> {
    let mut req: crate::sweep::SweepRequest =
        crate::strict_json::parse(read_input(&args.request)?.as_bytes())
            .with_context(|| format!("reading the sweep request {}", args.request.display()))?;
    ignore_callback(req.callback_url.take());
    let ctx = paths.context(Limits::default())?;
    let bar = progress_bar(req.goals as u64);
    let progress = |done: usize, total: usize| {
        if let Some(b) = &bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }
    };
    let result = pool(args.threads)?.install(|| crate::sweep::run_sweep(&req, &ctx, &progress))?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let out = &args.out;
    std::fs::create_dir_all(out)?;
    write_json(&out.join("sweep.json"), &result)?;
    let site = ctx.sites.get(&req.site).context("the sweep's site")?;
    std::fs::write(
        out.join("sweep.png"),
        crate::sweep::sweep_png(&result, &site)?,
    )?;
    if let Some(origin) = site.geo_origin {
        write_json(
            &out.join("sweep.geojson"),
            &crate::sweep::sweep_geojson(&result, &origin),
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

/// `flightrisk serve`: loads everything, then runs the service until a shutdown signal.
pub fn serve(paths: &Paths, args: &crate::config::ServeArgs) -> Result<()> {
    let config = crate::config::ServerConfig::resolve(args)?;
    let model = &paths.model;
    let text =
        std::fs::read_to_string(model).with_context(|| format!("reading {}", model.display()))?;
    let manifest: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", model.display()))?;
    for missing in paths.missing_data() {
        tracing::warn!("{missing}");
    }
    let ctx = paths.context(config.limits())?;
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
            let server = crate::api::start(config, ctx, manifest).await?;
            server.run_until(crate::api::shutdown_signal()).await?;
            Ok(())
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        assess: AssessArgs,
    }

    fn args(argv: &[&str]) -> AssessArgs {
        Cli::try_parse_from(std::iter::once("assess").chain(argv.iter().copied()))
            .unwrap()
            .assess
    }

    fn repo(path: &str) -> String {
        format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))
    }

    /// `--mission` alone is one route of defaults flying it; with a request, every route flies
    /// it instead of its waypoints; the format comes from the extension or the flag.
    #[test]
    fn a_mission_file_becomes_the_routes_mission() {
        let wpl = repo("tests/data/missions/ardupilot-nav-delay.txt");
        let alone = assess_request(&args(&["--mission", &wpl, "--runs", "7"])).unwrap();
        assert_eq!(alone.routes.len(), 1);
        let m = alone.routes[0].mission.as_ref().unwrap();
        assert_eq!(m.format, MissionFormatDto::QgcWpl);
        assert_eq!(alone.routes[0].runs, RunsDto::Fixed(7));
        let with = assess_request(&args(&[
            &repo("examples/uniform-wind.json"),
            "--mission",
            &wpl,
        ]))
        .unwrap();
        assert!(
            with.routes
                .iter()
                .all(|r| r.waypoints.is_empty() && r.mission.is_some())
        );
        assert_eq!(
            with.routes[0].payload_kg, 0.25,
            "the request's other fields stay"
        );
        let plan = repo("tests/data/missions/qgc-simple-square.plan");
        let forced =
            assess_request(&args(&["--mission", &plan, "--mission-format", "qgc_wpl"])).unwrap();
        assert_eq!(
            forced.routes[0].mission.as_ref().unwrap().format,
            MissionFormatDto::QgcWpl
        );
        let unknown = repo("README.md");
        let e = assess_request(&args(&["--mission", &unknown])).unwrap_err();
        assert!(e.to_string().contains("--mission-format"), "{e}");
        assert!(
            Cli::try_parse_from(["assess"]).is_err(),
            "a request or a mission is needed"
        );
    }
}
