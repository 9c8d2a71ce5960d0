//! Missions as autopilots and ground stations hold them, turned into the waypoints of a route:
//! QGroundControl `.plan` files, MAVLink `QGC WPL 110` text files and GeoJSON line strings.
//!
//! Every format gives WGS84 positions and heights above home (the take-off point, on the
//! ground); [`MissionWaypoint`]s start at home. Anything a format can say that the route
//! cannot is refused with the item it came from, never dropped.

pub mod geofence;
mod geojson_line;
pub mod mavlink;
mod qgc_plan;
mod wpl;

/// Items a mission file is read up to (a text file's lines; a JSON file is bounded by
/// [`crate::json_budget::MAX_MISSION_VALUES`], some 20 values an item): ten times the default
/// waypoint limit, and the most the server's `max_waypoints` may be set to.
pub const MAX_ITEMS: usize = 10_000;

/// A mission's route, and the items it flew through without a change (for warnings).
#[derive(Debug, Clone, PartialEq)]
pub struct Mission {
    pub waypoints: Vec<MissionWaypoint>,
    /// One line per item flown through, naming it.
    pub notes: Vec<String>,
    /// A `.plan`'s geofence (empty for other formats).
    pub geofence: geofence::Geofence,
    /// A `.plan`'s rally points.
    pub rally_points: Vec<geofence::RallyPoint>,
}

/// A waypoint of a mission's route.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionWaypoint {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Height above home, m.
    pub alt_m: f64,
    /// Hover here, s.
    pub hover_s: f64,
    /// Cruise speed from here on, m/s; `None` keeps the current one.
    pub speed_mps: Option<f64>,
    /// A landing on the way: the vehicle lands here (at 0 m) and waits this long on the ground
    /// before it takes off again, s.
    pub ground_wait_s: Option<f64>,
    /// The payload is released here (a gripper opened, a winch's parcel let go, a payload
    /// placed): by the mission's `release_kg`, or all of it.
    pub release: bool,
    /// What in the file this point comes from (`items[3]`, `coordinates[2]`, `home`), for
    /// errors found later (a leg through a building, a point outside the site).
    pub from: Source,
}

/// Where in a mission file a route point comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The home position (the take-off point).
    Home,
    /// Item `i` of the mission's items (`.plan`, WPL).
    Item(usize),
    /// Position `i` of a GeoJSON line.
    Coordinate(usize),
}

impl Source {
    /// The item's or position's index in the file; `None` for home.
    pub fn index(&self) -> Option<usize> {
        match self {
            Self::Home => None,
            Self::Item(i) | Self::Coordinate(i) => Some(*i),
        }
    }
}

impl std::fmt::Display for Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Home => f.write_str("home"),
            Self::Item(i) => write!(f, "items[{i}]"),
            Self::Coordinate(i) => write!(f, "coordinates[{i}]"),
        }
    }
}

/// The mission file formats read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MissionFormat {
    /// QGroundControl's JSON plan (`.plan`, mission version 2).
    QgcPlan,
    /// The MAVLink waypoint text format (`QGC WPL 110`, `.waypoints` / `.txt`).
    QgcWpl,
    /// A GeoJSON LineString with heights (`.geojson`).
    GeoJson,
}

impl MissionFormat {
    /// The format a file name's extension says, if any.
    pub fn from_extension(path: &std::path::Path) -> Option<Self> {
        match path.extension()?.to_str()?.to_ascii_lowercase().as_str() {
            "plan" => Some(Self::QgcPlan),
            "waypoints" | "wpl" | "txt" => Some(Self::QgcWpl),
            "geojson" => Some(Self::GeoJson),
            _ => None,
        }
    }
}

/// A mission's content: a file's text, or (for the JSON formats) the JSON itself.
#[derive(Debug, Clone, Copy)]
pub enum MissionSource<'a> {
    Text(&'a str),
    Json(&'a serde_json::Value),
}

/// Why a mission was refused: where in it (`items[3]`, `coordinates[2]`, or empty for the
/// file as a whole) and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{}{detail}", if at.is_empty() { String::new() } else { format!("{at}: ") })]
pub struct MissionError {
    pub at: String,
    pub detail: String,
}

impl MissionError {
    fn whole(detail: impl Into<String>) -> Self {
        Self {
            at: String::new(),
            detail: detail.into(),
        }
    }
}

/// The route of a mission, starting at home on the ground.
pub fn parse(format: MissionFormat, source: MissionSource<'_>) -> Result<Mission, MissionError> {
    match (format, source) {
        (MissionFormat::QgcPlan, s) => qgc_plan::parse(s),
        (MissionFormat::QgcWpl, MissionSource::Text(t)) => wpl::parse(t),
        (MissionFormat::QgcWpl, MissionSource::Json(_)) => Err(MissionError::whole(
            "a QGC WPL 110 mission is text: give the file's content as a string",
        )),
        (MissionFormat::GeoJson, s) => Ok(Mission {
            waypoints: geojson_line::parse(s)?,
            notes: Vec::new(),
            geofence: geofence::Geofence::default(),
            rally_points: Vec::new(),
        }),
    }
}
