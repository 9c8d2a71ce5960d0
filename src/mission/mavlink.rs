//! MAVLink mission items, as QGroundControl `.plan` files and `QGC WPL 110` text files both
//! carry them, turned into the route a multirotor flies.
//!
//! What each supported command becomes (the route starts on the ground at home):
//! - `NAV_TAKEOFF` (22): a vertical climb over the current position to its altitude; a
//!   take-off with its own latitude and longitude then flies there at that altitude.
//! - `NAV_WAYPOINT` (16): a waypoint, hovering `param1` s. The acceptance radius (`param2`) is
//!   not modelled: the route passes through each waypoint, slightly longer than a cut corner.
//! - `NAV_LOITER_TIME` (19): a waypoint hovering `param1` s.
//! - `NAV_DELAY` (93): a hover of `param1` s where the vehicle is.
//! - `NAV_LAND` (21): to its position (or where the vehicle is) at the current altitude, then
//!   down to the ground. Where more items follow, the vehicle waits there on the ground (a
//!   delivery's drop-off) until it takes off again: a `NAV_DELAY` on the ground is the wait
//!   (costed with the motors off); a `NAV_TAKEOFF` climbs as at the start; a waypoint without
//!   a take-off first climbs vertically to its altitude, then flies to it (PX4's package
//!   delivery missions land, release and continue so; a mission whose first item is a
//!   waypoint takes off so from home too); other items before the take-off are refused.
//! - `NAV_RETURN_TO_LAUNCH` (20): the autopilot's return mode at its default parameters
//!   ([`Autopilot::return_altitude_m`]): up in place to the return altitude where lower (PX4
//!   60 m, 30 m to 60 m near home; ArduCopter 15 m, less within 5 m of home), home at it,
//!   ArduCopter's 5 s loiter there, down; the mission ends.
//! - `NAV_PAYLOAD_PLACE` (94): to its position at the current altitude, down to
//!   [`PAYLOAD_PLACE_HEIGHT_M`] above home, the payload released there, and back up to the
//!   altitude it came at (ArduCopter's payload place; the descent ends when the parcel touches
//!   the ground, which on our flat sites is at home's height).
//! - `DO_GRIPPER` (211) with `param2` 0 (release) and `DO_WINCH` (42600): the payload is
//!   released where the vehicle is (by the mission's `release_kg`, or all of it), from the end
//!   of that point's hold. A gripper's grab (`param2` 1) before any release closes on the
//!   payload carried from the start and changes nothing; after a release it is refused: the
//!   mass picked up is not in the file (give it as a waypoint's `payload_kg`).
//! - `DO_CHANGE_SPEED` (178): the cruise speed from the current waypoint on (air or ground
//!   speed, as the flight profile flies; a negative speed keeps the current one).
//!
//! ArduPilot missions ([`Autopilot::ArduPilot`]: WPL files, plans with `firmwareType` 3) are
//! read as ArduCopter flies them: altitude 0 is the current altitude, and a take-off climbs
//! where the vehicle is.
//!
//! Latitude and longitude both 0 mean "where the vehicle is", as ArduPilot reads them; a null
//! or NaN one, a null hold time and an AMSL altitude below home are refused naming the item.
//! - `NAV_LOITER_TURNS` (18): its turns of its radius around its position, as straight legs
//!   30 degrees of arc apart; `NAV_LOITER_TO_ALT` (31): to its position, then up or down to
//!   its altitude.
//! - Items that change nothing the energy model sees are flown through, each named in a
//!   warning: regions of interest, camera, gimbal, servo and relay items, and `CONDITION_YAW`
//!   (an autopilot turns while it flies on; the route keeps its headings).
//!
//! Altitude frames: relative to home (3, 6) as given; AMSL (0, 5) minus home's AMSL altitude
//! (home is on the ground); above terrain (10, 11) as relative, since our sites' ground is flat
//! at the datum (a real terrain model would be needed otherwise). Everything else, camera and
//! jumps, conditions other than the heading, unbounded loiters, splines and other frames, is
//! refused naming the item: it would change the flight in a way the route cannot say.

use super::{Mission, MissionError, MissionWaypoint, Source};

/// One mission item: its index in the file's list (for error messages), command, frame and
/// seven parameters (`NaN` where the file has `null`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MissionItem {
    pub index: usize,
    pub command: u16,
    pub frame: u8,
    pub params: [f64; 7],
}

/// Whose reading of the items applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Autopilot {
    /// ArduCopter: a QGC plan with `firmwareType` 3, and every WPL file (ArduPilot's format).
    /// A waypoint's or loiter's altitude 0 is the current altitude, and `NAV_TAKEOFF` climbs
    /// where the vehicle is (its position is ignored): ArduCopter's `ModeAuto::loc_from_cmd`
    /// ("use current altitude if not provided") and `do_takeoff` ("target altitude above
    /// current position") in `ArduCopter/mode_auto.cpp`.
    ArduPilot,
    /// PX4 (`firmwareType` 12): altitudes as given; a take-off with a position flies there.
    Px4,
    /// Any other firmware: as PX4.
    Other,
}

impl Autopilot {
    /// The altitude above home a return to launch flies home at, from `alt_m` at `distance_m`
    /// (horizontal) from home, with the autopilot's default parameters; never below `alt_m`
    /// (neither autopilot descends before it returns).
    /// - ArduCopter (`RTL_ALT` 15 m, `RTL_CLIMB_MIN` 0, `RTL_CONE_SLOPE` 3, at least 2 m;
    ///   ardupilot.org/copter/docs/rtl-mode.html): up to 15 m, limited near home to 3 times
    ///   the distance.
    /// - PX4 (`RTL_TYPE` 0, `RTL_RETURN_ALT` 60 m, `RTL_DESCEND_ALT` 30 m, `RTL_CONE_ANG`
    ///   45 degrees; docs.px4.io, Return Mode (Multicopter)): up to 60 m, limited near home by
    ///   the cone to the distance itself, but at least 30 m. Other firmware: as PX4.
    pub fn return_altitude_m(self, alt_m: f64, distance_m: f64) -> f64 {
        let minimum = match self {
            Self::ArduPilot => (3.0 * distance_m).clamp(2.0, 15.0),
            Self::Px4 | Self::Other => {
                let cone_m = distance_m / 45f64.to_radians().tan();
                cone_m.clamp(30.0, 60.0)
            }
        };
        alt_m.max(minimum)
    }

    /// How long a return to launch hovers above home before it lands: ArduCopter's
    /// `RTL_LOIT_TIME` (5 s), PX4's `RTL_LAND_DELAY` (0 s) after its descent, which the
    /// route's descent flies through.
    pub fn return_loiter_s(self) -> f64 {
        match self {
            Self::ArduPilot => 5.0,
            Self::Px4 | Self::Other => 0.0,
        }
    }

    /// The autopilot a QGC plan's `firmwareType` (MAV_AUTOPILOT) names.
    pub fn of_firmware_type(t: Option<u32>) -> Self {
        match t {
            Some(3) => Self::ArduPilot,
            Some(12) => Self::Px4,
            _ => Self::Other,
        }
    }
}

/// Home: where the route starts, on the ground; `amsl_m` for AMSL frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    pub lat_deg: f64,
    pub lon_deg: f64,
    pub amsl_m: f64,
}

const NAV_WAYPOINT: u16 = 16;
const NAV_LOITER_UNLIM: u16 = 17;
const NAV_LOITER_TURNS: u16 = 18;
const NAV_LOITER_TIME: u16 = 19;
const NAV_RETURN_TO_LAUNCH: u16 = 20;
const NAV_LAND: u16 = 21;
const NAV_TAKEOFF: u16 = 22;
const NAV_DELAY: u16 = 93;
const NAV_PAYLOAD_PLACE: u16 = 94;
const NAV_LOITER_TO_ALT: u16 = 31;
const CONDITION_YAW: u16 = 115;
const DO_CHANGE_SPEED: u16 = 178;
const DO_GRIPPER: u16 = 211;
const DO_WINCH: u16 = 42600;

/// Where a payload place's descent ends, m above home: the parcel (hanging about a metre
/// below the vehicle's centre) touches the ground.
pub const PAYLOAD_PLACE_HEIGHT_M: f64 = 1.0;

/// The MAVLink name of a command, for messages.
pub fn command_name(command: u16) -> &'static str {
    match command {
        16 => "NAV_WAYPOINT",
        17 => "NAV_LOITER_UNLIM",
        18 => "NAV_LOITER_TURNS",
        19 => "NAV_LOITER_TIME",
        20 => "NAV_RETURN_TO_LAUNCH",
        21 => "NAV_LAND",
        22 => "NAV_TAKEOFF",
        31 => "NAV_LOITER_TO_ALT",
        82 => "NAV_SPLINE_WAYPOINT",
        84 => "NAV_VTOL_TAKEOFF",
        85 => "NAV_VTOL_LAND",
        93 => "NAV_DELAY",
        94 => "NAV_PAYLOAD_PLACE",
        112 => "CONDITION_DELAY",
        113 => "CONDITION_CHANGE_ALT",
        114 => "CONDITION_DISTANCE",
        115 => "CONDITION_YAW",
        177 => "DO_JUMP",
        178 => "DO_CHANGE_SPEED",
        179 => "DO_SET_HOME",
        181 => "DO_SET_RELAY",
        182 => "DO_REPEAT_RELAY",
        183 => "DO_SET_SERVO",
        184 => "DO_REPEAT_SERVO",
        189 => "DO_LAND_START",
        195 => "DO_SET_ROI_LOCATION",
        197 => "DO_SET_ROI_NONE",
        201 => "DO_SET_ROI",
        202 => "DO_DIGICAM_CONFIGURE",
        203 => "DO_DIGICAM_CONTROL",
        205 => "DO_MOUNT_CONTROL",
        206 => "DO_SET_CAM_TRIGG_DIST",
        208 => "DO_PARACHUTE",
        211 => "DO_GRIPPER",
        530 => "SET_CAMERA_MODE",
        1000 => "DO_GIMBAL_MANAGER_PITCHYAW",
        1001 => "DO_GIMBAL_MANAGER_CONFIGURE",
        2000 => "IMAGE_START_CAPTURE",
        2001 => "IMAGE_STOP_CAPTURE",
        2500 => "VIDEO_START_CAPTURE",
        2501 => "VIDEO_STOP_CAPTURE",
        42600 => "DO_WINCH",
        _ => "unknown",
    }
}

/// Why a command is refused, for the ones a mission commonly holds.
fn refusal(command: u16) -> &'static str {
    match command {
        NAV_LOITER_UNLIM => "an unbounded loiter has no end to assess",
        82 => "spline paths are not modelled (give straight-leg waypoints)",
        112..=114 => "conditions are not modelled (the route would not say when it moves on)",
        177 | 189 => "jumps are not followed (the route would not say how often it repeats)",
        _ => "this command is not modelled",
    }
}

/// What an item that changes nothing the energy model sees is, for the warning that it was
/// flown through; `None` for the items that change the flight.
fn flown_through(command: u16) -> Option<&'static str> {
    match command {
        195 | 197 | 201 => Some(
            "a region of interest points the camera (and the heading, which the route does not follow)",
        ),
        202 | 203 | 206 | 530 | 2000 | 2001 | 2500 | 2501 => Some("camera control"),
        205 | 1000 | 1001 => Some("gimbal control"),
        183 | 184 => Some("a servo"),
        181 | 182 => Some("a relay"),
        CONDITION_YAW => Some(
            "a heading change, which an autopilot makes while it flies on (the route keeps its headings)",
        ),
        _ => None,
    }
}

/// Points per full turn of a loiter circle: 30 degrees apart, a turn the route flies through
/// (sharper than [`crate::vehicle`]'s 45 degrees would stop at each).
const LOITER_POINTS_PER_TURN: usize = 12;

/// Most turns of one `NAV_LOITER_TURNS` item.
const MAX_LOITER_TURNS: f64 = 100.0;

/// Builds the route of `items` flown from `home`, `default_speed_mps` from the start (a
/// file's own speed setting, if any).
pub fn route_of_items(
    items: &[MissionItem],
    home: Home,
    default_speed_mps: Option<f64>,
    autopilot: Autopilot,
) -> Result<Mission, MissionError> {
    let mut route = Route {
        points: vec![MissionWaypoint {
            lat_deg: home.lat_deg,
            lon_deg: home.lon_deg,
            alt_m: 0.0,
            hover_s: 0.0,
            speed_mps: default_speed_mps,
            ground_wait_s: None,
            release: false,
            from: Source::Home,
        }],
        home,
        autopilot,
        item: 0,
        landed: None,
        released: false,
        before_take_off: true,
        notes: Vec::new(),
    };
    let mut ended: Option<&MissionItem> = None;
    for item in items {
        if let Some(end) = ended {
            return Err(item_error(
                item,
                format!(
                    "follows the mission's end at item {} ({}); nothing after a return to launch is flown",
                    end.index,
                    command_name(end.command)
                ),
            ));
        }
        route.item = item.index;
        if route.apply(item)? {
            ended = Some(item);
        }
    }
    // A landing that nothing flies from is the mission's end, not a stop on the way.
    if let Some(last) = route.points.last_mut() {
        last.ground_wait_s = None;
    }
    Ok(Mission {
        waypoints: route.points,
        notes: route.notes,
        geofence: super::geofence::Geofence::default(),
        rally_points: Vec::new(),
    })
}

/// The route so far.
struct Route {
    points: Vec<MissionWaypoint>,
    home: Home,
    autopilot: Autopilot,
    /// Index of the item being applied.
    item: usize,
    /// The landing item the vehicle is on the ground after, until a take-off.
    landed: Option<(usize, u16)>,
    /// Whether a release came before.
    released: bool,
    /// Whether the vehicle is still on the ground at home, before its first take-off.
    before_take_off: bool,
    /// The items flown through, in words.
    notes: Vec<String>,
}

impl Route {
    fn here(&self) -> MissionWaypoint {
        *self.points.last().expect("the route starts at home")
    }

    fn go_to(&mut self, lat_deg: f64, lon_deg: f64, alt_m: f64, hover_s: f64) {
        self.points.push(MissionWaypoint {
            lat_deg,
            lon_deg,
            alt_m,
            hover_s,
            speed_mps: None,
            ground_wait_s: None,
            release: false,
            from: Source::Item(self.item),
        });
    }

    fn release(&mut self) {
        self.released = true;
        self.points
            .last_mut()
            .expect("the route starts at home")
            .release = true;
    }

    fn hover(&mut self, s: f64) {
        self.points
            .last_mut()
            .expect("the route starts at home")
            .hover_s += s;
    }

    /// Applies one item; `true` when the mission ends with it.
    fn apply(&mut self, item: &MissionItem) -> Result<bool, MissionError> {
        if let Some((index, command)) = self.landed {
            return self.apply_on_the_ground(item, index, command);
        }
        if self.before_take_off && matches!(item.command, NAV_WAYPOINT | NAV_LOITER_TIME) {
            self.climb_to_item(item)?;
        }
        if !matches!(
            item.command,
            NAV_DELAY | DO_CHANGE_SPEED | DO_GRIPPER | DO_WINCH
        ) {
            self.before_take_off = false;
        }
        self.apply_in_the_air(item)
    }

    /// A vertical climb from where the vehicle is on the ground to `item`'s altitude: a
    /// waypoint flown from the ground without a take-off (PX4 climbs so).
    fn climb_to_item(&mut self, item: &MissionItem) -> Result<(), MissionError> {
        let (.., alt) = self.position(item)?;
        let here = self.here();
        self.go_to(here.lat_deg, here.lon_deg, alt, 0.0);
        Ok(())
    }

    /// An item after a landing: a wait, a release, a speed change, or the take-off.
    fn apply_on_the_ground(
        &mut self,
        item: &MissionItem,
        landing: usize,
        command: u16,
    ) -> Result<bool, MissionError> {
        match item.command {
            NAV_TAKEOFF => {
                self.landed = None;
                self.apply_in_the_air(item)
            }
            NAV_DELAY => {
                let s = delay_s(item)?;
                let wait = self
                    .points
                    .last_mut()
                    .expect("the route starts at home")
                    .ground_wait_s
                    .get_or_insert(0.0);
                *wait += s;
                Ok(false)
            }
            NAV_WAYPOINT | NAV_LOITER_TIME => {
                self.landed = None;
                self.climb_to_item(item)?;
                self.apply_in_the_air(item)
            }
            DO_GRIPPER | DO_WINCH | DO_CHANGE_SPEED => self.apply_in_the_air(item),
            _ => Err(item_error(
                item,
                format!(
                    "follows the landing at item {landing} ({}) without a take-off: after a landing only a NAV_DELAY (the wait on the ground), a release, a NAV_TAKEOFF or a waypoint can come",
                    command_name(command)
                ),
            )),
        }
    }

    fn apply_in_the_air(&mut self, item: &MissionItem) -> Result<bool, MissionError> {
        let p = item.params;
        match item.command {
            NAV_TAKEOFF => {
                let (lat, lon, alt) = self.position(item)?;
                let here = self.here();
                self.go_to(here.lat_deg, here.lon_deg, alt, 0.0);
                let in_place = self.autopilot == Autopilot::ArduPilot;
                if !in_place && (lat, lon) != (here.lat_deg, here.lon_deg) {
                    self.go_to(lat, lon, alt, 0.0);
                }
            }
            NAV_WAYPOINT | NAV_LOITER_TIME => {
                let hold = duration(item, p[0])?;
                let (lat, lon, alt) = self.position(item)?;
                self.go_to(lat, lon, alt, hold);
            }
            NAV_DELAY => {
                let s = delay_s(item)?;
                self.hover(s);
            }
            NAV_LAND => {
                let (lat, lon, _) = self.position(item)?;
                let here = self.here();
                if (lat, lon) != (here.lat_deg, here.lon_deg) {
                    self.go_to(lat, lon, here.alt_m, 0.0);
                }
                self.go_to(lat, lon, 0.0, 0.0);
                self.points.last_mut().expect("pushed above").ground_wait_s = Some(0.0);
                self.landed = Some((item.index, item.command));
            }
            NAV_PAYLOAD_PLACE => {
                let (lat, lon, _) = self.position(item)?;
                let here = self.here();
                if (lat, lon) != (here.lat_deg, here.lon_deg) {
                    self.go_to(lat, lon, here.alt_m, 0.0);
                }
                self.go_to(lat, lon, PAYLOAD_PLACE_HEIGHT_M.min(here.alt_m), 0.0);
                self.release();
                self.go_to(lat, lon, here.alt_m, 0.0);
            }
            DO_GRIPPER => match p[1] {
                0.0 => self.release(),
                1.0 if !self.released => {} // closes on the payload carried
                1.0 => {
                    return Err(item_error(
                        item,
                        "grabs a payload (param2 = 1) after a release, and the file does not give its mass; give it as a waypoint's payload_kg",
                    ));
                }
                a => {
                    return Err(item_error(
                        item,
                        format!("action (param2) {a} is not 0 (release) or 1 (grab)"),
                    ));
                }
            },
            DO_WINCH => self.release(),
            NAV_LOITER_TURNS => self.loiter_turns(item)?,
            NAV_LOITER_TO_ALT => {
                let (lat, lon, alt) = self.position(item)?;
                let here = self.here();
                if (lat, lon) != (here.lat_deg, here.lon_deg) {
                    self.go_to(lat, lon, here.alt_m, 0.0);
                }
                self.go_to(lat, lon, alt, 0.0);
            }
            c if flown_through(c).is_some() => {
                self.notes.push(format!(
                    "items[{}]: command {c} ({}) flown through: {} changes nothing the energy model sees",
                    item.index,
                    command_name(c),
                    flown_through(c).unwrap_or_default()
                ));
            }
            NAV_RETURN_TO_LAUNCH => {
                self.return_to_launch();
                return Ok(true);
            }
            DO_CHANGE_SPEED => self.change_speed(item)?,
            c => {
                return Err(item_error(
                    item,
                    format!("is not supported: {}", refusal(c)),
                ));
            }
        }
        Ok(false)
    }

    /// `NAV_RETURN_TO_LAUNCH` as the autopilot's return mode flies it at its default
    /// parameters ([`Autopilot::return_altitude_m`]): up in place to the return altitude if
    /// lower, home at that altitude, ArduCopter's loiter there, then down to the ground.
    fn return_to_launch(&mut self) {
        let (home, here) = (self.home, self.here());
        let origin = crate::math::GeoOrigin {
            lat_deg: home.lat_deg,
            lon_deg: home.lon_deg,
            height_m: 0.0,
        };
        let offset = origin.to_enu(here.lat_deg, here.lon_deg, 0.0);
        let distance_m = crate::math::horizontal_norm(offset.x, offset.y);
        let alt_m = self.autopilot.return_altitude_m(here.alt_m, distance_m);
        if alt_m > here.alt_m {
            self.go_to(here.lat_deg, here.lon_deg, alt_m, 0.0);
        }
        let loiter_s = self.autopilot.return_loiter_s();
        self.go_to(home.lat_deg, home.lon_deg, alt_m, loiter_s);
        self.go_to(home.lat_deg, home.lon_deg, 0.0, 0.0);
    }

    /// `NAV_LOITER_TURNS`: `param1` turns of radius `param3` (m; negative counter-clockwise,
    /// as ArduCopter reads it) around its position at its altitude, entered at the circle's
    /// point nearest to where the vehicle is, flown as [`LOITER_POINTS_PER_TURN`] straight
    /// legs per turn.
    fn loiter_turns(&mut self, item: &MissionItem) -> Result<(), MissionError> {
        let [turns, _, radius_m, ..] = item.params;
        if !(turns.is_finite() && turns > 0.0 && turns <= MAX_LOITER_TURNS) {
            return Err(item_error(
                item,
                format!("turns (param1) {turns} must be in (0, {MAX_LOITER_TURNS}]"),
            ));
        }
        if !(radius_m.is_finite() && radius_m.abs() >= 1.0 && radius_m.abs() <= 10_000.0) {
            return Err(item_error(
                item,
                format!("radius (param3) {radius_m} m must be between 1 and 10000 m either way"),
            ));
        }
        let (lat, lon, alt) = self.position(item)?;
        let here = self.here();
        // A local tangent plane at the centre: east and north metres per degree.
        let m_per_deg_lat = 111_320.0;
        let m_per_deg_lon = m_per_deg_lat * lat.to_radians().cos().max(1e-6);
        let (de, dn) = (
            (here.lon_deg - lon) * m_per_deg_lon,
            (here.lat_deg - lat) * m_per_deg_lat,
        );
        let start = if de.hypot(dn) < 1e-6 {
            0.0
        } else {
            dn.atan2(de)
        };
        let sign = if radius_m < 0.0 { 1.0 } else { -1.0 }; // clockwise: decreasing angle
        let steps = (turns * LOITER_POINTS_PER_TURN as f64).ceil() as usize;
        let point = |k: usize| {
            let a = start + sign * std::f64::consts::TAU * turns * k as f64 / steps as f64;
            (
                lat + radius_m.abs() * a.sin() / m_per_deg_lat,
                lon + radius_m.abs() * a.cos() / m_per_deg_lon,
            )
        };
        for k in 0..=steps {
            let (la, lo) = point(k);
            self.go_to(la, lo, alt, 0.0);
        }
        Ok(())
    }

    fn change_speed(&mut self, item: &MissionItem) -> Result<(), MissionError> {
        let (kind, speed) = (item.params[0], item.params[1]);
        if kind == 2.0 || kind == 3.0 {
            return Err(item_error(
                item,
                "a climb or descent speed (param1 = 2 or 3) is not modelled: the flight profile sets those",
            ));
        }
        if !(kind.is_nan() || kind == 0.0 || kind == 1.0) {
            return Err(item_error(
                item,
                format!("speed type (param1) {kind} is not 0 (air speed) or 1 (ground speed)"),
            ));
        }
        if speed.is_nan() || speed < 0.0 {
            return Ok(()); // -1: no change
        }
        if !(speed > 0.0 && speed <= 30.0) {
            return Err(item_error(
                item,
                format!("speed (param2) {speed} m/s must be in (0, 30]"),
            ));
        }
        self.points
            .last_mut()
            .expect("the route starts at home")
            .speed_mps = Some(speed);
        Ok(())
    }

    /// Latitude, longitude and height above home of a positional item.
    fn position(&self, item: &MissionItem) -> Result<(f64, f64, f64), MissionError> {
        let [.., lat, lon, alt] = item.params;
        // ArduCopter: a waypoint's (or loiter's, or payload place's) altitude 0 is the
        // current one.
        let current = self.autopilot == Autopilot::ArduPilot
            && alt == 0.0
            && !matches!(item.command, NAV_TAKEOFF | NAV_LAND);
        let alt = if current {
            self.here().alt_m
                + if matches!(item.frame, 0 | 5) {
                    self.home.amsl_m
                } else {
                    0.0
                }
        } else {
            alt
        };
        let alt_m = match item.frame {
            3 | 6 | 10 | 11 => alt,
            0 | 5 => alt - self.home.amsl_m,
            f => {
                return Err(item_error(
                    item,
                    format!(
                        "frame {f} is not supported: give positions in a global frame (0 AMSL, 3 relative to home, 10 above terrain)"
                    ),
                ));
            }
        };
        if !alt_m.is_finite() {
            return Err(item_error(item, "has no altitude (param7)"));
        }
        if alt_m < 0.0 && matches!(item.frame, 0 | 5) {
            return Err(item_error(
                item,
                format!(
                    "altitude (param7) {alt} m is above mean sea level (frame {}), {:.1} m below home's {} m: the route would fly under the ground",
                    item.frame, -alt_m, self.home.amsl_m
                ),
            ));
        }
        let here = self.here();
        // Integer frames (5, 6, 11) carry degrees x 1e7 on the wire, but .plan and WPL files
        // write degrees in every frame.
        match (lat, lon) {
            (la, lo) if la.is_nan() || lo.is_nan() => Err(item_error(
                item,
                "has no latitude or longitude (param5, param6 null or NaN); give 0, 0 for where the vehicle is",
            )),
            (la, lo) if la == 0.0 && lo == 0.0 => Ok((here.lat_deg, here.lon_deg, alt_m)),
            (la, lo) if crate::math::is_wgs84(la, lo) => Ok((la, lo, alt_m)),
            (la, lo) => Err(item_error(
                item,
                format!("latitude {la} / longitude {lo} (param5, param6) are not WGS84 degrees"),
            )),
        }
    }
}

/// A `NAV_DELAY`'s seconds (`param1`).
fn delay_s(item: &MissionItem) -> Result<f64, MissionError> {
    if item.params[0] < 0.0 {
        return Err(item_error(
            item,
            "a delay until a time of day is not modelled; give the delay in seconds (param1)",
        ));
    }
    duration(item, item.params[0])
}

/// A hold or delay time, s.
fn duration(item: &MissionItem, s: f64) -> Result<f64, MissionError> {
    if s.is_nan() {
        return Err(item_error(
            item,
            "has no hold time (param1 null or NaN); give 0 for none",
        ));
    }
    if (0.0..=3600.0).contains(&s) {
        Ok(s)
    } else {
        Err(item_error(
            item,
            format!("hold time (param1) {s} s must be in [0, 3600]"),
        ))
    }
}

/// An error at `item`, naming its command.
pub fn item_error(item: &MissionItem, detail: impl std::fmt::Display) -> MissionError {
    MissionError {
        at: format!("items[{}]", item.index),
        detail: format!(
            "command {} ({}) {detail}",
            item.command,
            command_name(item.command)
        ),
    }
}
