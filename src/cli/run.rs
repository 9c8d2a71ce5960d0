//! The commands that run the engine: `assess`, `sweep` and `serve`.

use super::{Paths, read_input, write_json};
use crate::assess::{Limits, dto::AssessmentRequest};
use anyhow::{Context, Result, bail};
use clap::Args;
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct AssessArgs {
    /// Request file, or - for standard input.
    pub request: PathBuf,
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
    let mut req: AssessmentRequest =
        serde_json::from_str(&read_input(&args.request)?).context("parsing the request")?;
    for r in &mut req.routes {
        r.runs = args
            .runs
            .map(crate::assess::dto::RunsDto::Fixed)
            .unwrap_or(r.runs);
        r.seed = args.seed.unwrap_or(r.seed);
    }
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
    let req: crate::sweep::SweepRequest =
        serde_json::from_str(&read_input(&args.request)?).context("parsing the sweep request")?;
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
