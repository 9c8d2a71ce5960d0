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
    Build {
        site: ShippedSite,
        /// A seconds-long smoke case (2 buildings, 2 directions, coarse mesh, 10 iterations).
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

/// `LAT,LON,HEIGHT`: a WGS84 point (degrees, degrees, m above the ellipsoid).
pub fn parse_geo_origin(arg: &str) -> Result<GeoOrigin, String> {
    let v: Vec<f64> = arg
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| format!("'{arg}': expected three numbers LAT,LON,HEIGHT"))?;
    let [lat_deg, lon_deg, height_m] = v[..] else {
        return Err(format!("'{arg}': expected three numbers LAT,LON,HEIGHT"));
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
            tiny,
            out,
            work,
            jobs,
        } => {
            let spec = crate::cfd::shipped_site(site, tiny);
            let out = out.unwrap_or_else(|| PathBuf::from("windfields").join(&spec.name));
            let jobs =
                jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
            let command = format!(
                "flightrisk windfield build {}{}",
                site.name(),
                if tiny { " --tiny" } else { "" }
            );
            let m = crate::cfd::build_site(&spec, &work, &out, jobs, &command)?;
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
        for (bad, why) in [
            ("40.4,-79.9", "three numbers"),
            ("40.4,-79.9,1,2", "three numbers"),
            ("north,-79.9,1", "three numbers"),
            ("91,0,0", "latitude"),
            ("0,181,0", "longitude"),
            ("0,0,inf", "height"),
        ] {
            let e = parse_geo_origin(bad).unwrap_err();
            assert!(e.contains(why), "{bad}: {e}");
        }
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
