//! One OpenFOAM case: steady RANS (simpleFoam, standard k-epsilon) over extruded buildings, with
//! an atmospheric boundary-layer inlet, written from scratch for OpenFOAM v1912 (Debian's
//! `openfoam`), run, and sampled onto a list of points.
//!
//! Frame of the case: the wind always blows along +x (inlet patch at x-min); the caller rotates
//! the buildings so that this is the wanted inlet direction, and rotates the sampled velocities
//! back. Patches: `inlet`, `outlet` (x-max), `ground` (rough wall, z0), `buildings` (smooth
//! walls), `top` and `sides` (slip).

use crate::geometry::Prism;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

/// How often a running step asks whether to stop.
const CANCEL_POLL: Duration = Duration::from_millis(100);

/// Everything one case needs.
#[derive(Debug, Clone)]
pub struct CaseSpec {
    /// Domain box in the case frame: [xmin, ymin, zmin], [xmax, ymax, zmax], m.
    pub domain_min: [f64; 3],
    pub domain_max: [f64; 3],
    /// Background cell size, m.
    pub cell_m: f64,
    /// Refinement level (halvings) of cells touching buildings, and inside `refine_box`.
    pub surface_level: u32,
    pub box_level: u32,
    pub refine_box_min: [f64; 3],
    pub refine_box_max: [f64; 3],
    /// Buildings in the case frame, footprints counter-clockwise and convex (the STL writer
    /// fans each roof from its first vertex).
    pub buildings: Vec<Prism>,
    /// Inlet speed at `reference_height_m`, m/s.
    pub inlet_speed_mps: f64,
    pub reference_height_m: f64,
    /// Aerodynamic roughness of the ground, m.
    pub roughness_length_m: f64,
    pub iterations: usize,
    /// Where to sample U, case frame.
    pub sample_points: Vec<[f64; 3]>,
}

/// What a run produced.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct CaseReport {
    pub cells: usize,
    pub iterations: usize,
    /// Whether simpleFoam stopped on its residual targets (1e-4) before the iteration cap.
    pub converged: bool,
    /// Initial residuals of the last iteration.
    pub final_residuals: std::collections::BTreeMap<String, f64>,
    pub mesh_s: f64,
    pub solve_s: f64,
}

/// A failed step, with the tail of its log.
#[derive(Debug, thiserror::Error)]
pub enum CaseError {
    #[error("{step} failed (see {log}): {tail}")]
    Step {
        step: String,
        log: String,
        tail: String,
    },
    #[error("{0}")]
    Io(#[from] std::io::Error),
    #[error("sample output: {0}")]
    Sample(String),
    /// The caller asked to stop; the running step was killed.
    #[error("cancelled")]
    Cancelled,
}

const HEADER: &str = "/*--- written by flightrisk (src/cfd/openfoam.rs) ---*/\n";

fn foam_file(class: &str, object: &str, body: &str) -> String {
    format!(
        "{HEADER}FoamFile\n{{\n    version 2.0;\n    format ascii;\n    class {class};\n    object {object};\n}}\n{body}\n"
    )
}

fn v3(v: [f64; 3]) -> String {
    format!("({} {} {})", v[0], v[1], v[2])
}

/// ASCII STL of the prisms (caps fanned, sides as two triangles per edge), outward normals.
pub fn prisms_stl(prisms: &[Prism]) -> String {
    let mut s = String::from("solid buildings\n");
    let mut tri = |a: [f64; 3], b: [f64; 3], c: [f64; 3]| {
        let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
        let n = [
            u[1] * v[2] - u[2] * v[1],
            u[2] * v[0] - u[0] * v[2],
            u[0] * v[1] - u[1] * v[0],
        ];
        let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(1e-12);
        let _ = writeln!(
            s,
            "facet normal {} {} {}\nouter loop\nvertex {} {} {}\nvertex {} {} {}\nvertex {} {} {}\nendloop\nendfacet",
            n[0] / len,
            n[1] / len,
            n[2] / len,
            a[0],
            a[1],
            a[2],
            b[0],
            b[1],
            b[2],
            c[0],
            c[1],
            c[2]
        );
    };
    for p in prisms {
        let f = &p.footprint_m;
        let (z0, z1) = (-1.0, p.height_m); // sunk 1 m so the base cuts the ground cleanly
        for i in 1..f.len() - 1 {
            tri(
                [f[0][0], f[0][1], z1],
                [f[i][0], f[i][1], z1],
                [f[i + 1][0], f[i + 1][1], z1],
            );
            tri(
                [f[0][0], f[0][1], z0],
                [f[i + 1][0], f[i + 1][1], z0],
                [f[i][0], f[i][1], z0],
            );
        }
        for i in 0..f.len() {
            let (a, b) = (f[i], f[(i + 1) % f.len()]);
            tri([a[0], a[1], z0], [b[0], b[1], z0], [b[0], b[1], z1]);
            tri([a[0], a[1], z0], [b[0], b[1], z1], [a[0], a[1], z1]);
        }
    }
    s.push_str("endsolid buildings\n");
    s
}

impl CaseSpec {
    /// Writes the case into `dir` (created).
    pub fn write(&self, dir: &Path) -> Result<(), CaseError> {
        for sub in ["0", "constant/triSurface", "system"] {
            std::fs::create_dir_all(dir.join(sub))?;
        }
        let w = |rel: &str, text: String| std::fs::write(dir.join(rel), text);
        w(
            "constant/triSurface/buildings.stl",
            prisms_stl(&self.buildings),
        )?;
        w("system/blockMeshDict", self.block_mesh())?;
        w("system/snappyHexMeshDict", self.snappy())?;
        w(
            "system/meshQualityDict",
            foam_file(
                "dictionary",
                "meshQualityDict",
                "#includeEtc \"caseDicts/mesh/generation/meshQualityDict.cfg\"",
            ),
        )?;
        w("system/controlDict", self.control())?;
        w("system/fvSchemes", FV_SCHEMES.into())?;
        w("system/fvSolution", FV_SOLUTION.into())?;
        w(
            "constant/turbulenceProperties",
            foam_file(
                "dictionary",
                "turbulenceProperties",
                "simulationType RAS;\nRAS { RASModel kEpsilon; turbulence on; printCoeffs on; }",
            ),
        )?;
        w(
            "constant/transportProperties",
            foam_file(
                "dictionary",
                "transportProperties",
                "transportModel Newtonian;\nnu 1.5e-05;",
            ),
        )?;
        for (name, text) in self.fields() {
            w(&format!("0/{name}"), text)?;
        }
        Ok(())
    }

    fn block_mesh(&self) -> String {
        let (a, b) = (self.domain_min, self.domain_max);
        let n: Vec<usize> = (0..3)
            .map(|i| (((b[i] - a[i]) / self.cell_m).round() as usize).max(1))
            .collect();
        let body = format!(
            "scale 1;\nvertices\n(\n ({x0} {y0} {z0}) ({x1} {y0} {z0}) ({x1} {y1} {z0}) ({x0} {y1} {z0})\n ({x0} {y0} {z1}) ({x1} {y0} {z1}) ({x1} {y1} {z1}) ({x0} {y1} {z1})\n);\n\
             blocks ( hex (0 1 2 3 4 5 6 7) ({nx} {ny} {nz}) simpleGrading (1 1 1) );\nedges ();\n\
             boundary\n(\n inlet {{ type patch; faces ((0 4 7 3)); }}\n outlet {{ type patch; faces ((1 2 6 5)); }}\n\
             ground {{ type wall; faces ((0 3 2 1)); }}\n top {{ type patch; faces ((4 5 6 7)); }}\n\
             sides {{ type patch; faces ((0 1 5 4) (3 7 6 2)); }}\n);\nmergePatchPairs ();",
            x0 = a[0],
            y0 = a[1],
            z0 = a[2],
            x1 = b[0],
            y1 = b[1],
            z1 = b[2],
            nx = n[0],
            ny = n[1],
            nz = n[2]
        );
        foam_file("dictionary", "blockMeshDict", &body)
    }

    fn snappy(&self) -> String {
        let inside = [
            self.domain_min[0] + 0.5 * self.cell_m + 0.0123,
            self.domain_min[1] + 0.5 * self.cell_m + 0.0137,
            self.domain_max[2] - 0.5 * self.cell_m + 0.0111,
        ];
        let body = format!(
            "#includeEtc \"caseDicts/mesh/generation/snappyHexMeshDict.cfg\"\n\
             castellatedMesh on;\nsnap on;\naddLayers off;\n\
             geometry\n{{\n buildings.stl {{ type triSurfaceMesh; name buildings; }}\n\
             refinementBox {{ type box; min {bmin}; max {bmax}; }}\n}}\n\
             castellatedMeshControls\n{{\n features ();\n\
             refinementSurfaces {{ buildings {{ level ({l} {l}); patchInfo {{ type wall; }} }} }}\n\
             refinementRegions {{ refinementBox {{ mode inside; levels ((1E15 {bl})); }} }}\n\
             locationInMesh {loc};\n}}\n\
             snapControls {{ explicitFeatureSnap false; implicitFeatureSnap true; }}\n\
             addLayersControls {{ layers {{}} relativeSizes true; expansionRatio 1.2; finalLayerThickness 0.5; minThickness 1e-3; }}\n\
             meshQualityControls {{ #include \"meshQualityDict\" }}\nwriteFlags ();\nmergeTolerance 1e-6;",
            bmin = v3(self.refine_box_min),
            bmax = v3(self.refine_box_max),
            l = self.surface_level,
            bl = self.box_level,
            loc = v3(inside)
        );
        foam_file("dictionary", "snappyHexMeshDict", &body)
    }

    fn control(&self) -> String {
        let mut points = String::new();
        for p in &self.sample_points {
            let _ = writeln!(points, "  {}", v3(*p));
        }
        let body = format!(
            "application simpleFoam;\nstartFrom latestTime;\nstartTime 0;\nstopAt endTime;\n\
             endTime {n};\ndeltaT 1;\nwriteControl timeStep;\nwriteInterval {n};\npurgeWrite 1;\n\
             writeFormat binary;\nwritePrecision 8;\nwriteCompression off;\ntimeFormat general;\n\
             timePrecision 6;\nrunTimeModifiable false;\n\
             functions\n{{\n gridSample\n {{\n  type sets;\n  libs (sampling);\n  writeControl onEnd;\n\
               interpolationScheme cellPoint;\n  setFormat raw;\n  fields (U);\n\
               sets\n  (\n   grid\n   {{\n    type cloud;\n    axis xyz;\n    points\n    (\n{points}    );\n   }}\n  );\n }}\n}}",
            n = self.iterations
        );
        foam_file("dictionary", "controlDict", &body)
    }

    fn fields(&self) -> Vec<(&'static str, String)> {
        let abl = format!(
            "flowDir (1 0 0); zDir (0 0 1); Uref {u}; Zref {zr}; z0 uniform {z0}; zGround uniform 0;",
            u = self.inlet_speed_mps,
            zr = self.reference_height_m,
            z0 = self.roughness_length_m
        );
        // Inlet turbulence of the log-law profile: u* = kappa Uref / ln((Zref + z0) / z0),
        // k = u*^2 / sqrt(Cmu), epsilon = u*^3 / (kappa (z + z0)); used as initial values.
        let ustar = 0.41 * self.inlet_speed_mps
            / ((self.reference_height_m + self.roughness_length_m) / self.roughness_length_m).ln();
        let k0 = ustar * ustar / 0.09f64.sqrt();
        let e0 = ustar.powi(3) / (0.41 * self.reference_height_m);
        let slip = "top { type slip; }\n sides { type slip; }";
        let field = |object: &str, class: &str, dims: &str, internal: &str, bcs: String| {
            foam_file(
                class,
                object,
                &format!(
                    "dimensions {dims};\ninternalField uniform {internal};\nboundaryField\n{{\n{bcs}\n}}"
                ),
            )
        };
        let u0 = format!("({} 0 0)", self.inlet_speed_mps);
        vec![
            (
                "U",
                field(
                    "U",
                    "volVectorField",
                    "[0 1 -1 0 0 0 0]",
                    &u0,
                    format!(
                        " inlet {{ type atmBoundaryLayerInletVelocity; {abl} value uniform {u0}; }}\n\
                          outlet {{ type inletOutlet; inletValue uniform (0 0 0); value uniform {u0}; }}\n\
                          ground {{ type noSlip; }}\n buildings {{ type noSlip; }}\n {slip}"
                    ),
                ),
            ),
            (
                "p",
                field(
                    "p",
                    "volScalarField",
                    "[0 2 -2 0 0 0 0]",
                    "0",
                    " inlet { type zeroGradient; }\n outlet { type fixedValue; value uniform 0; }\n\
                      ground { type zeroGradient; }\n buildings { type zeroGradient; }\n top { type slip; }\n sides { type slip; }"
                        .into(),
                ),
            ),
            (
                "k",
                field(
                    "k",
                    "volScalarField",
                    "[0 2 -2 0 0 0 0]",
                    &format!("{k0}"),
                    format!(
                        " inlet {{ type atmBoundaryLayerInletK; {abl} value uniform {k0}; }}\n\
                          outlet {{ type inletOutlet; inletValue uniform {k0}; value uniform {k0}; }}\n\
                          ground {{ type kqRWallFunction; value uniform {k0}; }}\n\
                          buildings {{ type kqRWallFunction; value uniform {k0}; }}\n {slip}"
                    ),
                ),
            ),
            (
                "epsilon",
                field(
                    "epsilon",
                    "volScalarField",
                    "[0 2 -3 0 0 0 0]",
                    &format!("{e0}"),
                    format!(
                        " inlet {{ type atmBoundaryLayerInletEpsilon; {abl} value uniform {e0}; }}\n\
                          outlet {{ type inletOutlet; inletValue uniform {e0}; value uniform {e0}; }}\n\
                          ground {{ type epsilonWallFunction; value uniform {e0}; }}\n\
                          buildings {{ type epsilonWallFunction; value uniform {e0}; }}\n {slip}"
                    ),
                ),
            ),
            (
                "nut",
                field(
                    "nut",
                    "volScalarField",
                    "[0 2 -1 0 0 0 0]",
                    "0",
                    format!(
                        " inlet {{ type calculated; value uniform 0; }}\n outlet {{ type calculated; value uniform 0; }}\n\
                          ground {{ type nutkAtmRoughWallFunction; z0 uniform {z0}; value uniform 0; }}\n\
                          buildings {{ type nutkWallFunction; value uniform 0; }}\n {slip}",
                        z0 = self.roughness_length_m
                    ),
                ),
            ),
        ]
    }
}

const FV_SCHEMES: &str = "/*--- written by flightrisk ---*/\nFoamFile { version 2.0; format ascii; class dictionary; object fvSchemes; }\n\
ddtSchemes { default steadyState; }\n\
gradSchemes { default Gauss linear; limited cellLimited Gauss linear 1; grad(U) $limited; grad(k) $limited; grad(epsilon) $limited; }\n\
divSchemes { default none; div(phi,U) bounded Gauss linearUpwind limited; turbulence bounded Gauss limitedLinear 1;\n\
 div(phi,k) $turbulence; div(phi,epsilon) $turbulence; div((nuEff*dev2(T(grad(U))))) Gauss linear; }\n\
laplacianSchemes { default Gauss linear limited corrected 0.33; }\n\
interpolationSchemes { default linear; }\n\
snGradSchemes { default limited corrected 0.33; }\n\
wallDist { method meshWave; }\n";

const FV_SOLUTION: &str = "/*--- written by flightrisk ---*/\nFoamFile { version 2.0; format ascii; class dictionary; object fvSolution; }\n\
solvers\n{\n p { solver GAMG; smoother GaussSeidel; tolerance 1e-6; relTol 0.1; }\n\
 \"(U|k|epsilon)\" { solver smoothSolver; smoother symGaussSeidel; tolerance 1e-6; relTol 0.1; }\n}\n\
SIMPLE\n{\n residualControl { p 1e-4; U 1e-4; \"(k|epsilon)\" 1e-4; }\n nNonOrthogonalCorrectors 0;\n consistent yes;\n}\n\
relaxationFactors\n{\n fields { p 0.5; }\n equations { U 0.7; \"(k|epsilon).*\" 0.7; }\n}\n";

/// Whether OpenFOAM (Debian's package) is installed, so that builds can run here (looked up
/// once per process).
pub fn available() -> bool {
    static AVAILABLE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *AVAILABLE.get_or_init(|| foam_env().is_ok())
}

/// The shell prelude that puts OpenFOAM v1912 on PATH (Debian's package).
fn foam_env() -> Result<String, CaseError> {
    let out = Command::new("sh")
        .arg("-c")
        .arg("dpkg -L openfoam 2>/dev/null | grep 'etc/bashrc$' | head -1")
        .output()?;
    let bashrc = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if bashrc.is_empty() {
        return Err(CaseError::Step {
            step: "find OpenFOAM".into(),
            log: "-".into(),
            tail: "Debian's openfoam package is not installed (apt-get install openfoam)".into(),
        });
    }
    Ok(format!("set +u; . '{bashrc}' 2>/dev/null"))
}

/// Runs one OpenFOAM application in `dir`, its output in `dir/log.APP`. The shell `exec`s the
/// application, so the child is the solver itself, started by [`super::process::spawn_step`]:
/// its group is killed within [`CANCEL_POLL`] of `stop()` turning true, and it dies with the
/// server, so no orphan keeps a core busy.
fn run_step(
    dir: &Path,
    env: &str,
    app: &str,
    stop: &dyn Fn() -> bool,
) -> Result<String, CaseError> {
    let log_name = format!("log.{}", app.split_whitespace().next().unwrap_or(app));
    let log = dir.join(&log_name);
    let mut child = super::process::spawn_step(
        Command::new("bash")
            .arg("-c")
            .arg(format!("{env}; exec {app} > '{log_name}' 2>&1"))
            .current_dir(dir),
    )?;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if stop() {
            super::process::kill_step(&mut child);
            return Err(CaseError::Cancelled);
        }
        std::thread::sleep(CANCEL_POLL);
    };
    let text = std::fs::read_to_string(&log).unwrap_or_default();
    if !status.success() || text.contains("FOAM FATAL") {
        let tail: String = text
            .lines()
            .rev()
            .take(15)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect::<Vec<_>>()
            .join("\n");
        return Err(CaseError::Step {
            step: app.into(),
            log: log.display().to_string(),
            tail,
        });
    }
    Ok(text)
}

/// Velocity per sample point; `None` where the point is not in the fluid.
pub type Samples = Vec<Option<[f64; 3]>>;

/// Meshes and solves the case in `dir` (already written); returns the report and, per sample
/// point, the velocity (`None` where the point is not in the fluid: inside a building). Stops
/// with [`CaseError::Cancelled`] soon after `stop()` turns true.
pub fn run_case(
    spec: &CaseSpec,
    dir: &Path,
    stop: &dyn Fn() -> bool,
) -> Result<(CaseReport, Samples), CaseError> {
    let env = foam_env()?;
    let t0 = Instant::now();
    run_step(dir, &env, "blockMesh", stop)?;
    run_step(dir, &env, "snappyHexMesh -overwrite", stop)?;
    let check = run_step(dir, &env, "checkMesh -constant", stop)?;
    let mesh_s = t0.elapsed().as_secs_f64();
    let cells = check
        .lines()
        .find_map(|l| l.trim().strip_prefix("cells:"))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or(0);
    let t1 = Instant::now();
    let solve = run_step(dir, &env, "simpleFoam", stop)?;
    let solve_s = t1.elapsed().as_secs_f64();
    let (iterations, final_residuals) = parse_residuals(&solve);
    let converged = solve.contains("reached convergence");
    let samples = read_samples(&dir.join("postProcessing/gridSample"), &spec.sample_points)?;
    Ok((
        CaseReport {
            cells,
            iterations,
            converged,
            final_residuals,
            mesh_s,
            solve_s,
        },
        samples,
    ))
}

/// The number of iterations and the last initial residual of each solved field.
fn parse_residuals(log: &str) -> (usize, std::collections::BTreeMap<String, f64>) {
    let mut last = std::collections::BTreeMap::new();
    let mut iterations = 0;
    for line in log.lines() {
        if line.starts_with("Time = ") {
            iterations += 1;
        }
        if let Some(rest) = line.split("Solving for ").nth(1) {
            let field = rest.split(',').next().unwrap_or("").trim().to_string();
            if let Some(r) = rest
                .split("Initial residual = ")
                .nth(1)
                .and_then(|s| s.split(',').next())
                .and_then(|s| s.trim().parse::<f64>().ok())
            {
                last.insert(field, r);
            }
        }
    }
    (iterations, last)
}

/// Reads `<dir>/<time>/grid_U.xy` (raw: x y z Ux Uy Uz per found point, in request order).
fn read_samples(dir: &Path, points: &[[f64; 3]]) -> Result<Samples, CaseError> {
    let time_dir: PathBuf = std::fs::read_dir(dir)
        .map_err(|e| CaseError::Sample(format!("{}: {e}", dir.display())))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .max_by(|a, b| {
            let t = |p: &PathBuf| {
                p.file_name()
                    .and_then(|n| n.to_str())
                    .and_then(|n| n.parse::<f64>().ok())
                    .unwrap_or(-1.0)
            };
            t(a).total_cmp(&t(b))
        })
        .ok_or_else(|| CaseError::Sample(format!("no sample time in {}", dir.display())))?;
    let file = time_dir.join("grid_U.xy");
    let text = std::fs::read_to_string(&file)
        .map_err(|e| CaseError::Sample(format!("{}: {e}", file.display())))?;
    let mut out = vec![None; points.len()];
    let mut next = 0;
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
    {
        let v: Vec<f64> = line
            .split_whitespace()
            .filter_map(|s| s.parse().ok())
            .collect();
        if v.len() < 6 {
            return Err(CaseError::Sample(format!(
                "bad line in {}: {line}",
                file.display()
            )));
        }
        // Found points keep the request order; skip the ones the mesh does not contain.
        let close = |p: &[f64; 3]| (0..3).all(|i| (p[i] - v[i]).abs() < 1e-3);
        while next < points.len() && !close(&points[next]) {
            next += 1;
        }
        if next == points.len() {
            return Err(CaseError::Sample(format!(
                "sample point ({}, {}, {}) was not requested",
                v[0], v[1], v[2]
            )));
        }
        out[next] = Some([v[3], v[4], v[5]]);
        next += 1;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn residual_log_is_parsed() {
        let log = "Time = 1\nsmoothSolver:  Solving for Ux, Initial residual = 1, Final residual = 0.05, No Iterations 2\n\
                   Time = 2\nsmoothSolver:  Solving for Ux, Initial residual = 0.25, Final residual = 0.01, No Iterations 2\n\
                   GAMG:  Solving for p, Initial residual = 0.5, Final residual = 0.04, No Iterations 3\n";
        let (n, r) = parse_residuals(log);
        assert_eq!(n, 2);
        assert_eq!(r["Ux"], 0.25);
        assert_eq!(r["p"], 0.5);
    }

    #[test]
    fn stl_of_a_box_has_twelve_facets() {
        let stl = prisms_stl(&[Prism {
            footprint_m: vec![[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 5.0]],
            height_m: 8.0,
        }]);
        assert_eq!(stl.matches("facet normal").count(), 12);
        assert!(stl.contains("vertex 10 5 8"));
    }
}
