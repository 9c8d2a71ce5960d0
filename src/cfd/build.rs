//! Running a site's directions and writing its site folder.

use super::case::{case_for, downwind};
use super::openfoam;
use super::{QUALITY, QualityFigures, QualityMiss, SiteSpec, relative_divergence};
use crate::site::format::{FormatError, SiteManifest, obstacle_mask, write_site_dir};
use crate::wind::{DirectionalField, DirectionalFieldError, GridError, VectorGrid};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Why [`build_site`] wrote no site.
#[derive(Debug, thiserror::Error)]
pub enum BuildFailure {
    /// The caller's cancel flag was set; the running OpenFOAM steps were killed.
    #[error("cancelled")]
    Cancelled,
    /// A direction's case failed: the first to fail (the others were stopped by it).
    #[error("{from_deg} deg: {source}")]
    Direction {
        from_deg: f64,
        #[source]
        source: openfoam::CaseError,
    },
    /// The fields missed [`QUALITY`]: the mesh asked for does not resolve the area well enough.
    #[error("{site}: the wind fields miss the quality gate{}: {miss}", kept_note(.cases_kept_in.as_deref()))]
    Quality {
        site: String,
        miss: QualityMiss,
        /// Where the cases are, when the build keeps them.
        cases_kept_in: Option<PathBuf>,
    },
    /// The sampled fields do not make a site's field (a grid or direction set that cannot be).
    #[error("sampled fields: {0}")]
    Grid(#[from] GridError),
    #[error("sampled fields: {0}")]
    Field(#[from] DirectionalFieldError),
    /// The site folder could not be written.
    #[error("writing the site folder: {0}")]
    Write(#[from] FormatError),
}

fn kept_note(dir: Option<&Path>) -> String {
    dir.map_or(String::new(), |d| {
        format!(" (cases kept in {})", d.display())
    })
}

/// Per direction, what the run and the sampled field look like.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct DirectionReport {
    pub direction_from_deg: f64,
    pub case: openfoam::CaseReport,
    /// Grid nodes the mesh did not contain although outside every building (closer to a wall
    /// than the snapped mesh reaches); set to zero like the walls.
    pub unresolved_nodes: usize,
    /// Mean |div U| dx / mean |U| over fluid nodes away from obstacles (0 for a perfectly
    /// solenoidal field; of order 1 would be noise).
    pub relative_divergence: f64,
}

/// How a caller steers a build while it runs.
pub struct BuildControl<'a> {
    /// Once set, the running OpenFOAM steps are killed and the build fails with
    /// [`openfoam::CaseError::Cancelled`] in its chain.
    pub cancel: &'a AtomicBool,
    /// Called from the case threads after each direction: `(done, total)`.
    pub on_direction: &'a (dyn Fn(usize, usize) + Sync),
    /// Keep each direction's case folder (to inspect it), or delete it once sampled (a
    /// server's disk: the full cases of a site take gigabytes).
    pub keep_cases: bool,
}

static NEVER_CANCELLED: AtomicBool = AtomicBool::new(false);

fn no_progress(_done: usize, _total: usize) {}

impl BuildControl<'static> {
    /// A build nobody cancels, that keeps its cases: the command line's.
    pub fn unattended() -> Self {
        Self {
            cancel: &NEVER_CANCELLED,
            on_direction: &no_progress,
            keep_cases: true,
        }
    }
}

/// Runs every direction (`jobs` at a time) in `work_dir` and writes the site folder `out_dir`.
/// A failed direction stops the others.
pub fn build_site(
    spec: &SiteSpec,
    work_dir: &Path,
    out_dir: &Path,
    jobs: usize,
    command: &str,
    control: &BuildControl,
) -> Result<SiteManifest, BuildFailure> {
    let mask = obstacle_mask(&spec.grid, &spec.buildings);
    let started = std::time::Instant::now();
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let total = spec.directions_from_deg.len();
    let results = Mutex::new(Vec::new());
    let failure = Mutex::new(None);
    // Set by a failed direction: the other threads' running cases stop too.
    let failed = AtomicBool::new(false);
    let stop = || failed.load(Ordering::Relaxed) || control.cancel.load(Ordering::Relaxed);
    std::thread::scope(|scope| {
        for _ in 0..jobs.max(1) {
            scope.spawn(|| {
                loop {
                    let idx = next.fetch_add(1, Ordering::Relaxed);
                    let Some(&from) = spec.directions_from_deg.get(idx) else {
                        return;
                    };
                    if stop() {
                        return;
                    }
                    match run_direction(spec, from, &mask, work_dir, &stop, control.keep_cases) {
                        Ok((r, data)) => {
                            eprintln!(
                                "{}: {from:5.1} deg done: {} cells, {} iterations{}, {:.0} s",
                                spec.name,
                                r.case.cells,
                                r.case.iterations,
                                if r.case.converged { " (converged)" } else { "" },
                                r.case.mesh_s + r.case.solve_s
                            );
                            results.lock().expect("results").push((idx, r, data));
                            (control.on_direction)(done.fetch_add(1, Ordering::Relaxed) + 1, total);
                        }
                        Err(e) => {
                            let mut first = failure.lock().expect("failure");
                            // The first failure is the cause; the others were stopped by it.
                            if first.is_none() {
                                *first = Some((from, e));
                            }
                            failed.store(true, Ordering::Relaxed);
                            return;
                        }
                    }
                }
            });
        }
    });
    if control.cancel.load(Ordering::Relaxed) {
        return Err(BuildFailure::Cancelled);
    }
    match failure.into_inner().expect("failure") {
        Some((_, openfoam::CaseError::Cancelled)) => return Err(BuildFailure::Cancelled),
        Some((from_deg, source)) => return Err(BuildFailure::Direction { from_deg, source }),
        None => {}
    }
    let mut runs = results.into_inner().expect("results");
    runs.sort_by_key(|(i, _, _)| *i);
    let g = spec.grid;
    let mut grids = Vec::with_capacity(runs.len());
    let mut reports = Vec::with_capacity(runs.len());
    for (_, report, data) in runs {
        grids.push(VectorGrid::new(
            g.origin_m.into(),
            g.spacing_m.into(),
            g.size,
            data,
        )?);
        reports.push(report);
    }
    let field = DirectionalField::new(
        spec.directions_from_deg.clone(),
        grids,
        spec.reference_speed_mps,
    )?;
    let fluid_nodes = mask.iter().filter(|&&m| m == 0).count();
    let quality = QualityFigures::of(&reports, fluid_nodes);
    let misses = quality.misses(&QUALITY);
    if spec.quality_gate && !misses.is_empty() {
        return Err(BuildFailure::Quality {
            site: spec.name.clone(),
            miss: QualityMiss { misses },
            cases_kept_in: control.keep_cases.then(|| work_dir.to_path_buf()),
        });
    }
    let provenance = serde_json::json!({
        "produced_by": "OpenFOAM v1912 (Debian openfoam): blockMesh, snappyHexMesh, simpleFoam (steady RANS, standard k-epsilon), atmBoundaryLayerInlet* conditions, sets/cloud sampling (cellPoint)",
        "command": command,
        "layout": spec.layout,
        "import": spec.import,
        "mesh": spec.mesh,
        "wall_time_s": started.elapsed().as_secs_f64().round(),
        "parallel_cases": jobs,
        "quality": quality,
        "quality_gate": if spec.quality_gate { Some(QUALITY) } else { None },
        "directions": reports,
    });
    Ok(write_site_dir(
        out_dir,
        &spec.name,
        &spec.description,
        Some(spec.geo_origin),
        &field,
        &spec.buildings,
        spec.reference_height_m,
        spec.roughness_length_m,
        provenance,
    )?)
}

/// One direction's case, run; its report and the field on the site grid (ENU, x fastest).
/// Stops soon after `stop()` turns true (the caller cancelled, or another direction failed).
fn run_direction(
    spec: &SiteSpec,
    from_deg: f64,
    mask: &[u8],
    work_dir: &Path,
    stop: &dyn Fn() -> bool,
    keep_cases: bool,
) -> Result<(DirectionReport, Vec<[f32; 3]>), openfoam::CaseError> {
    let case = case_for(spec, from_deg);
    let dir = work_dir.join(format!("{}-{:03}", spec.name, from_deg.round() as i64));
    if dir.exists() {
        std::fs::remove_dir_all(&dir)?;
    }
    case.write(&dir)?;
    let outcome = openfoam::run_case(&case, &dir, stop);
    if !keep_cases || matches!(outcome, Err(openfoam::CaseError::Cancelled)) {
        let _ = std::fs::remove_dir_all(&dir);
    }
    let (report, samples) = outcome?;
    let (c, s) = downwind(from_deg);
    let mut unresolved = 0;
    let data: Vec<[f32; 3]> = samples
        .iter()
        .zip(mask)
        .map(|(u, &inside)| match (u, inside) {
            (_, 1) => [0.0; 3],
            (Some(u), _) => {
                // Case frame back to ENU: rotate by +angle.
                [
                    (c * u[0] - s * u[1]) as f32,
                    (s * u[0] + c * u[1]) as f32,
                    u[2] as f32,
                ]
            }
            (None, _) => {
                unresolved += 1;
                [0.0; 3]
            }
        })
        .collect();
    let report = DirectionReport {
        direction_from_deg: from_deg,
        case: report,
        unresolved_nodes: unresolved,
        relative_divergence: relative_divergence(&data, mask, &spec.grid),
    };
    Ok((report, data))
}
