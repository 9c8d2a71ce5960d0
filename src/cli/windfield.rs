//! `flightrisk windfield`: build the shipped sites with OpenFOAM, import fields others
//! computed, plot a site's wind.

use super::Paths;
use crate::cfd::ShippedSite;
use crate::math::GeoOrigin;
use crate::site::format::SiteManifest;
use crate::site::import::{VtkImport, import_hawkins, import_vtk};
use anyhow::{Context, Result, bail};
use clap::Subcommand;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum WindfieldCommand {
    /// Compute a shipped site's wind fields with OpenFOAM (apt-get install openfoam) and write
    /// its site folder.
    #[command(group = clap::ArgGroup::new("what").required(true).args(["site", "buildings"]))]
    Build {
        /// A shipped site (or give --buildings for your own area).
        site: Option<ShippedSite>,
        /// Your own area's buildings: a GeoJSON FeatureCollection of footprints (.geojson,
        /// .json) or an OpenStreetMap XML extract (.osm), WGS84.
        #[arg(long, requires = "name")]
        buildings: Option<PathBuf>,
        /// The own-area site's name (lower-case letters, digits, '-').
        #[arg(long, value_parser = parse_site_name)]
        name: Option<String>,
        /// ENU origin of the own-area site: LAT,LON or LAT,LON,HEIGHT (default: the
        /// buildings' centre, height 0).
        #[arg(long, value_parser = parse_geo_origin)]
        origin: Option<GeoOrigin>,
        /// Only the buildings in SOUTH,WEST,NORTH,EAST (degrees); ones across its edge are cut.
        #[arg(long, value_parser = parse_area)]
        area: Option<[f64; 4]>,
        /// Inlet directions of an own-area site, evenly spaced from North.
        #[arg(long, default_value_t = 12, value_parser = clap::value_parser!(u16).range(2..=36))]
        directions: u16,
        /// Wind grid spacing of an own-area site, m (the mesh's finest cell at walls).
        #[arg(long, default_value_t = 5.0)]
        resolution: f64,
        /// A seconds-long smoke case (2 directions, coarse mesh, 10 iterations; shipped sites
        /// keep 2 buildings).
        #[arg(long)]
        tiny: bool,
        /// Site folder to write (default windfields/SITE).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Where the OpenFOAM cases are written.
        #[arg(long, default_value = "target/cfd")]
        work: PathBuf,
        /// Cases run at once (default: cores).
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Convert wind fields others produced into a site folder.
    #[command(subcommand)]
    Import(ImportCommand),
    /// PNG map of a site folder's horizontal wind at one height for one inlet direction.
    Plot {
        /// Site folder (with site.json).
        site: PathBuf,
        /// Inlet direction the wind comes from, degrees.
        #[arg(long)]
        direction: f64,
        /// Height above ground, m.
        #[arg(long, default_value_t = 20.0)]
        height: f64,
        #[arg(long)]
        out: PathBuf,
        /// TrueType font for the plots' text (default: the embedded DejaVu Sans).
        #[arg(long)]
        font: Option<PathBuf>,
    },
}

#[derive(Subcommand)]
pub enum ImportCommand {
    /// The external hawkins CFD map of the data directory (x North / y West, one slice).
    Hawkins {
        #[arg(long)]
        out: PathBuf,
    },
    /// One VTK structured grid per inlet direction (legacy .vtk or XML .vti/.vtr; coordinates
    /// in the site's ENU metres).
    Vtk {
        /// Site name.
        #[arg(long)]
        name: String,
        /// DEG=FILE: the field for wind from DEG degrees (repeat, at least twice).
        #[arg(long = "direction", required = true, value_parser = parse_direction_file)]
        directions: Vec<(f64, PathBuf)>,
        /// Point array holding the velocity (default: the first 3-component one).
        #[arg(long)]
        array: Option<String>,
        /// Inlet speed the fields were computed for, m/s.
        #[arg(long)]
        reference_speed_mps: f64,
        #[arg(long, default_value_t = 10.0)]
        reference_height_m: f64,
        #[arg(long, default_value_t = 0.1)]
        roughness_length_m: f64,
        /// WGS84 origin of the ENU frame: LAT,LON,HEIGHT (degrees, degrees, m).
        #[arg(long, value_parser = parse_geo_origin)]
        geo_origin: Option<GeoOrigin>,
        #[arg(long)]
        out: PathBuf,
    },
}

/// `DEG=FILE`: the direction the wind comes from, degrees in [0, 360), and its field.
pub fn parse_direction_file(arg: &str) -> Result<(f64, PathBuf), String> {
    let (deg, file) = arg
        .split_once('=')
        .ok_or_else(|| format!("'{arg}': expected DEG=FILE"))?;
    let deg: f64 = deg
        .trim()
        .parse()
        .map_err(|_| format!("'{deg}' is not a number of degrees"))?;
    if !(deg.is_finite() && (0.0..360.0).contains(&deg)) {
        return Err(format!("{deg}: a direction must be in [0, 360) degrees"));
    }
    if file.is_empty() {
        return Err(format!("'{arg}': no file after '='"));
    }
    Ok((deg, PathBuf::from(file)))
}

/// `LAT,LON[,HEIGHT]`: a WGS84 point (degrees, degrees, m above the ellipsoid, default 0).
pub fn parse_geo_origin(arg: &str) -> Result<GeoOrigin, String> {
    let v: Vec<f64> = arg
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{arg}': expected LAT,LON or LAT,LON,HEIGHT"))?;
    let (lat_deg, lon_deg, height_m) = match v[..] {
        [lat, lon] => (lat, lon, 0.0),
        [lat, lon, h] => (lat, lon, h),
        _ => return Err(format!("'{arg}': expected LAT,LON or LAT,LON,HEIGHT")),
    };
    if !(lat_deg.is_finite() && (-90.0..=90.0).contains(&lat_deg)) {
        return Err(format!("latitude {lat_deg} is outside [-90, 90]"));
    }
    if !(lon_deg.is_finite() && (-180.0..=180.0).contains(&lon_deg)) {
        return Err(format!("longitude {lon_deg} is outside [-180, 180]"));
    }
    if !height_m.is_finite() {
        return Err(format!("height {height_m} is not finite"));
    }
    Ok(GeoOrigin {
        lat_deg,
        lon_deg,
        height_m,
    })
}

pub(super) fn run(paths: &Paths, cmd: WindfieldCommand) -> Result<()> {
    match cmd {
        WindfieldCommand::Build {
            site,
            buildings,
            name,
            origin,
            area,
            directions,
            resolution,
            tiny,
            out,
            work,
            jobs,
        } => {
            let spec = match (site, buildings) {
                (Some(site), _) => crate::cfd::shipped_site(site, tiny),
                (None, Some(file)) => {
                    let options = crate::cfd::OwnSiteOptions {
                        name: name.context("--name is needed with --buildings")?,
                        directions: usize::from(directions),
                        resolution_m: resolution,
                        tiny,
                    };
                    own_site_spec(&file, &options, origin, area)?
                }
                (None, None) => bail!("give a shipped site or --buildings"),
            };
            let out = out.unwrap_or_else(|| PathBuf::from("windfields").join(&spec.name));
            let jobs =
                jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let command = std::iter::once("flightrisk".to_string())
                .chain(std::env::args().skip(1))
                .collect::<Vec<_>>()
                .join(" ");
            let control = crate::cfd::BuildControl::unattended();
            let m = crate::cfd::build_site(&spec, &work, &out, jobs, &command, &control)?;
            report_written(&out, &m);
            Ok(())
        }
        WindfieldCommand::Import(ImportCommand::Hawkins { out }) => {
            let m = import_hawkins(&paths.data_dir, &out)?;
            report_written(&out, &m);
            Ok(())
        }
        WindfieldCommand::Import(ImportCommand::Vtk {
            name,
            directions,
            array,
            reference_speed_mps,
            reference_height_m,
            roughness_length_m,
            geo_origin,
            out,
        }) => {
            if directions.len() < 2 {
                bail!("--direction: give at least two inlet directions");
            }
            let spec = VtkImport {
                name,
                directions,
                array,
                reference_speed_mps,
                reference_height_m,
                roughness_length_m,
                geo_origin,
            };
            let m = import_vtk(&spec, &out)?;
            report_written(&out, &m);
            Ok(())
        }
        WindfieldCommand::Plot {
            site,
            direction,
            height,
            out,
            font,
        } => {
            crate::plotting::use_font(font.as_deref())?;
            let site = crate::site::format::load_site_dir(&site)
                .with_context(|| format!("loading {}", site.display()))?;
            crate::cfd::plot::plot_wind(&out, &site, direction, height)?;
            eprintln!("wrote {}", out.display());
            Ok(())
        }
    }
}

/// The spec of an own-area site from a buildings file, its import report on stderr.
fn own_site_spec(
    file: &Path,
    options: &crate::cfd::OwnSiteOptions,
    origin: Option<GeoOrigin>,
    area: Option<[f64; 4]>,
) -> Result<crate::cfd::SiteSpec> {
    use crate::site_build::{BuildingsFormat, OwnArea, own_area_spec};
    let format = BuildingsFormat::of_path(file).with_context(|| {
        format!(
            "{}: a buildings file is .geojson, .json or .osm",
            file.display()
        )
    })?;
    let text =
        std::fs::read_to_string(file).with_context(|| format!("reading {}", file.display()))?;
    let source = file
        .file_name()
        .map_or_else(String::new, |n| n.to_string_lossy().into_owned());
    let own = OwnArea {
        buildings: &text,
        format,
        source: &source,
        origin,
        area,
    };
    let spec =
        own_area_spec(&own, options).with_context(|| format!("buildings of {}", file.display()))?;
    if let Some(report) = &spec.import {
        eprintln!(
            "{}: {} buildings read, {} kept ({} merged, {} too small, {} outside the area, {} cut at its edge, {} courtyards filled, {} rings closed); heights: {} from levels, {} default, {} refused; about {} cells per direction",
            file.display(),
            report.read,
            report.kept,
            report.merged,
            report.dropped_too_small,
            report.dropped_outside_area,
            report.clipped_at_area_edge,
            report.holes_filled,
            report.closed_rings,
            report.heights_from_levels,
            report.heights_defaulted,
            report.heights_refused.len(),
            crate::cfd::estimated_cells(&spec)
        );
    }
    Ok(spec)
}

/// A site name: 1 to 40 lower-case letters, digits and '-'.
pub fn parse_site_name(arg: &str) -> Result<String, String> {
    crate::site_build::dto::check_site_name(arg).map(|()| arg.to_string())
}

/// `SOUTH,WEST,NORTH,EAST` in degrees.
pub fn parse_area(arg: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = arg
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{arg}': expected four numbers SOUTH,WEST,NORTH,EAST"))?;
    let [s, w, n, e] = v[..] else {
        return Err(format!(
            "'{arg}': expected four numbers SOUTH,WEST,NORTH,EAST"
        ));
    };
    if !(crate::math::is_wgs84(s, w) && crate::math::is_wgs84(n, e) && s < n && w < e) {
        return Err(format!(
            "'{arg}': needs -90 <= south < north <= 90 and -180 <= west < east <= 180"
        ));
    }
    Ok([s, w, n, e])
}

fn report_written(out: &Path, m: &SiteManifest) {
    eprintln!(
        "wrote {} ({} directions)",
        out.join("site.json").display(),
        m.fields.len()
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn direction_files_parse_and_bad_ones_say_why() {
        assert_eq!(
            parse_direction_file("270=fields/w.vtk"),
            Ok((270.0, PathBuf::from("fields/w.vtk")))
        );
        assert_eq!(
            parse_direction_file(" 0.5 =a=b.vti"),
            Ok((0.5, PathBuf::from("a=b.vti")))
        );
        for (bad, why) in [
            ("w.vtk", "expected DEG=FILE"),
            ("west=w.vtk", "not a number"),
            ("360=w.vtk", "[0, 360)"),
            ("NaN=w.vtk", "[0, 360)"),
            ("90=", "no file"),
        ] {
            let e = parse_direction_file(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn geo_origins_parse_and_bad_ones_say_why() {
        let o = parse_geo_origin("40.4433, -79.9436, 280").unwrap();
        assert_eq!(
            (o.lat_deg, o.lon_deg, o.height_m),
            (40.4433, -79.9436, 280.0)
        );
        let two = parse_geo_origin("60.165,24.947").unwrap();
        assert_eq!(
            (two.lat_deg, two.lon_deg, two.height_m),
            (60.165, 24.947, 0.0)
        );
        for (bad, why) in [
            ("40.4", "LAT,LON or LAT,LON,HEIGHT"),
            ("40.4,-79.9,1,2", "LAT,LON or LAT,LON,HEIGHT"),
            ("north,-79.9,1", "LAT,LON or LAT,LON,HEIGHT"),
            ("91,0,0", "latitude"),
            ("0,181,0", "longitude"),
            ("0,0,inf", "height"),
        ] {
            let e = parse_geo_origin(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
    }

    #[test]
    fn own_area_arguments_parse_and_bad_ones_say_why() {
        use clap::Parser;
        let build = |args: &[&str]| {
            super::super::Cli::try_parse_from(
                ["flightrisk", "windfield", "build"]
                    .iter()
                    .chain(args)
                    .copied(),
            )
        };
        assert!(
            build(&[
                "--buildings",
                "b.osm",
                "--name",
                "my-town",
                "--area",
                "60.1,24.9,60.2,25.0"
            ])
            .is_ok()
        );
        // A name is needed, and one that is a folder name; a shipped site or buildings, not none.
        assert!(build(&["--buildings", "b.osm"]).is_err());
        assert!(build(&["--buildings", "b.osm", "--name", "My Town"]).is_err());
        assert!(build(&["--name", "x"]).is_err());
        assert!(build(&["--buildings", "b.osm", "--name", "x", "--directions", "1"]).is_err());
        assert_eq!(
            parse_area("60.1,24.9,60.2,25.0"),
            Ok([60.1, 24.9, 60.2, 25.0])
        );
        for bad in [
            "60.2,24.9,60.1,25.0",
            "60.1,24.9,60.2",
            "a,b,c,d",
            "95,0,96,1",
        ] {
            assert!(parse_area(bad).is_err(), "{bad}");
        }
        assert!(parse_site_name("helsinki-erottaja").is_ok());
        assert!(parse_site_name("").is_err() && parse_site_name("../etc").is_err());
    }

    #[test]
    fn a_site_name_is_checked_by_the_parser() {
        use clap::Parser;
        let ok = super::super::Cli::try_parse_from(["flightrisk", "windfield", "build", "city"]);
        assert!(ok.is_ok());
        let typo =
            super::super::Cli::try_parse_from(["flightrisk", "windfield", "build", "campsu"]);
        let e = typo.err().unwrap().to_string();
        assert!(e.contains("campus") && e.contains("city"), "{e}");
    }
}
