//! The quality gate a built site's wind fields must pass, and the figures it reads.

use super::DirectionReport;
use crate::site::format::{GridSpec, SiteManifest};
use std::path::Path;

/// What a built site's fields must reach, or the build fails.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct QualityGate {
    /// Largest initial residual of any field at the last iteration.
    pub max_residual: f64,
    /// Largest relative divergence of a sampled field ([`relative_divergence`]).
    pub max_relative_divergence: f64,
    /// Largest share of fluid grid nodes the mesh did not reach.
    pub max_unresolved_share: f64,
}

/// The gate of every full build: residuals down three orders from the start (the shipped
/// sites end near 1e-3 at most), divergence a few per cent of the speed, near-wall nodes
/// the mesh missed under 5 %.
pub const QUALITY: QualityGate = QualityGate {
    max_residual: 5e-3,
    max_relative_divergence: 0.05,
    max_unresolved_share: 0.05,
};

/// A site's quality figures over its directions (the worst of each).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct QualityFigures {
    pub max_residual: f64,
    pub max_relative_divergence: f64,
    pub max_unresolved_share: f64,
}

impl QualityFigures {
    /// The figures of a site folder this pipeline built, from its manifest `m`: as its build
    /// recorded them, or, for folders built before the gate existed (campus, city), computed
    /// the same way from the per-direction reports and the folder's obstacle mask. `None` for
    /// folders from elsewhere.
    pub fn of_site(dir: &Path, m: &SiteManifest) -> Option<Self> {
        if let Ok(recorded) = serde_json::from_value(m.provenance["quality"].clone()) {
            return Some(recorded);
        }
        let reports: Vec<DirectionReport> =
            serde_json::from_value(m.provenance["directions"].clone()).ok()?;
        let mask = crate::site::format::read_obstacle_mask(dir, m).ok()?;
        let fluid = mask.iter().filter(|&&v| v == 0).count();
        Some(Self::of(&reports, fluid))
    }

    pub(super) fn of(reports: &[DirectionReport], fluid_nodes: usize) -> Self {
        let worst = |f: &dyn Fn(&DirectionReport) -> f64| {
            reports.iter().map(f).fold(0.0, |a: f64, b| a.max(b))
        };
        Self {
            max_residual: worst(&|r| r.case.final_residuals.values().copied().fold(0.0, f64::max)),
            max_relative_divergence: worst(&|r| {
                if r.relative_divergence.is_nan() {
                    0.0
                } else {
                    r.relative_divergence
                }
            }),
            max_unresolved_share: worst(&|r| r.unresolved_nodes as f64 / fluid_nodes.max(1) as f64),
        }
    }

    /// What misses the gate, in words; empty when it passes.
    pub fn misses(&self, gate: &QualityGate) -> Vec<String> {
        let mut out = Vec::new();
        if self.max_residual > gate.max_residual {
            out.push(format!(
                "a residual ended at {:.1e} (at most {:.0e}): not converged; raise the iterations",
                self.max_residual, gate.max_residual
            ));
        }
        if self.max_relative_divergence > gate.max_relative_divergence {
            out.push(format!(
                "relative divergence {:.3} (at most {})",
                self.max_relative_divergence, gate.max_relative_divergence
            ));
        }
        if self.max_unresolved_share > gate.max_unresolved_share {
            out.push(format!(
                "{:.1} % of the fluid nodes unresolved (at most {:.0} %): refine the mesh",
                100.0 * self.max_unresolved_share,
                100.0 * gate.max_unresolved_share
            ));
        }
        out
    }
}

/// The wind fields of a build missed [`QUALITY`]: what missed, in words.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}", misses.join("; "))]
pub struct QualityMiss {
    pub misses: Vec<String>,
}

/// Mean |div U| dx / mean |U| over interior fluid nodes whose neighbours are all fluid.
pub fn relative_divergence(data: &[[f32; 3]], mask: &[u8], g: &GridSpec) -> f64 {
    let [nx, ny, nz] = g.size;
    if nx < 3 || ny < 3 || nz < 3 {
        return f64::NAN;
    }
    let at = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
    let (mut div_sum, mut speed_sum, mut n) = (0.0, 0.0, 0usize);
    for k in 1..nz - 1 {
        for j in 1..ny - 1 {
            for i in 1..nx - 1 {
                let nb = [
                    at(i - 1, j, k),
                    at(i + 1, j, k),
                    at(i, j - 1, k),
                    at(i, j + 1, k),
                    at(i, j, k - 1),
                    at(i, j, k + 1),
                    at(i, j, k),
                ];
                if nb.iter().any(|&q| mask[q] != 0) {
                    continue;
                }
                let d = (data[nb[1]][0] - data[nb[0]][0]) as f64 / (2.0 * g.spacing_m[0])
                    + (data[nb[3]][1] - data[nb[2]][1]) as f64 / (2.0 * g.spacing_m[1])
                    + (data[nb[5]][2] - data[nb[4]][2]) as f64 / (2.0 * g.spacing_m[2]);
                let u = data[nb[6]];
                div_sum += d.abs();
                speed_sum += ((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]) as f64).sqrt();
                n += 1;
            }
        }
    }
    if n == 0 || speed_sum == 0.0 {
        return f64::NAN;
    }
    let dx = g.spacing_m.iter().copied().fold(f64::INFINITY, f64::min);
    (div_sum / n as f64) * dx / (speed_sum / n as f64)
}
