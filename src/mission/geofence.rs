//! A `.plan`'s geofence (inclusion and exclusion polygons and circles) and rally points, and
//! where a mission's planned path first leaves the fence.
//!
//! The check follows the planned path, leg by leg (the simulated flights' drift in wind and
//! turbulence aside): a point breaches the fence when it lies in an exclusion zone, or when the
//! plan has inclusion zones and it lies in none of them (PX4 and ArduPilot both allow flight
//! inside any one inclusion zone). Geometry is in a local tangent plane at home (east and north
//! metres per degree there), within a metre over a fence of a few kilometres.

use super::{MissionError, MissionWaypoint, Source};
use serde::Deserialize;

/// Most zones a fence may have.
pub const MAX_ZONES: usize = 100;
/// Most polygon vertices over all the zones.
pub const MAX_VERTICES: usize = 2_000;
/// Most points along the path that are checked (the path is sampled at 1 m, or coarser on
/// long routes, so that a check costs at most this many points times the fence's vertices).
const MAX_SAMPLES: usize = 10_000;

/// One zone of a fence.
#[derive(Debug, Clone, PartialEq)]
pub struct Zone {
    /// Where in the file (`geoFence.polygons[1]`, `geoFence.circles[0]`).
    pub at: String,
    pub inclusion: bool,
    pub shape: Shape,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// Vertices, (latitude, longitude) degrees.
    Polygon(Vec<(f64, f64)>),
    Circle {
        centre: (f64, f64),
        radius_m: f64,
    },
}

/// A plan's geofence.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Geofence {
    pub zones: Vec<Zone>,
}

/// A rally point: (latitude, longitude) degrees and its height above home, m.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RallyPoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub alt_m: f64,
}

/// Where the path first leaves the fence.
#[derive(Debug, Clone, PartialEq)]
pub struct Breach {
    /// The zone it breaches (`geoFence.polygons[0]`; for leaving every inclusion zone, the
    /// first of them).
    pub zone: String,
    /// Whether it enters an exclusion zone (else it leaves the inclusion zones).
    pub into_exclusion: bool,
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// The item whose leg it is on.
    pub leg_to: Source,
}

impl std::fmt::Display for Breach {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let what = if self.into_exclusion {
            format!("enters the exclusion zone {}", self.zone)
        } else {
            "leaves the plan's inclusion zones".to_string()
        };
        write!(
            f,
            "the planned path {what} at {:.6}, {:.6} (on the leg to {}), wind drift aside",
            self.lat_deg, self.lon_deg, self.leg_to
        )
    }
}

#[derive(Deserialize)]
struct FenceFile {
    #[serde(default)]
    circles: Vec<CircleEntry>,
    #[serde(default)]
    polygons: Vec<PolygonEntry>,
}

#[derive(Deserialize)]
struct CircleEntry {
    circle: CircleShape,
    inclusion: bool,
}

#[derive(Deserialize)]
struct CircleShape {
    center: (f64, f64),
    radius: f64,
}

#[derive(Deserialize)]
struct PolygonEntry {
    inclusion: bool,
    polygon: Vec<(f64, f64)>,
}

#[derive(Deserialize)]
struct RallyFile {
    #[serde(default)]
    points: Vec<(f64, f64, f64)>,
}

fn whole(at: &str, detail: impl Into<String>) -> MissionError {
    MissionError {
        at: at.into(),
        detail: detail.into(),
    }
}

fn check_position(at: &str, (lat, lon): (f64, f64)) -> Result<(), MissionError> {
    if crate::math::is_wgs84(lat, lon) {
        Ok(())
    } else {
        Err(whole(at, format!("{lat}, {lon} are not WGS84 degrees")))
    }
}

impl Geofence {
    /// The fence of a plan's `geoFence` object (absent or empty: no fence).
    pub fn from_plan(v: Option<&serde_json::Value>) -> Result<Self, MissionError> {
        let Some(v) = v.filter(|v| !v.is_null()) else {
            return Ok(Self::default());
        };
        let file = FenceFile::deserialize(v).map_err(|e| {
            whole(
                "geoFence",
                format!(
                    "not a geofence: {}",
                    crate::plain_words::for_people(&e.to_string())
                ),
            )
        })?;
        let mut zones = Vec::new();
        for (i, c) in file.circles.into_iter().enumerate() {
            let at = format!("geoFence.circles[{i}]");
            check_position(&at, c.circle.center)?;
            let r = c.circle.radius;
            if !(r.is_finite() && r > 0.0 && r <= 100_000.0) {
                return Err(whole(&at, format!("radius {r} m must be in (0, 100000]")));
            }
            zones.push(Zone {
                at,
                inclusion: c.inclusion,
                shape: Shape::Circle {
                    centre: c.circle.center,
                    radius_m: r,
                },
            });
        }
        let mut vertices = 0;
        for (i, p) in file.polygons.into_iter().enumerate() {
            let at = format!("geoFence.polygons[{i}]");
            if p.polygon.len() < 3 {
                return Err(whole(&at, "a polygon needs at least 3 vertices"));
            }
            for &v in &p.polygon {
                check_position(&at, v)?;
            }
            vertices += p.polygon.len();
            zones.push(Zone {
                at,
                inclusion: p.inclusion,
                shape: Shape::Polygon(p.polygon),
            });
        }
        if zones.len() > MAX_ZONES || vertices > MAX_VERTICES {
            return Err(whole(
                "geoFence",
                format!(
                    "{} zones with {vertices} polygon vertices; at most {MAX_ZONES} zones and {MAX_VERTICES} vertices are accepted",
                    zones.len()
                ),
            ));
        }
        Ok(Self { zones })
    }

    /// Where `path` (a mission's route, starting at home) first breaches the fence.
    pub fn first_breach(&self, path: &[MissionWaypoint]) -> Option<Breach> {
        let home = path.first()?;
        if self.zones.is_empty() {
            return None;
        }
        let plane = Plane::at(home.lat_deg, home.lon_deg);
        let zones: Vec<(&Zone, LocalShape)> = self
            .zones
            .iter()
            .map(|z| (z, plane.shape(&z.shape)))
            .collect();
        let points: Vec<(f64, f64)> = path
            .iter()
            .map(|p| plane.local(p.lat_deg, p.lon_deg))
            .collect();
        let length_m: f64 = points
            .windows(2)
            .map(|w| (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1))
            .sum();
        let step_m = (length_m / MAX_SAMPLES as f64).max(1.0);
        let inclusions = zones.iter().any(|(z, _)| z.inclusion);
        for (k, w) in points.windows(2).enumerate() {
            let len = (w[1].0 - w[0].0).hypot(w[1].1 - w[0].1);
            let steps = (len / step_m).ceil().max(1.0) as usize;
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                let q = (
                    w[0].0 + t * (w[1].0 - w[0].0),
                    w[0].1 + t * (w[1].1 - w[0].1),
                );
                let breach = zones
                    .iter()
                    .find(|(z, shape)| !z.inclusion && shape.contains(q))
                    .map(|(z, _)| (z.at.clone(), true))
                    .or_else(|| {
                        (inclusions
                            && !zones
                                .iter()
                                .any(|(z, shape)| z.inclusion && shape.contains(q)))
                        .then(|| {
                            let first = zones.iter().find(|(z, _)| z.inclusion);
                            (first.map(|(z, _)| z.at.clone()).unwrap_or_default(), false)
                        })
                    });
                if let Some((zone, into_exclusion)) = breach {
                    let (lat_deg, lon_deg) = plane.geographic(q);
                    return Some(Breach {
                        zone,
                        into_exclusion,
                        lat_deg,
                        lon_deg,
                        leg_to: path[k + 1].from,
                    });
                }
            }
        }
        None
    }
}

/// Rally points of a plan's `rallyPoints` object (heights above home).
pub fn rally_points(v: Option<&serde_json::Value>) -> Result<Vec<RallyPoint>, MissionError> {
    let Some(v) = v.filter(|v| !v.is_null()) else {
        return Ok(Vec::new());
    };
    let file = RallyFile::deserialize(v).map_err(|e| {
        whole(
            "rallyPoints",
            format!(
                "not rally points: {}",
                crate::plain_words::for_people(&e.to_string())
            ),
        )
    })?;
    file.points
        .into_iter()
        .enumerate()
        .map(|(i, (lat_deg, lon_deg, alt_m))| {
            check_position(&format!("rallyPoints.points[{i}]"), (lat_deg, lon_deg))?;
            Ok(RallyPoint {
                lat_deg,
                lon_deg,
                alt_m,
            })
        })
        .collect()
}

/// A local tangent plane: east and north metres from an origin.
struct Plane {
    lat0: f64,
    lon0: f64,
    m_per_deg_lat: f64,
    m_per_deg_lon: f64,
}

/// A zone in the plane.
enum LocalShape {
    Polygon(Vec<(f64, f64)>),
    Circle { centre: (f64, f64), radius_m: f64 },
}

impl LocalShape {
    fn contains(&self, (x, y): (f64, f64)) -> bool {
        match self {
            Self::Circle { centre, radius_m } => (x - centre.0).hypot(y - centre.1) <= *radius_m,
            Self::Polygon(v) => {
                // Ray casting along +x.
                let mut inside = false;
                let mut j = v.len() - 1;
                for i in 0..v.len() {
                    let ((xi, yi), (xj, yj)) = (v[i], v[j]);
                    if (yi > y) != (yj > y) && x < (xj - xi) * (y - yi) / (yj - yi) + xi {
                        inside = !inside;
                    }
                    j = i;
                }
                inside
            }
        }
    }
}

impl Plane {
    fn at(lat0: f64, lon0: f64) -> Self {
        // WGS84 radii of curvature at lat0.
        let (a, e2) = (6_378_137.0, 6.694_379_990_14e-3);
        let s = lat0.to_radians().sin();
        let w = (1.0 - e2 * s * s).sqrt();
        let meridian = a * (1.0 - e2) / (w * w * w);
        let normal = a / w;
        Self {
            lat0,
            lon0,
            m_per_deg_lat: meridian.to_radians(),
            m_per_deg_lon: (normal * lat0.to_radians().cos()).to_radians(),
        }
    }

    fn local(&self, lat: f64, lon: f64) -> (f64, f64) {
        let dlon = (lon - self.lon0 + 540.0).rem_euclid(360.0) - 180.0;
        (
            dlon * self.m_per_deg_lon,
            (lat - self.lat0) * self.m_per_deg_lat,
        )
    }

    fn geographic(&self, (x, y): (f64, f64)) -> (f64, f64) {
        (
            self.lat0 + y / self.m_per_deg_lat,
            self.lon0 + x / self.m_per_deg_lon.max(1e-9),
        )
    }

    fn shape(&self, s: &Shape) -> LocalShape {
        match s {
            Shape::Polygon(v) => {
                LocalShape::Polygon(v.iter().map(|&(la, lo)| self.local(la, lo)).collect())
            }
            Shape::Circle { centre, radius_m } => LocalShape::Circle {
                centre: self.local(centre.0, centre.1),
                radius_m: *radius_m,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    /// Bad zones are refused naming them; an empty or absent fence is no fence.
    #[test]
    fn bad_zones_name_themselves() {
        for (fence, at, says) in [
            (
                json!({"polygons": [{"inclusion": true, "polygon": [[47.0, 8.0], [47.1, 8.0]]}]}),
                "geoFence.polygons[0]",
                "at least 3 vertices",
            ),
            (
                json!({"circles": [{"inclusion": false, "circle": {"center": [47.0, 8.0], "radius": -5}}]}),
                "geoFence.circles[0]",
                "radius -5 m",
            ),
            (
                json!({"circles": [{"inclusion": false, "circle": {"center": [97.0, 8.0], "radius": 5}}]}),
                "geoFence.circles[0]",
                "not WGS84",
            ),
            (json!({"polygons": 3}), "geoFence", "not a geofence"),
        ] {
            let e = Geofence::from_plan(Some(&fence)).unwrap_err();
            assert_eq!(e.at, at, "{fence}: {e}");
            assert!(e.detail.contains(says), "{fence}: {e}");
        }
        assert_eq!(Geofence::from_plan(None).unwrap(), Geofence::default());
        let empty = json!({"circles": [], "polygons": [], "version": 2});
        assert!(Geofence::from_plan(Some(&empty)).unwrap().zones.is_empty());
    }

    /// The plane's metres per degree at 47 deg N are WGS84's radii of curvature there
    /// (111,170.84 and 76,056.00 m, computed independently), and a point goes there and back.
    #[test]
    fn the_tangent_plane_is_wgs84s() {
        let p = Plane::at(47.0, 8.0);
        assert!(
            (p.m_per_deg_lat - 111_170.84).abs() < 0.01,
            "{}",
            p.m_per_deg_lat
        );
        assert!(
            (p.m_per_deg_lon - 76_056.00).abs() < 0.01,
            "{}",
            p.m_per_deg_lon
        );
        let q = p.local(47.01, 8.02);
        let (lat, lon) = p.geographic(q);
        assert!((lat - 47.01).abs() < 1e-12 && (lon - 8.02).abs() < 1e-12);
    }
}
