//! The site folder format (`windfields/<site>/`), documented in `windfields/README.md`:
//!
//! * `site.json`: [`SiteManifest`] (frame, WGS84 origin, grid, inlet directions, reference speed
//!   and height, roughness, files, provenance).
//! * per inlet direction, an `.npy` float32 array of shape `(nz, ny, nx, 3)` (C order, so x
//!   varies fastest): u (East), v (North), w (Up) in m/s at the reference inlet speed;
//! * `buildings.geojson`: RFC 7946 FeatureCollection of Polygons in WGS84 (lon, lat) with a
//!   `height_m` property; converted to the site's ENU frame on load;
//! * `obstacle_mask.npy`: uint8 `(nz, ny, nx)`, 1 at grid nodes inside buildings (their wind is
//!   zero).
//!
//! Loading validates shapes, finiteness and direction order and fails with the file named.

use super::Site;
use crate::geometry::Prism;
use crate::math::{GeoOrigin, Vec3};
use crate::wind::{DirectionalField, VectorGrid};
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Grid geometry: node `(i, j, k)` at `origin_m + (i, j, k) * spacing_m`, ENU.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GridSpec {
    pub origin_m: [f64; 3],
    pub spacing_m: [f64; 3],
    /// Nodes along x (East), y (North), z (Up).
    pub size: [usize; 3],
}

impl GridSpec {
    /// Position of node `(i, j, k)`, ENU m.
    pub fn node_m(&self, i: usize, j: usize, k: usize) -> [f64; 3] {
        [
            self.origin_m[0] + i as f64 * self.spacing_m[0],
            self.origin_m[1] + j as f64 * self.spacing_m[1],
            self.origin_m[2] + k as f64 * self.spacing_m[2],
        ]
    }

    pub fn len(&self) -> usize {
        self.size.iter().product()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// One inlet direction's field file.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FieldFile {
    /// Compass bearing the inlet wind comes from, degrees.
    pub direction_from_deg: f64,
    /// `.npy` file, relative to the site folder.
    pub file: String,
}

/// `site.json`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SiteManifest {
    pub name: String,
    pub description: String,
    /// Always `ENU`: x East, y North, z Up, metres, origin at the ground datum below
    /// `geo_origin`.
    pub frame: String,
    /// WGS84 position of the ENU origin; sites without one take local waypoints only and
    /// cannot have buildings (their GeoJSON is WGS84).
    pub geo_origin: Option<GeoOrigin>,
    pub grid: GridSpec,
    /// Inlet speed the fields are computed for, m/s (fields scale linearly with it).
    pub reference_speed_mps: f64,
    /// Height of the reference speed, m.
    pub reference_height_m: f64,
    /// Ground roughness length, m: the log-law profile continues the wind above the grid.
    pub roughness_length_m: f64,
    /// Ascending by direction.
    pub fields: Vec<FieldFile>,
    pub buildings_file: String,
    pub obstacle_mask_file: String,
    /// What produced the fields, with which command, mesh size, run time and convergence.
    pub provenance: serde_json::Value,
}

/// A site folder that cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum FormatError {
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
}

fn ferr(path: &Path, reason: impl ToString) -> FormatError {
    FormatError::File {
        path: path.display().to_string(),
        reason: reason.to_string(),
    }
}

/// Reads a float32 or uint8 `.npy` file with the expected shape.
fn read_npy<T: npyz::Deserialize>(path: &Path, shape: &[usize]) -> Result<Vec<T>, FormatError> {
    let bytes = std::fs::read(path).map_err(|e| ferr(path, e))?;
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| ferr(path, e))?;
    let found: Vec<usize> = npy.shape().iter().map(|&s| s as usize).collect();
    if found != shape {
        return Err(ferr(path, format!("shape {found:?}, expected {shape:?}")));
    }
    if npy.order() != npyz::Order::C {
        return Err(ferr(path, "expected C order"));
    }
    npy.into_vec().map_err(|e| ferr(path, e))
}

/// Writes a C-order `.npy` file.
pub fn write_npy<T: npyz::Serialize + npyz::AutoSerialize + Copy>(
    path: &Path,
    shape: &[usize],
    data: &[T],
) -> std::io::Result<()> {
    use npyz::WriterBuilder;
    let file = std::io::BufWriter::new(std::fs::File::create(path)?);
    let shape: Vec<u64> = shape.iter().map(|&s| s as u64).collect();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(&shape)
        .writer(file)
        .begin_nd()?;
    w.extend(data.iter().copied())?;
    w.finish()
}

/// Buildings as an RFC 7946 FeatureCollection (WGS84 lon/lat, `height_m` property).
pub fn buildings_geojson(buildings: &[Prism], origin: &GeoOrigin) -> serde_json::Value {
    let features: Vec<serde_json::Value> = buildings
        .iter()
        .map(|b| {
            let mut ring: Vec<[f64; 2]> = b
                .footprint_m
                .iter()
                .map(|&[e, n]| {
                    let (lat, lon, _) = origin.to_geodetic(&Vec3::new(e, n, 0.0));
                    [lon, lat]
                })
                .collect();
            ring.push(ring[0]);
            serde_json::json!({
                "type": "Feature",
                "properties": {"height_m": b.height_m},
                "geometry": {"type": "Polygon", "coordinates": [ring]}
            })
        })
        .collect();
    serde_json::json!({"type": "FeatureCollection", "features": features})
}

/// Buildings from a FeatureCollection written by [`buildings_geojson`] (or any Polygon features
/// with a `height_m` property), in the ENU frame of `origin`.
pub fn buildings_from_geojson(
    v: &serde_json::Value,
    origin: &GeoOrigin,
) -> Result<Vec<Prism>, String> {
    let features = v["features"].as_array().ok_or("not a FeatureCollection")?;
    features
        .iter()
        .enumerate()
        .map(|(i, f)| {
            let height_m = f["properties"]["height_m"]
                .as_f64()
                .filter(|h| h.is_finite() && *h > 0.0)
                .ok_or(format!("feature {i}: height_m must be a positive number"))?;
            if f["geometry"]["type"] != "Polygon" {
                return Err(format!(
                    "feature {i}: only Polygon geometries are supported"
                ));
            }
            let ring = f["geometry"]["coordinates"][0]
                .as_array()
                .ok_or(format!("feature {i}: no outer ring"))?;
            let mut footprint_m: Vec<[f64; 2]> = ring
                .iter()
                .map(|p| {
                    let (lon, lat) = (p[0].as_f64(), p[1].as_f64());
                    match (lon, lat) {
                        (Some(lon), Some(lat)) if lon.is_finite() && lat.is_finite() => {
                            let e = origin.to_enu(lat, lon, origin.height_m);
                            Ok([e.x, e.y])
                        }
                        _ => Err(format!("feature {i}: bad coordinate {p}")),
                    }
                })
                .collect::<Result<_, _>>()?;
            if footprint_m.len() > 1 && footprint_m.first() == footprint_m.last() {
                footprint_m.pop();
            }
            if footprint_m.len() < 3 {
                return Err(format!("feature {i}: a footprint needs 3 corners"));
            }
            Ok(Prism {
                footprint_m,
                height_m,
            })
        })
        .collect()
}

/// 1 at grid nodes inside a building, x fastest (the `obstacle_mask.npy` layout).
pub fn obstacle_mask(grid: &GridSpec, buildings: &[Prism]) -> Vec<u8> {
    let [nx, ny, _] = grid.size;
    (0..grid.len())
        .map(|n| {
            let p = Vec3::from(grid.node_m(n % nx, (n / nx) % ny, n / (nx * ny)));
            u8::from(buildings.iter().any(|b| b.contains(&p)))
        })
        .collect()
}

/// File of one direction's field: `wind_from_030.npy` (`wind_from_030.5.npy` off the degree).
pub fn field_file_name(from_deg: f64) -> String {
    if from_deg.fract() == 0.0 {
        format!("wind_from_{:03}.npy", from_deg as i64)
    } else {
        format!("wind_from_{from_deg:05.1}.npy")
    }
}

/// Writes a site folder: one `.npy` per direction, the obstacle mask of `buildings`, the
/// buildings, and `site.json` (importers and the CFD pipeline).
#[allow(clippy::too_many_arguments)]
pub fn write_site_dir(
    dir: &Path,
    name: &str,
    description: &str,
    geo_origin: Option<GeoOrigin>,
    field: &DirectionalField,
    buildings: &[Prism],
    reference_height_m: f64,
    roughness_length_m: f64,
    provenance: serde_json::Value,
) -> Result<SiteManifest, FormatError> {
    std::fs::create_dir_all(dir).map_err(|e| ferr(dir, e))?;
    let g0 = &field.grids()[0];
    let (lo, step) = (g0.min_corner_m(), g0.spacing_m());
    let grid = GridSpec {
        origin_m: [lo.x, lo.y, lo.z],
        spacing_m: [step.x, step.y, step.z],
        size: g0.dims(),
    };
    let [nx, ny, nz] = grid.size;
    let mut fields = Vec::new();
    for (g, &d) in field.grids().iter().zip(field.directions_from_deg()) {
        let file = field_file_name(d);
        let mut flat = Vec::with_capacity(3 * grid.len());
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    let v = g.node(i, j, k);
                    flat.extend([v.x as f32, v.y as f32, v.z as f32]);
                }
            }
        }
        let path = dir.join(&file);
        write_npy(&path, &[nz, ny, nx, 3], &flat).map_err(|e| ferr(&path, e))?;
        fields.push(FieldFile {
            direction_from_deg: d,
            file,
        });
    }
    let mask = obstacle_mask(&grid, buildings);
    let mask_path = dir.join("obstacle_mask.npy");
    write_npy(&mask_path, &[nz, ny, nx], &mask).map_err(|e| ferr(&mask_path, e))?;
    let geojson = match &geo_origin {
        Some(o) => buildings_geojson(buildings, o),
        None if buildings.is_empty() => buildings_geojson(&[], &GeoOrigin::default()),
        None => return Err(ferr(dir, "buildings need a geo origin")),
    };
    let b_path = dir.join("buildings.geojson");
    let text = serde_json::to_string_pretty(&geojson).map_err(|e| ferr(&b_path, e))? + "\n";
    std::fs::write(&b_path, text).map_err(|e| ferr(&b_path, e))?;
    let m = SiteManifest {
        name: name.into(),
        description: description.into(),
        frame: "ENU".into(),
        geo_origin,
        grid,
        reference_speed_mps: field.reference_speed_mps(),
        reference_height_m,
        roughness_length_m,
        fields,
        buildings_file: "buildings.geojson".into(),
        obstacle_mask_file: "obstacle_mask.npy".into(),
        provenance,
    };
    let m_path = dir.join("site.json");
    let text = serde_json::to_string_pretty(&m).map_err(|e| ferr(&m_path, e))? + "\n";
    std::fs::write(&m_path, text).map_err(|e| ferr(&m_path, e))?;
    Ok(m)
}

/// The obstacle mask of a site folder (1 inside a building), x fastest.
pub fn read_obstacle_mask(dir: &Path, m: &SiteManifest) -> Result<Vec<u8>, FormatError> {
    let [nx, ny, nz] = m.grid.size;
    read_npy(&dir.join(&m.obstacle_mask_file), &[nz, ny, nx])
}

/// Loads `dir/site.json` and everything it names.
pub fn load_site_dir(dir: &Path) -> Result<Site, FormatError> {
    let manifest_path = dir.join("site.json");
    let text = std::fs::read_to_string(&manifest_path).map_err(|e| ferr(&manifest_path, e))?;
    let m: SiteManifest = serde_json::from_str(&text).map_err(|e| ferr(&manifest_path, e))?;
    if m.frame != "ENU" {
        return Err(ferr(
            &manifest_path,
            format!("frame '{}', expected ENU", m.frame),
        ));
    }
    let g = m.grid;
    let [nx, ny, nz] = g.size;
    let grids = m
        .fields
        .iter()
        .map(|f| {
            let path: PathBuf = dir.join(&f.file);
            let raw: Vec<f32> = read_npy(&path, &[nz, ny, nx, 3])?;
            let data = raw.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            VectorGrid::new(g.origin_m.into(), g.spacing_m.into(), g.size, data)
                .map(|grid| grid.with_log_law_above(m.roughness_length_m))
                .map_err(|e| ferr(&path, e))
        })
        .collect::<Result<Vec<_>, _>>()?;
    let field = DirectionalField::new(
        m.fields.iter().map(|f| f.direction_from_deg).collect(),
        grids,
        m.reference_speed_mps,
    )
    .map_err(|e| ferr(&manifest_path, e))?;
    let mask_path = dir.join(&m.obstacle_mask_file);
    let _mask: Vec<u8> = read_npy(&mask_path, &[nz, ny, nx])?;
    let b_path = dir.join(&m.buildings_file);
    let b_text = std::fs::read_to_string(&b_path).map_err(|e| ferr(&b_path, e))?;
    let b_json: serde_json::Value = serde_json::from_str(&b_text).map_err(|e| ferr(&b_path, e))?;
    let buildings = match &m.geo_origin {
        Some(origin) => buildings_from_geojson(&b_json, origin).map_err(|e| ferr(&b_path, e))?,
        None if b_json["features"].as_array().is_some_and(|f| f.is_empty()) => Vec::new(),
        None => return Err(ferr(&b_path, "buildings need the manifest's geo_origin")),
    };
    Ok(Site {
        name: m.name,
        description: m.description,
        field: Arc::new(field),
        geo_origin: m.geo_origin,
        buildings,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buildings_round_trip_through_wgs84() {
        let origin = GeoOrigin {
            lat_deg: 40.4433,
            lon_deg: -79.9436,
            height_m: 280.0,
        };
        let b = vec![Prism {
            footprint_m: vec![[-20.0, -10.0], [30.0, -10.0], [30.0, 15.0], [-20.0, 15.0]],
            height_m: 22.5,
        }];
        let back = buildings_from_geojson(&buildings_geojson(&b, &origin), &origin).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].height_m, 22.5);
        for (a, b) in back[0].footprint_m.iter().zip(&b[0].footprint_m) {
            assert!(
                (a[0] - b[0]).abs() < 1e-3 && (a[1] - b[1]).abs() < 1e-3,
                "{a:?} {b:?}"
            );
        }
    }

    #[test]
    fn a_site_folder_round_trips_and_bad_shapes_are_named() {
        let dir = std::env::temp_dir().join(format!("flightrisk-format-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let origin = GeoOrigin {
            lat_deg: 40.0,
            lon_deg: -80.0,
            height_m: 0.0,
        };
        let grid = GridSpec {
            origin_m: [0.0, 0.0, 5.0],
            spacing_m: [10.0, 10.0, 5.0],
            size: [3, 2, 2],
        };
        let mut fields = Vec::new();
        for (i, d) in [0.0, 180.0].into_iter().enumerate() {
            let data: Vec<f32> = (0..grid.len())
                .flat_map(|_| [1.0 + i as f32, 0.0, 0.0])
                .collect();
            let file = format!("wind_{i}.npy");
            write_npy(&dir.join(&file), &[2, 2, 3, 3], &data).unwrap();
            fields.push(FieldFile {
                direction_from_deg: d,
                file,
            });
        }
        write_npy(&dir.join("mask.npy"), &[2, 2, 3], &vec![0u8; grid.len()]).unwrap();
        std::fs::write(
            dir.join("buildings.geojson"),
            buildings_geojson(&[], &origin).to_string(),
        )
        .unwrap();
        let m = SiteManifest {
            name: "t".into(),
            description: "test".into(),
            frame: "ENU".into(),
            geo_origin: Some(origin),
            grid,
            reference_speed_mps: 10.0,
            reference_height_m: 10.0,
            roughness_length_m: 0.1,
            fields,
            buildings_file: "buildings.geojson".into(),
            obstacle_mask_file: "mask.npy".into(),
            provenance: serde_json::json!({"tool": "test"}),
        };
        std::fs::write(dir.join("site.json"), serde_json::to_string(&m).unwrap()).unwrap();
        let site = load_site_dir(&dir).unwrap();
        assert_eq!(site.field.directions_from_deg(), &[0.0, 180.0]);
        let g = &site.field.grids()[1];
        assert!((g.sample(&Vec3::new(5.0, 5.0, 7.0)).x - 2.0).abs() < 1e-9);
        // Above the grid the log law takes over: faster with height.
        assert!(g.sample(&Vec3::new(5.0, 5.0, 40.0)).x > 2.0);
        write_npy(&dir.join("wind_1.npy"), &[2, 2, 2, 3], &[0f32; 24]).unwrap();
        let e = load_site_dir(&dir).unwrap_err().to_string();
        assert!(e.contains("wind_1.npy") && e.contains("shape"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
