//! Uniform-grid index for radius queries, so expanding a vertex costs O(neighbours) instead
//! of a scan over every state. Rebuilt once per batch (states never move).

use std::collections::HashMap;

use crate::math::Vec3;

/// States bucketed into cubic cells one query radius wide.
#[derive(Debug, Clone, Default)]
pub(crate) struct NearIndex {
    origin: Vec3,
    cell_m: f64,
    cells: HashMap<[i64; 3], Vec<usize>>,
}

impl NearIndex {
    /// Index of `points` (state index, position) with cells `cell_m` wide. A non-finite or
    /// non-positive width puts everything in one cell (queries then scan all).
    pub(crate) fn build<'p>(
        points: impl Iterator<Item = (usize, &'p Vec3)>,
        origin: Vec3,
        cell_m: f64,
    ) -> Self {
        let mut index = Self {
            origin,
            cell_m,
            cells: HashMap::new(),
        };
        for (i, p) in points {
            index.cells.entry(index.cell_of(p)).or_default().push(i);
        }
        index
    }

    fn usable(&self) -> bool {
        self.cell_m.is_finite() && self.cell_m > 0.0
    }

    fn cell_of(&self, p: &Vec3) -> [i64; 3] {
        if !self.usable() {
            return [0; 3];
        }
        // `as` saturates for out-of-range values, which only merges far-away cells.
        let c = (p - self.origin) / self.cell_m;
        [c.x.floor() as i64, c.y.floor() as i64, c.z.floor() as i64]
    }

    /// Indices of all points within `cell_m` of `p` (and some farther ones), ascending within
    /// each cell; the caller applies the exact distance test.
    pub(crate) fn candidates(&self, p: &Vec3) -> Vec<usize> {
        if !self.usable() {
            return self.cells.get(&[0; 3]).cloned().unwrap_or_default();
        }
        let [cx, cy, cz] = self.cell_of(p);
        let mut out = Vec::new();
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    let key = [
                        cx.saturating_add(dx),
                        cy.saturating_add(dy),
                        cz.saturating_add(dz),
                    ];
                    if let Some(ids) = self.cells.get(&key) {
                        out.extend_from_slice(ids);
                    }
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_every_point_within_the_cell_width() {
        let pts: Vec<Vec3> = (0..400)
            .map(|i| Vec3::new(f64::from(i % 20), f64::from(i / 20), f64::from(i % 7)))
            .collect();
        let idx = NearIndex::build(pts.iter().enumerate(), Vec3::zeros(), 2.5);
        let q = Vec3::new(7.3, 11.9, 3.1);
        let got = idx.candidates(&q);
        for (i, p) in pts.iter().enumerate() {
            if (p - q).norm() <= 2.5 {
                assert!(got.contains(&i), "missed point {i}");
            }
        }
        let all = NearIndex::build(pts.iter().enumerate(), Vec3::zeros(), f64::INFINITY);
        assert_eq!(all.candidates(&q).len(), pts.len());
    }
}
