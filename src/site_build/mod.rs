//! Sites from an operator's buildings: the use case behind `flightrisk windfield build
//! --buildings` and the server's `site_build` jobs. A buildings file (GeoJSON or OpenStreetMap
//! XML) and the build's options become a [`SiteSpec`] ([`own_area_spec`]: validated, with the
//! cell estimate a server limits); OpenFOAM computes it ([`cfd::build_site`]); [`install`]
//! writes the folder beside its final place, moves it there in one rename and adds the site
//! to the catalogue, so assessments and sweeps use it at once, and a half-built folder is
//! never visible to this or another process.

pub mod dto;

pub use dto::{BuildingsDto, SiteBuildRequest, SiteBuildResult};

use crate::cfd::{self, BuildControl, OwnSiteOptions, SiteSpec};
use crate::math::GeoOrigin;
use crate::site::SiteCatalog;
use crate::site::footprints::{
    FootprintError, ImportRules, read_geojson, read_osm, site_buildings,
};
use std::path::{Path, PathBuf};

/// Inlet directions a build may have.
pub const DIRECTIONS: std::ops::RangeInclusive<usize> = 2..=36;
/// Wind grid spacings a build may have, m.
pub const RESOLUTION_M: std::ops::RangeInclusive<f64> = 1.0..=50.0;

/// The two buildings formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BuildingsFormat {
    /// A GeoJSON FeatureCollection (or Feature) of Polygon / MultiPolygon footprints.
    GeoJson,
    /// An OpenStreetMap XML extract (`.osm`).
    Osm,
}

impl BuildingsFormat {
    /// The format a file name's extension says: `.geojson`/`.json` or `.osm`.
    pub fn of_path(path: &Path) -> Option<Self> {
        match path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
        {
            Some("geojson" | "json") => Some(Self::GeoJson),
            Some("osm") => Some(Self::Osm),
            _ => None,
        }
    }
}

/// An operator's area: the buildings file and where to cut it.
#[derive(Debug, Clone, Copy)]
pub struct OwnArea<'a> {
    /// The file's text.
    pub buildings: &'a str,
    pub format: BuildingsFormat,
    /// Where it came from (a file name), for the site's description.
    pub source: &'a str,
    /// ENU origin; default the buildings' centre at height 0.
    pub origin: Option<GeoOrigin>,
    /// Only this area, `[south, west, north, east]` degrees.
    pub area: Option<[f64; 4]>,
}

/// Why an area cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OwnAreaError {
    #[error("resolution {0} m must be in [1, 50]")]
    Resolution(f64),
    #[error("{0} inlet directions; 2 to 36")]
    Directions(usize),
    /// The file does not read, or its buildings are refused (the message names the building).
    #[error("{0}")]
    Buildings(#[from] FootprintError),
}

/// The spec of an own-area build: the buildings read, repaired and placed in the site's ENU
/// frame (what was repaired is in `spec.import`), the grid and domain sized around them.
pub fn own_area_spec(area: &OwnArea, options: &OwnSiteOptions) -> Result<SiteSpec, OwnAreaError> {
    if !(options.resolution_m.is_finite() && RESOLUTION_M.contains(&options.resolution_m)) {
        return Err(OwnAreaError::Resolution(options.resolution_m));
    }
    if !DIRECTIONS.contains(&options.directions) {
        return Err(OwnAreaError::Directions(options.directions));
    }
    let raw = match area.format {
        BuildingsFormat::Osm => read_osm(area.buildings),
        BuildingsFormat::GeoJson => read_geojson(area.buildings),
    }?;
    let rules = ImportRules {
        origin: area.origin,
        area: area.area,
        min_size_m: options.min_building_m(),
    };
    let (buildings, origin, report) = site_buildings(&raw, &rules)?;
    let layout = format!("buildings from {}", area.source);
    Ok(cfd::own_site(options, buildings, origin, layout, report))
}

/// Why a build did not install a site.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    /// The caller's cancel flag was set; the OpenFOAM processes were killed.
    #[error("cancelled")]
    Cancelled,
    /// A site of that name appeared meanwhile (another build of the same name finished first).
    #[error("a site named '{0}' exists already")]
    Exists(String),
    /// The catalogue has no windfields folder to write into.
    #[error("the service has no windfields folder to write sites into")]
    NoFolder,
    /// The fields missed the quality gate (what missed, in words): the request's mesh cannot
    /// resolve this area well enough.
    #[error("the wind fields miss the quality gate: {0}")]
    Quality(cfd::QualityMiss),
    /// OpenFOAM failed, or the folder could not be written.
    #[error("{0}")]
    Failed(cfd::BuildFailure),
    /// The built folder could not be moved into place.
    #[error("moving the site into {dir}: {source}")]
    Install {
        dir: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The installed folder does not load (a bug: it was just written).
    #[error("loading the built site: {0}")]
    Load(crate::site::format::FormatError),
}

impl From<cfd::BuildFailure> for BuildError {
    /// A cancel and a missed quality gate are the caller's to act on; the rest failed.
    fn from(e: cfd::BuildFailure) -> Self {
        match e {
            cfd::BuildFailure::Cancelled => Self::Cancelled,
            cfd::BuildFailure::Quality { miss, .. } => Self::Quality(miss),
            other => Self::Failed(other),
        }
    }
}

/// What [`install`] did.
#[derive(Debug, Clone)]
pub struct Installed {
    pub dir: PathBuf,
    pub manifest: crate::site::format::SiteManifest,
    pub wall_time_s: f64,
}

/// Builds `spec` (`cases` OpenFOAM cases at a time) into a hidden folder beside its place in
/// the catalogue's windfields folder, moves it into place and adds the site to `catalog`.
/// `work_dir` holds the cases meanwhile.
pub fn install(
    spec: &SiteSpec,
    catalog: &SiteCatalog,
    work_dir: &Path,
    cases: usize,
    control: &BuildControl,
    command: &str,
) -> Result<Installed, BuildError> {
    let started = std::time::Instant::now();
    let dir = catalog.site_dir(&spec.name).ok_or(BuildError::NoFolder)?;
    if catalog.contains(&spec.name) {
        return Err(BuildError::Exists(spec.name.clone()));
    }
    let parent = dir.parent().ok_or(BuildError::NoFolder)?;
    let staging = parent.join(format!(".building-{}-{}", spec.name, std::process::id()));
    let _ = std::fs::remove_dir_all(&staging);
    let built = cfd::build_site(spec, work_dir, &staging, cases, command, control);
    let manifest = match built {
        Ok(m) => m,
        Err(e) => {
            let _ = std::fs::remove_dir_all(&staging);
            return Err(e.into());
        }
    };
    // rename(2) onto an existing non-empty folder fails: of two builds of one name, the
    // second to finish is refused instead of replacing a site in use.
    if let Err(e) = std::fs::rename(&staging, &dir) {
        let _ = std::fs::remove_dir_all(&staging);
        return Err(if dir.join("site.json").is_file() {
            BuildError::Exists(spec.name.clone())
        } else {
            BuildError::Install { dir, source: e }
        });
    }
    let site = crate::site::format::load_site_dir(&dir).map_err(BuildError::Load)?;
    catalog.insert(site, Some(dir.clone()));
    Ok(Installed {
        dir,
        manifest,
        wall_time_s: started.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn helsinki() -> String {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        std::fs::read_to_string(root.join("examples/sites/helsinki-erottaja.osm")).unwrap()
    }

    fn options(resolution_m: f64, directions: usize) -> OwnSiteOptions {
        OwnSiteOptions {
            name: "t".into(),
            directions,
            resolution_m,
            tiny: false,
        }
    }

    #[test]
    fn a_failed_build_is_told_apart_by_its_cause() {
        let miss = cfd::BuildFailure::Quality {
            site: "x".into(),
            miss: cfd::QualityMiss {
                misses: vec!["relative divergence 0.200 (at most 0.05)".into()],
            },
            cases_kept_in: None,
        };
        let e = BuildError::from(miss);
        assert!(
            matches!(&e, BuildError::Quality(m) if m.misses.len() == 1),
            "{e}"
        );
        assert!(e.to_string().contains("relative divergence 0.200"), "{e}");
        assert!(matches!(
            BuildError::from(cfd::BuildFailure::Cancelled),
            BuildError::Cancelled
        ));
        let crashed = cfd::BuildFailure::Direction {
            from_deg: 0.0,
            source: cfd::openfoam::CaseError::Step {
                step: "snappyHexMesh".into(),
                log: "log.snappyHexMesh".into(),
                tail: "FOAM FATAL ERROR".into(),
            },
        };
        let e = BuildError::from(crashed);
        assert!(matches!(e, BuildError::Failed(_)), "{e}");
        assert_eq!(
            e.to_string(),
            "0 deg: snappyHexMesh failed (see log.snappyHexMesh): FOAM FATAL ERROR"
        );
    }

    #[test]
    fn an_area_becomes_a_spec_and_bad_options_say_which() {
        let text = helsinki();
        let area = OwnArea {
            buildings: &text,
            format: BuildingsFormat::Osm,
            source: "helsinki-erottaja.osm",
            origin: None,
            area: None,
        };
        let spec = own_area_spec(&area, &options(5.0, 12)).unwrap();
        assert_eq!(spec.directions_from_deg.len(), 12);
        assert_eq!(spec.import.as_ref().unwrap().read, 46);
        assert!(spec.layout.contains("helsinki-erottaja.osm"));
        assert_eq!(
            own_area_spec(&area, &options(0.5, 12)).unwrap_err(),
            OwnAreaError::Resolution(0.5)
        );
        assert_eq!(
            own_area_spec(&area, &options(f64::NAN, 12))
                .unwrap_err()
                .to_string(),
            "resolution NaN m must be in [1, 50]"
        );
        assert_eq!(
            own_area_spec(&area, &options(5.0, 1)).unwrap_err(),
            OwnAreaError::Directions(1)
        );
        // The wrong format for the text is the reader's refusal, not a crash.
        let as_geojson = OwnArea {
            format: BuildingsFormat::GeoJson,
            ..area
        };
        assert!(matches!(
            own_area_spec(&as_geojson, &options(5.0, 12)),
            Err(OwnAreaError::Buildings(_))
        ));
        assert_eq!(
            BuildingsFormat::of_path(Path::new("a/b.GeoJSON")),
            Some(BuildingsFormat::GeoJson)
        );
        assert_eq!(
            BuildingsFormat::of_path(Path::new("b.osm")),
            Some(BuildingsFormat::Osm)
        );
        assert_eq!(BuildingsFormat::of_path(Path::new("b.pbf")), None);
    }
}
