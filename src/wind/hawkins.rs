//! Importer of the external "hawkins" CFD wind map (CMU AirLab's CVaR energy-risk release).
//!
//! Format (see the data set's README): two `.npy` float64 arrays of shape (682, 4, 36), axis 1 =
//! `[inlet_angle_deg, x_m, y_m, value]`, 36 inlet angles 0..350. The map's frame is x = North,
//! y = West, z up; angles are measured from x towards y (counter-clockwise seen from above) and
//! give the direction the air moves **towards**. `dataset_hawkins.npy` holds the local flow
//! direction, `dataset_hawkins_mag.npy` the local speed for a 10 m/s inlet. Probes lie on a 10 m
//! grid of 34 (x) by 23 (y) nodes; the 100 nodes inside buildings are absent.
//!
//! Conversion to ours: ENU east = -y, north = x; an inlet angle `theta` (towards, CCW from North)
//! becomes the compass "from" bearing `180 - theta`; a local flow (angle `phi`, speed `m`) becomes
//! the ENU vector `(-m sin phi, m cos phi, 0)`. Interpolation is then trilinear on the vector
//! components (the reference implementation interpolates direction and magnitude separately;
//! both agree at the probes). The map is one horizontal slice, so the field is constant in height.
//! Nodes inside buildings hold zero wind and are flagged in the obstacle mask.

use super::{DirectionalField, VectorGrid};
use crate::math::{Vec3, wrap_deg_360};
use std::path::{Path, PathBuf};

/// Inlet speed the hawkins magnitudes were computed for, m/s.
pub const REFERENCE_SPEED_MPS: f64 = 10.0;
const SPACING_M: f64 = 10.0;

/// Errors reading the hawkins files.
#[derive(Debug, thiserror::Error)]
pub enum HawkinsError {
    #[error("cannot read {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {reason}")]
    Format { path: String, reason: String },
    #[error("invalid field: {0}")]
    Field(String),
}

/// The imported map: fields per inlet direction plus the building mask.
#[derive(Debug, Clone)]
pub struct HawkinsMap {
    /// Wind per inlet "from" bearing, ENU.
    pub field: DirectionalField,
    /// `true` where a grid node is inside a building, indexed like the grid (x-fastest).
    pub obstacle_mask: Vec<bool>,
}

/// A raw array of shape (points, 4, directions), C order.
struct Raw {
    shape: [usize; 3],
    data: Vec<f64>,
}

impl Raw {
    fn at(&self, p: usize, q: usize, d: usize) -> f64 {
        self.data[(p * self.shape[1] + q) * self.shape[2] + d]
    }
}

fn read_npy(path: &Path) -> Result<Raw, HawkinsError> {
    let shown = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| HawkinsError::Io {
        path: shown.clone(),
        source,
    })?;
    let fmt = |reason: String| HawkinsError::Format {
        path: shown.clone(),
        reason,
    };
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| fmt(e.to_string()))?;
    let shape: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    if shape.len() != 3 || shape[1] != 4 {
        return Err(fmt(format!(
            "expected shape (points, 4, directions), found {shape:?}"
        )));
    }
    if npy.order() != npyz::Order::C {
        return Err(fmt("expected C order".into()));
    }
    let data: Vec<f64> = npy.into_vec().map_err(|e| fmt(e.to_string()))?;
    Ok(Raw {
        shape: [shape[0], shape[1], shape[2]],
        data,
    })
}

/// Where a data directory (the layout of `../shared/data`) keeps the hawkins map.
pub fn dir_in(data_dir: &Path) -> PathBuf {
    data_dir.join("windfields").join("hawkins")
}

/// Whether `dir` holds a hawkins map (its direction file; [`read_hawkins`] checks the rest).
pub fn holds_map(dir: &Path) -> bool {
    dir.join("dataset_hawkins.npy").is_file()
}

/// Reads `dataset_hawkins.npy` and `dataset_hawkins_mag.npy` from `dir`.
pub fn read_hawkins(dir: &Path) -> Result<HawkinsMap, HawkinsError> {
    let dirs = read_npy(&dir.join("dataset_hawkins.npy"))?;
    let mags = read_npy(&dir.join("dataset_hawkins_mag.npy"))?;
    if dirs.shape != mags.shape {
        return Err(HawkinsError::Field(format!(
            "shapes differ: {:?} vs {:?}",
            dirs.shape, mags.shape
        )));
    }
    convert(&dirs, &mags)
}

fn convert(dirs: &Raw, mags: &Raw) -> Result<HawkinsMap, HawkinsError> {
    let [n_points, _, n_dirs] = dirs.shape;
    let (xs, ys): (Vec<f64>, Vec<f64>) = (0..n_points)
        .map(|p| (dirs.at(p, 1, 0), dirs.at(p, 2, 0)))
        .unzip();
    let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let (x0, y0) = (min(&xs), min(&ys));
    let nx_north = ((max(&xs) - x0) / SPACING_M).round() as usize + 1;
    let ny_west = ((max(&ys) - y0) / SPACING_M).round() as usize + 1;
    // ENU grid: i along East (= -y), j along North (= x).
    let (ni, nj) = (ny_west, nx_north);
    let east0 = -max(&ys);
    let node_of = |p: usize| -> Result<usize, HawkinsError> {
        let i = ((-ys[p] - east0) / SPACING_M).round();
        let j = ((xs[p] - x0) / SPACING_M).round();
        let off = ((-ys[p] - east0) - i * SPACING_M)
            .abs()
            .max(((xs[p] - x0) - j * SPACING_M).abs());
        if off > 1e-3 {
            return Err(HawkinsError::Field(format!(
                "probe {p} is {off} m off the 10 m grid"
            )));
        }
        Ok(i as usize + ni * j as usize)
    };
    let nodes: Vec<usize> = (0..n_points).map(node_of).collect::<Result<_, _>>()?;
    let mut obstacle_mask = vec![true; ni * nj];
    for &n in &nodes {
        obstacle_mask[n] = false;
    }
    let mut per_dir: Vec<(f64, VectorGrid)> = Vec::with_capacity(n_dirs);
    for d in 0..n_dirs {
        let mut data = vec![[0.0f32; 3]; ni * nj];
        for (p, &n) in nodes.iter().enumerate() {
            let (phi, m) = (dirs.at(p, 3, d).to_radians(), mags.at(p, 3, d));
            data[n] = [(-m * phi.sin()) as f32, (m * phi.cos()) as f32, 0.0];
        }
        let grid = VectorGrid::new(
            Vec3::new(east0, x0, 0.0),
            Vec3::repeat(SPACING_M),
            [ni, nj, 1],
            data,
        )
        .map_err(|e| HawkinsError::Field(e.to_string()))?;
        per_dir.push((wrap_deg_360(180.0 - dirs.at(0, 0, d)), grid));
    }
    per_dir.sort_by(|a, b| a.0.total_cmp(&b.0));
    let (directions, grids): (Vec<f64>, Vec<VectorGrid>) = per_dir.into_iter().unzip();
    let field = DirectionalField::new(directions, grids, REFERENCE_SPEED_MPS)
        .map_err(|e| HawkinsError::Field(e.to_string()))?;
    Ok(HawkinsMap {
        field,
        obstacle_mask,
    })
}
