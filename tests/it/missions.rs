//! Mission files written by others (tests/data/missions, sources and licences in its README)
//! parse to the routes they describe, and what cannot be flown as a route is refused naming
//! the item and its command.

use flightrisk::assess::dto::{AssessmentRequest, MissionDto, MissionFormatDto};
use flightrisk::assess::{AssessContext, assess};
use flightrisk::error::UseCaseError;
use flightrisk::mission::{MissionFormat, MissionSource, MissionWaypoint, Source, parse};
use flightrisk::site::SiteCatalog;
use serde_json::json;
use std::path::Path;

fn file(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/missions")
        .join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn route(name: &str) -> Vec<MissionWaypoint> {
    let format = MissionFormat::from_extension(Path::new(name)).unwrap();
    parse(format, MissionSource::Text(&file(name)))
        .unwrap_or_else(|e| panic!("{name}: {e}"))
        .waypoints
}

/// The warnings of a mission's items flown through.
fn notes(name: &str) -> Vec<String> {
    let format = MissionFormat::from_extension(Path::new(name)).unwrap();
    parse(format, MissionSource::Text(&file(name)))
        .unwrap()
        .notes
}

/// (lat, lon, height above home, hover s, speed from here m/s) of each route point.
fn points(route: &[MissionWaypoint]) -> Vec<(f64, f64, f64, f64, Option<f64>)> {
    route
        .iter()
        .map(|p| (p.lat_deg, p.lon_deg, p.alt_m, p.hover_s, p.speed_mps))
        .collect()
}

/// QGroundControl's square: take-off at home to 20 m (its position is home's: no extra leg),
/// four corners at 20 m relative to home, the multirotor speed (`hoverSpeed`) 5 m/s from home.
#[test]
fn the_qgc_square_plan_is_its_four_corners_at_20_m() {
    let r = route("qgc-simple-square.plan");
    let home = (47.397742, 8.545594);
    assert_eq!(
        points(&r),
        vec![
            (home.0, home.1, 0.0, 0.0, Some(5.0)),
            (home.0, home.1, 20.0, 0.0, None),
            (47.398742, 8.546594, 20.0, 0.0, None),
            (47.398742, 8.544594, 20.0, 0.0, None),
            (47.396742, 8.544594, 20.0, 0.0, None),
            (47.396742, 8.546594, 20.0, 0.0, None),
        ]
    );
    assert_eq!(r[0].from, Source::Home);
    assert_eq!(r[2].from, Source::Item(1));
}

/// ArduPilot's DO_CHANGE_SPEED test: each speed change holds from the waypoint before it (air
/// speed 4, then ground speeds 15, 10, 16 m/s), and return-to-launch comes home at the current
/// 20 m (above ArduCopter's 15 m RTL_ALT), loiters 5 s over home and lands. Heights are relative
/// to home (frame 3).
#[test]
fn ardupilot_speed_changes_hold_from_their_waypoint() {
    let r = route("ardupilot-do-change-speed.txt");
    let home = (-35.3632620, 149.1652370);
    assert_eq!(
        points(&r),
        vec![
            (home.0, home.1, 0.0, 0.0, None),
            (home.0, home.1, 20.0, 0.0, Some(4.0)),
            (-35.362656, 149.165072, 20.0, 0.0, Some(15.0)),
            (-35.360174, 149.167908, 14.0, 0.0, Some(10.0)),
            (-35.363296, 149.169244, 18.0, 0.0, Some(16.0)),
            (-35.364115, 149.165747, 20.0, 0.0, None),
            (home.0, home.1, 20.0, 5.0, None),
            (home.0, home.1, 0.0, 0.0, None),
        ]
    );
    assert_eq!(r[2].from, Source::Item(3));
    assert_eq!(r[7].from, Source::Item(10));
}

/// ArduPilot's NAV_DELAY test: the take-off climbs over home (ArduCopter ignores a take-off's
/// position), a waypoint, the 60 s delay hovers at it, then home.
#[test]
fn ardupilot_nav_delay_hovers_at_the_waypoint() {
    let r = route("ardupilot-nav-delay.txt");
    let home = (-35.363262, 149.165237);
    assert_eq!(
        points(&r),
        vec![
            (home.0, home.1, 0.0, 0.0, None),
            (home.0, home.1, 20.0, 0.0, None),
            (-35.362881, 149.165222, 20.0, 60.0, None),
            // ArduCopter's return: at 20 m (above RTL_ALT's 15), 5 s over home (RTL_LOIT_TIME).
            (home.0, home.1, 20.0, 5.0, None),
            (home.0, home.1, 0.0, 0.0, None),
        ]
    );
}

/// Real files with camera, gimbal, region-of-interest and heading items fly their routes, each
/// such item named in a warning, never dropped in silence.
#[test]
fn real_missions_fly_through_items_that_change_no_energy_and_name_them() {
    for (name, first) in [
        (
            "mavsdk-qgroundcontrol-sample.plan",
            "items[2]: command 205 (DO_MOUNT_CONTROL) flown through: gimbal control",
        ),
        (
            "ardupilot-chiai.txt",
            "items[3]: command 115 (CONDITION_YAW) flown through: a heading change",
        ),
    ] {
        let n = notes(name);
        assert!(n[0].starts_with(first), "{name}: {n:?}");
        assert!(route(name).len() > 3, "{name}");
    }
    assert_eq!(
        notes("mavsdk-qgroundcontrol-sample.plan").len(),
        3,
        "205, 2000, 2001"
    );
    // ArduPilot's SITL plan flies its region of interest (items[4]) through, but its next
    // waypoint has no altitude: refused there, naming it.
    let e = parse(
        MissionFormat::QgcPlan,
        MissionSource::Text(&file("qgc-ardupilot-sitl-arducopter.plan")),
    )
    .unwrap_err();
    assert_eq!(e.at, "items[5]", "{e}");
    assert!(e.detail.contains("has no altitude (param7)"), "{e}");
}

/// NAV_LOITER_TURNS: its turns as straight legs 30 degrees of arc apart on its radius around
/// its position (entered nearest to where the vehicle is, clockwise for a positive radius);
/// NAV_LOITER_TO_ALT: there, then to its altitude; a survey's expanded items are flown.
#[test]
fn loiters_and_surveys_become_legs() {
    let take_off = json!([22, 3, [0, 0, 0, null, 0, 0, 25]]);
    let r = parse_plan(&plan(json!([
        take_off,
        [18, 3, [2, 0, 50, 0, 40.001, -80.0, 30]],
        [31, 3, [0, 0, 0, 0, 40.002, -80.0, 60]]
    ])))
    .unwrap();
    let circle = &r[2..2 + 25];
    let (m_lat, m_lon) = (111_320.0, 111_320.0 * 40.001f64.to_radians().cos());
    let mut swept = 0.0;
    let mut last: Option<f64> = None;
    for p in circle {
        let (e, n) = ((p.lon_deg + 80.0) * m_lon, (p.lat_deg - 40.001) * m_lat);
        assert!((e.hypot(n) - 50.0).abs() < 1e-6, "{p:?} off the circle");
        assert_eq!(p.alt_m, 30.0);
        let a = n.atan2(e);
        if let Some(b) = last {
            let d = (a - b + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            assert!(
                (d + 30f64.to_radians()).abs() < 1e-9,
                "{d} rad: clockwise, 30 deg"
            );
            swept += d;
        }
        last = Some(a);
    }
    assert!(
        (swept + 4.0 * std::f64::consts::PI).abs() < 1e-9,
        "two turns"
    );
    // Entered at the point nearest home, due south of the centre.
    assert!((circle[0].lat_deg - (40.001 - 50.0 / m_lat)).abs() < 1e-9);
    let tail: Vec<(f64, f64)> = r[27..].iter().map(|p| (p.lat_deg, p.alt_m)).collect();
    assert_eq!(tail, vec![(40.002, 25.0 + 5.0), (40.002, 60.0)]);
    // A survey as QGroundControl saves it: its transects' simple items in
    // TransectStyleComplexItem.Items.
    let wp = |lat: f64| {
        json!({"type": "SimpleItem", "command": 16, "frame": 3,
        "params": [0, 0, 0, null, lat, -80.0, 40], "autoContinue": true, "doJumpId": 2})
    };
    let survey = json!({"type": "ComplexItem", "complexItemType": "survey", "version": 5,
        "polygon": [[40.0, -80.0], [40.001, -80.0], [40.001, -80.001]],
        "TransectStyleComplexItem": {"Items": [wp(40.0005), wp(40.0007),
            {"type": "SimpleItem", "command": 206, "frame": 2, "params": [25, 0, 1, 0, 0, 0, 0],
             "autoContinue": true, "doJumpId": 3}]}});
    let m = parse(
        MissionFormat::QgcPlan,
        MissionSource::Json(&plan(json!([take_off, survey]))),
    )
    .unwrap();
    let lats: Vec<f64> = m.waypoints[2..].iter().map(|p| p.lat_deg).collect();
    assert_eq!(lats, vec![40.0005, 40.0007]);
    assert!(m.waypoints[2..].iter().all(|p| p.from == Source::Item(1)));
    assert!(
        m.notes[0].starts_with("items[1]: command 206 (DO_SET_CAM_TRIGG_DIST) flown through"),
        "{:?}",
        m.notes
    );
}

/// A plan of the given items (MAVLink `[command, frame, params]`) from a home at 300 m AMSL.
fn plan(items: serde_json::Value) -> serde_json::Value {
    let items: Vec<serde_json::Value> = items
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            if i.get("type").is_some() {
                i.clone()
            } else {
                json!({"type": "SimpleItem", "command": i[0], "frame": i[1], "params": i[2],
                       "autoContinue": true, "doJumpId": 1})
            }
        })
        .collect();
    json!({"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
           "mission": {"version": 2, "items": items, "hoverSpeed": 6, "vehicleType": 2,
                       "plannedHomePosition": [40.0, -80.0, 300.0]}})
}

fn parse_plan(
    p: &serde_json::Value,
) -> Result<Vec<MissionWaypoint>, flightrisk::mission::MissionError> {
    parse(MissionFormat::QgcPlan, MissionSource::Json(p)).map(|m| m.waypoints)
}

/// Frames: AMSL heights lose home's altitude, terrain heights count above the flat ground,
/// local frames are refused; a landing at a position flies there first; loiter time hovers.
#[test]
fn frames_and_landings_become_heights_above_home() {
    let p = plan(json!([
        [22, 3, [0, 0, 0, null, 0, 0, 25]],
        [16, 0, [5, 0, 0, null, 40.001, -80.0, 340]],
        [19, 10, [12, 0, 0, 0, 40.001, -80.001, 30]],
        [178, 2, [1, -1, -1, 0, 0, 0, 0]],
        [21, 3, [0, 0, 0, null, 40.0, -80.001, 0]]
    ]));
    let r = parse_plan(&p).unwrap();
    assert_eq!(
        points(&r),
        vec![
            (40.0, -80.0, 0.0, 0.0, Some(6.0)),
            (40.0, -80.0, 25.0, 0.0, None),
            (40.001, -80.0, 40.0, 5.0, None),
            (40.001, -80.001, 30.0, 12.0, None),
            (40.0, -80.001, 30.0, 0.0, None),
            (40.0, -80.001, 0.0, 0.0, None),
        ]
    );
}

/// (height above home, landing's wait, release) of each route point.
fn stops(route: &[MissionWaypoint]) -> Vec<(f64, Option<f64>, bool)> {
    route
        .iter()
        .map(|p| (p.alt_m, p.ground_wait_s, p.release))
        .collect()
}

/// PX4's package delivery test plan: a waypoint at 5 m, a landing, the gripper's release, and
/// a waypoint at 10 m without a take-off. From home on the ground the first waypoint is a
/// vertical climb to its 5 m, then the leg; the landing is a stop on the way (wait 0) where the
/// parcel is released; the vehicle climbs from it vertically to 10 m, then flies on.
#[test]
fn px4s_delivery_plan_lands_releases_and_flies_on() {
    let r = route("px4-triangle-gripper-package-delivery.plan");
    let home = (47.398538996176875, 8.54554255);
    let (land_lat, land_lon) = (47.39775272773859, 8.545153480649049);
    assert_eq!(
        stops(&r),
        vec![
            (0.0, None, false),
            (5.0, None, false),
            (5.0, None, false),
            (5.0, None, false),
            (0.0, Some(0.0), true),
            (10.0, None, false),
            (10.0, None, false),
        ]
    );
    assert_eq!((r[1].lat_deg, r[1].lon_deg), home);
    for p in &r[3..=5] {
        assert_eq!((p.lat_deg, p.lon_deg), (land_lat, land_lon));
    }
    assert_eq!(
        (r[6].lat_deg, r[6].lon_deg),
        (47.39757902988248, 8.545586262687607)
    );
    assert_eq!(r[4].from, Source::Item(1));
    assert_eq!(r[5].from, Source::Item(3));
}

/// ArduCopter's payload place (NAV_PAYLOAD_PLACE): the take-off climbs over home, a waypoint,
/// then to the place at the altitude it came at, down to a metre above home, the release
/// there, back up, on to the landing.
#[test]
fn ardupilots_payload_place_descends_releases_and_climbs_back() {
    let r = route("ardupilot-payload-place.txt");
    assert_eq!(
        stops(&r),
        vec![
            (0.0, None, false),
            (20.0, None, false),
            (20.0, None, false),
            (20.0, None, false),
            (1.0, None, true),
            (20.0, None, false),
            (20.0, None, false),
            (20.0, None, false),
            (0.0, None, false),
        ]
    );
    for p in &r[3..=5] {
        assert_eq!((p.lat_deg, p.lon_deg), (-35.363106, 149.165436));
    }
    // ArduPilot's gripper test: take-off to 5 m, a grab (closing on the payload carried), a
    // release, and the final landing (a landing nothing follows is the end, not a stop).
    let g = route("ardupilot-gripper-mission.txt");
    assert_eq!(
        stops(&g),
        vec![(0.0, None, false), (5.0, None, true), (0.0, None, false)]
    );
}

/// On the ground after a landing: a delay is the wait, a take-off climbs, other flying items
/// are refused naming the landing; a grab after a release has no mass to carry.
#[test]
fn a_landing_on_the_way_waits_and_takes_off_again() {
    let take_off = json!([22, 3, [0, 0, 0, null, 0, 0, 25]]);
    let p = plan(json!([
        take_off,
        [16, 3, [0, 0, 0, null, 40.001, -80.0, 25]],
        [21, 3, [0, 0, 0, null, 0, 0, 0]],
        [93, 2, [30, -1, -1, -1, 0, 0, 0]],
        [211, 2, [1, 0, 0, 0, 0, 0, 0]],
        [93, 2, [15, -1, -1, -1, 0, 0, 0]],
        [22, 3, [0, 0, 0, null, 0, 0, 30]],
        [20, 2, [0, 0, 0, 0, 0, 0, 0]]
    ]));
    let r = parse_plan(&p).unwrap();
    assert_eq!(
        stops(&r),
        vec![
            (0.0, None, false),
            (25.0, None, false),
            (25.0, None, false),
            (0.0, Some(45.0), true),
            (30.0, None, false),
            // PX4's return: up to 60 m in place (111 m from home, outside its 45 degree
            // cone), home at 60 m, down.
            (60.0, None, false),
            (60.0, None, false),
            (0.0, None, false),
        ]
    );
    for (item, says) in [
        (json!([19, 3, [5, 0, 0, 0, 40.002, -80.0, 10]]), None),
        (
            json!([20, 2, [0, 0, 0, 0, 0, 0, 0]]),
            Some("follows the landing at item 2 (NAV_LAND) without a take-off"),
        ),
        (
            json!([201, 2, [0, 0, 0, 0, 0, 0, 0]]),
            Some("follows the landing at item 2"),
        ),
    ] {
        let p = plan(json!([
            take_off,
            [16, 3, [0, 0, 0, null, 40.001, -80.0, 25]],
            [21, 3, [0, 0, 0, null, 0, 0, 0]],
            item
        ]));
        match (parse_plan(&p), says) {
            (Ok(r), None) => {
                // Up from the landing to the item's 10 m, then to it.
                assert_eq!((r[4].lat_deg, r[4].alt_m), (40.001, 10.0), "{item}");
                assert_eq!(
                    (r[5].lat_deg, r[5].alt_m, r[5].hover_s),
                    (40.002, 10.0, 5.0)
                );
            }
            (Err(e), Some(says)) => {
                assert_eq!(e.at, "items[3]", "{item}: {e}");
                assert!(e.detail.contains(says), "{item}: {e}");
            }
            (r, _) => panic!("{item}: {r:?}"),
        }
    }
    let regrab = plan(json!([
        take_off,
        [211, 2, [1, 0, 0, 0, 0, 0, 0]],
        [211, 2, [1, 1, 0, 0, 0, 0, 0]]
    ]));
    let e = parse_plan(&regrab).unwrap_err();
    assert_eq!(e.at, "items[2]");
    assert!(e.detail.contains("after a release"), "{e}");
}

/// Every kind of item the route cannot say is refused naming its index and command (or what
/// is wrong with the file).
#[test]
fn unsupported_items_are_refused_by_index_and_command() {
    let take_off = json!([22, 3, [0, 0, 0, null, 0, 0, 25]]);
    let cases = [
        (
            json!([17, 3, [0, 0, 0, 0, 40.001, -80.0, 30]]),
            "command 17 (NAV_LOITER_UNLIM)",
        ),
        (
            json!([18, 3, [2, 0, 0, 0, 40.001, -80.0, 30]]),
            "command 18 (NAV_LOITER_TURNS)",
        ),
        (
            json!([82, 3, [0, 0, 0, 0, 40.001, -80.0, 30]]),
            "command 82 (NAV_SPLINE_WAYPOINT)",
        ),
        (
            json!([177, 2, [1, 3, 0, 0, 0, 0, 0]]),
            "command 177 (DO_JUMP) is not supported: jumps",
        ),
        (
            json!([112, 2, [5, 0, 0, 0, 0, 0, 0]]),
            "command 112 (CONDITION_DELAY)",
        ),
        (
            json!([4242, 2, [0, 0, 0, 0, 0, 0, 0]]),
            "command 4242 (unknown)",
        ),
        (
            json!([16, 1, [0, 0, 0, 0, 10.0, 5.0, 30]]),
            "frame 1 is not supported",
        ),
        (
            json!([16, 3, [0, 0, 0, 0, 40.001, -80.0, null]]),
            "has no altitude",
        ),
        (
            json!([16, 3, [-5, 0, 0, 0, 40.001, -80.0, 30]]),
            "hold time (param1) -5 s",
        ),
        (
            json!([16, 3, [0, 0, 0, 0, 95.0, -80.0, 30]]),
            "not WGS84 degrees",
        ),
        (
            json!([93, 2, [-1, 12, 30, 0, 0, 0, 0]]),
            "a delay until a time of day",
        ),
        (
            json!([178, 2, [2, 3, -1, 0, 0, 0, 0]]),
            "a climb or descent speed",
        ),
        (
            json!([178, 2, [1, 45, -1, 0, 0, 0, 0]]),
            "speed (param2) 45 m/s",
        ),
        (
            json!({"type": "ComplexItem", "complexItemType": "survey", "polygon": []}),
            "complex item 'survey' carries no expanded items",
        ),
        // No silent "current position", no silent 0 s, no silent flight under the ground.
        (
            json!([16, 3, [0, 0, 0, null, null, null, 30]]),
            "has no latitude or longitude (param5, param6 null or NaN)",
        ),
        (
            json!([16, 3, [null, 0, 0, null, 40.001, -80.0, 30]]),
            "has no hold time (param1 null or NaN)",
        ),
        (
            json!([16, 0, [0, 0, 0, null, 40.001, -80.0, 250]]),
            "above mean sea level (frame 0), 50.0 m below home's 300 m",
        ),
    ];
    for (item, says) in cases {
        let p = plan(json!([take_off, item]));
        let e = parse_plan(&p).expect_err(&item.to_string());
        assert_eq!(e.at, "items[1]", "{item}: {e}");
        assert!(e.detail.contains(says), "{item}: {e}");
    }
    // Nothing is flown after a landing.
    let after = plan(json!([
        take_off,
        [20, 2, [0, 0, 0, 0, 0, 0, 0]],
        [16, 3, [0, 0, 0, 0, 40.001, -80.0, 30]]
    ]));
    let e = parse_plan(&after).unwrap_err();
    assert_eq!(e.at, "items[2]");
    assert!(
        e.detail.contains("follows the mission's end at item 1"),
        "{e}"
    );
    // Whole-file problems.
    for (bad, says) in [
        (
            json!({"fileType": "Plan", "mission": {"version": 1, "items": [], "plannedHomePosition": [40, -80, 0]}}),
            "mission version 1",
        ),
        (
            json!({"fileType": "Plan", "mission": {"version": 2, "items": [], "vehicleType": 1, "plannedHomePosition": [40, -80, 0]}}),
            "vehicleType 1 is not a multirotor",
        ),
        (
            json!({"fileType": "GeoFence", "mission": {"version": 2, "items": [], "plannedHomePosition": [40, -80, 0]}}),
            "fileType is 'GeoFence'",
        ),
        // Shapes serde refuses, in plain words: no Rust type names.
        (
            json!({"fileType": "Plan", "mission": [2, []]}),
            "expected an object",
        ),
        (
            json!({"fileType": "Plan", "mission": {"version": 2, "items": [{"type": "SimpleItem", "command": 70000, "frame": 3, "params": [0, 0, 0, 0, 40, -80, 30]}], "plannedHomePosition": [40, -80, 0]}}),
            "expected a whole number from 0 to 65535",
        ),
    ] {
        let e = parse_plan(&bad).unwrap_err().to_string();
        assert!(e.contains(says), "{bad}: {e}");
        for rust in ["struct ", "u16", "u8", "u32", "f64", "PlanFile"] {
            assert!(!e.contains(rust), "{bad}: {e}");
        }
    }
    for (text, says) in [
        (
            "QGC WPL 100\n",
            "the first line is 'QGC WPL 100', not 'QGC WPL 110'",
        ),
        ("\n\n", "the file is empty"),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-80\t300\t1\n1\t0\t3\t16\t0\t0\t0\t0\tnan\tnan\t30\t1\n",
            "items[1]: command 16 (NAV_WAYPOINT) has no latitude or longitude",
        ),
        ("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\n", "has 7 fields"),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-80\t300\t1\n2\t0\t3\t16\t0\t0\t0\t0\t40\t-80\t30\t1\n",
            "sequence number 2 out of order",
        ),
        (
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-80\t300\t1\n1\t0\t3\t16\tx\t0\t0\t0\t40\t-80\t30\t1\n",
            "param1 'x' is not a number",
        ),
    ] {
        let e = parse(MissionFormat::QgcWpl, MissionSource::Text(text)).unwrap_err();
        assert!(e.to_string().contains(says), "{text:?}: {e}");
        assert!(!e.to_string().contains("Some("), "{text:?}: {e}");
    }
    let null_island = json!({"fileType": "Plan", "mission": {"version": 2, "items": [],
        "plannedHomePosition": [0, 0, 0]}});
    let e = parse_plan(&null_island).unwrap_err();
    assert_eq!(e.at, "plannedHomePosition");
    assert!(e.detail.contains("null island"), "{e}");
}

/// A WPL line starting with `#` is a comment, as ArduPilot, pymavlink and MAVSDK read it: the
/// real NAV_DELAY mission with comments around and between its items parses to the same route.
#[test]
fn wpl_comment_lines_are_skipped() {
    let plain = file("ardupilot-nav-delay.txt");
    let mut lines: Vec<&str> = plain.lines().collect();
    lines.insert(2, "# a comment between items");
    lines.insert(1, "#comment right after the header");
    let commented = format!("# written by hand\n{}\n", lines.join("\n"));
    let with = parse(MissionFormat::QgcWpl, MissionSource::Text(&commented))
        .unwrap()
        .waypoints;
    assert_eq!(points(&with), points(&route("ardupilot-nav-delay.txt")));
}

/// A mission's point limit counts its items, whatever points its take-offs and landings add;
/// a file beyond what is read at all is refused as it is read; a leg left at 0 m above home is
/// refused naming its item.
#[test]
fn a_mission_is_limited_by_its_items_and_its_legs_fly_above_the_ground() {
    let wpl = |waypoints: usize| {
        let mut t = String::from("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-80\t300\t1\n");
        t.push_str("1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t20\t1\n");
        for k in 0..waypoints {
            let lat = 40.0 + 1e-5 * (k % 2) as f64;
            t.push_str(&format!(
                "{}\t0\t3\t16\t0\t0\t0\t0\t{lat}\t-80\t20\t1\n",
                k + 2
            ));
        }
        t.push_str(&format!(
            "{}\t0\t3\t20\t0\t0\t0\t0\t0\t0\t0\t1\n",
            waypoints + 2
        ));
        t
    };
    let validate = |content: String| {
        let req: AssessmentRequest = serde_json::from_value(json!({"routes": [{
            "mission": {"format": "qgc_wpl", "content": content}, "runs": 1
        }]}))
        .unwrap();
        let ctx = context();
        flightrisk::assess::validate_route(&req.routes[0], 0, &ctx)
    };
    // 997 waypoints, a take-off, a return and home: 1000 items, 1001 route points.
    assert!(validate(wpl(997)).is_ok());
    let errors = validate(wpl(998)).unwrap_err();
    assert_eq!(errors[0].field, "routes[0].mission");
    assert_eq!(errors[0].detail, "1001 items; at most 1000 are accepted");
    // A file past what is read at all is refused as it is read (its items never built).
    let errors = validate(wpl(flightrisk::mission::MAX_ITEMS)).unwrap_err();
    assert_eq!(errors[0].field, "routes[0].mission");
    assert_eq!(
        errors[0].detail,
        "more than 10000 items; a file this size is not read"
    );
    // A waypoint at 1 m after the take-off: the leg to it runs along the ground.
    let low = |alt: &str| {
        format!(
            "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t40\t-80\t300\t1\n\
             1\t0\t3\t22\t0\t0\t0\t0\t0\t0\t20\t1\n\
             2\t0\t3\t16\t0\t0\t0\t0\t40.0002\t-80\t{alt}\t1\n\
             3\t0\t3\t21\t0\t0\t0\t0\t0\t0\t0\t1\n"
        )
    };
    let errors = validate(low("1")).unwrap_err();
    assert_eq!(errors[0].field, "routes[0].mission.items[2]", "{errors:?}");
    assert!(
        errors[0]
            .detail
            .contains("flies 22 m across at 1.0 m above home"),
        "{errors:?}"
    );
    // At 0 m ArduCopter holds the current altitude: the leg flies at the take-off's 20 m.
    let v = validate(low("0")).unwrap();
    let z: Vec<f64> = v.scenario.route.points_m().iter().map(|p| p.z).collect();
    assert_eq!(z, vec![0.0, 20.0, 20.0, 0.0]);
}

/// A mission file is read only up to its budget: a plan of 300,000 items (37 MB, once built in
/// full, 818 MB, before its items were counted) is refused as it is read, as text and inline
/// in a request (the request's own parse stops there, naming the field), and so is a GeoJSON
/// line; a plan of 9,000 items, far past the default waypoint limit, still reads.
#[test]
fn a_mission_file_is_read_only_up_to_its_budget() {
    use flightrisk::json_budget::MAX_MISSION_VALUES;
    let plan_of = |n: usize| {
        let takeoff = r#"{"type":"SimpleItem","command":22,"frame":3,"params":[0,0,0,null,40,-80,20],"autoContinue":true,"doJumpId":1}"#;
        let waypoint = |k: usize| {
            let lat = 40.0 + 1e-4 * (k % 2) as f64;
            format!(
                r#"{{"type":"SimpleItem","command":16,"frame":3,"params":[0,0,0,null,{lat},-80.0,20],"autoContinue":true,"doJumpId":1}}"#
            )
        };
        let items = std::iter::once(takeoff.to_string())
            .chain((1..n).map(waypoint))
            .collect::<Vec<_>>()
            .join(",");
        format!(
            r#"{{"fileType":"Plan","version":1,"mission":{{"version":2,"items":[{items}],"plannedHomePosition":[40,-80,300]}}}}"#
        )
    };
    let budget = format!("more than {MAX_MISSION_VALUES} JSON values");
    let read = parse(MissionFormat::QgcPlan, MissionSource::Text(&plan_of(9_000))).unwrap();
    assert!(
        read.waypoints.len() > 9_000,
        "every item: {}",
        read.waypoints.len()
    );
    let huge = plan_of(300_000);
    let e = parse(MissionFormat::QgcPlan, MissionSource::Text(&huge)).unwrap_err();
    assert!(e.detail.contains(&budget), "{e}");

    let body = format!(
        r#"{{"routes": [{{"runs": 1, "mission": {{"format": "qgc_plan", "content": {huge}}}}}]}}"#
    );
    let e = flightrisk::strict_json::parse::<AssessmentRequest>(body.as_bytes()).unwrap_err();
    assert!(e.field.starts_with("routes[0].mission.content"), "{e}");
    assert!(e.detail.contains(&budget), "{e}");

    let line: Vec<[f64; 3]> = (0..MAX_MISSION_VALUES / 4 + 1)
        .map(|k| [-80.0, 40.0 + 1e-6 * k as f64, 20.0])
        .collect();
    let geojson = json!({"type": "LineString", "coordinates": line}).to_string();
    let e = parse(MissionFormat::GeoJson, MissionSource::Text(&geojson)).unwrap_err();
    assert!(e.detail.contains(&budget), "{e}");
}

/// ArduCopter's reading (a WPL file, or a plan with `firmwareType` 3): altitude 0 is the
/// current altitude (`ModeAuto::loc_from_cmd`), in a relative and in an AMSL frame, and a
/// take-off climbs in place (`do_takeoff`); PX4's plan (`firmwareType` 12) flies altitudes as
/// given and a take-off to its position.
#[test]
fn ardupilot_reads_altitude_0_as_the_current_one_and_takes_off_in_place() {
    let items = |firmware: u32| {
        let mut p = plan(json!([
            [22, 3, [0, 0, 0, null, 40.0005, -80.0, 25]],
            [16, 3, [0, 0, 0, null, 40.001, -80.0, 0]],
            [16, 0, [0, 0, 0, null, 40.002, -80.0, 0]],
            [16, 3, [0, 0, 0, null, 40.003, -80.0, 40]]
        ]));
        p["mission"]["firmwareType"] = json!(firmware);
        parse_plan(&p)
    };
    let ardupilot: Vec<(f64, f64)> = items(3)
        .unwrap()
        .iter()
        .map(|p| (p.lat_deg, p.alt_m))
        .collect();
    assert_eq!(
        ardupilot,
        vec![
            (40.0, 0.0),
            (40.0, 25.0),
            (40.001, 25.0),
            (40.002, 25.0),
            (40.003, 40.0)
        ]
    );
    // PX4 reads the same plan literally: an AMSL altitude of 0 lies under home's 300 m, refused
    // naming the item.
    let e = items(12).unwrap_err();
    assert_eq!(e.at, "items[2]", "{e}");
    assert!(e.detail.contains("below home's 300 m"), "{e}");
}

/// GeoJSON: a Feature's LineString with heights, per-position speeds and hovers, AMSL heights
/// made relative to the first position; bad forms name their place.
#[test]
fn a_geojson_line_is_a_route() {
    let line = json!({"type": "Feature",
        "geometry": {"type": "LineString", "coordinates": [
            [-80.0, 40.0, 250.0], [-80.0, 40.0, 280.0], [-80.0, 40.002, 280.0], [-80.0, 40.002, 250.0]]},
        "properties": {"altitude_reference": "amsl", "speed_mps": [null, 8.0, null, null],
                       "hover_s": [0, 0, 15, 0]}});
    let r = parse(MissionFormat::GeoJson, MissionSource::Json(&line))
        .unwrap()
        .waypoints;
    assert_eq!(
        points(&r),
        vec![
            (40.0, -80.0, 0.0, 0.0, None),
            (40.0, -80.0, 30.0, 0.0, Some(8.0)),
            (40.002, -80.0, 30.0, 15.0, None),
            (40.002, -80.0, 0.0, 0.0, None),
        ]
    );
    assert_eq!(r[3].from, Source::Coordinate(3));
    let text = line.to_string();
    assert_eq!(
        parse(MissionFormat::GeoJson, MissionSource::Text(&text))
            .unwrap()
            .waypoints,
        r
    );
    for (bad, at, says) in [
        (
            json!({"type": "Point", "coordinates": [-80.0, 40.0, 10.0]}),
            "geometry",
            "a Point",
        ),
        (
            json!({"type": "LineString", "coordinates": [[-80.0, 40.0], [-80.0, 40.001]]}),
            "coordinates[0]",
            "has 2 values",
        ),
        (
            json!({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-80.0, 40.0, 0.0], [-80.0, 40.001, 10.0]]},
                "properties": {"hover_s": [1, 2, 3]}}),
            "properties.hover_s",
            "has 3 values for 2 positions",
        ),
        (
            json!({"type": "Feature", "geometry": {"type": "LineString", "coordinates": [[-80.0, 40.0, 0.0], [-80.0, 40.001, 10.0]]},
                "properties": {"altitude_reference": "ellipsoid"}}),
            "properties.altitude_reference",
            "not \"take-off\" or \"amsl\"",
        ),
        (
            json!({"type": "FeatureCollection", "features": []}),
            "",
            "of 0 features",
        ),
    ] {
        let e = parse(MissionFormat::GeoJson, MissionSource::Json(&bad)).unwrap_err();
        assert_eq!(e.at, at, "{bad}: {e}");
        assert!(e.detail.contains(says), "{bad}: {e}");
    }
}

fn context() -> AssessContext {
    crate::common::context("liu.json", SiteCatalog::default())
}

/// A real mission assessed end to end: the ArduPilot speed-change mission in still air flies
/// its legs at their speeds (its route length is the sum of its legs'), and a refused item is
/// a field error naming `routes[0].mission.items[k]`.
#[test]
fn a_real_mission_is_assessed_and_a_refused_one_names_its_item() {
    let ctx = context();
    let request = |format: &str, name: &str| -> AssessmentRequest {
        serde_json::from_value(json!({"routes": [{
            "mission": {"format": format, "content": file(name)},
            "runs": 8, "seed": 1
        }]}))
        .unwrap()
    };
    let out = assess(
        &request("qgc_wpl", "ardupilot-do-change-speed.txt"),
        &ctx,
        &|_, _| {},
    )
    .unwrap();
    let r = &out.routes[0];
    assert_eq!(r.failed_runs, 0, "{:?}", r.failures);
    // The route's length is its legs' (great-circle distances on a 6371 km sphere, within
    // 0.5 % of the WGS84 frame's, and the heights).
    let pts = route("ardupilot-do-change-speed.txt");
    let expected: f64 = pts
        .windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (p1, p2) = (a.lat_deg.to_radians(), b.lat_deg.to_radians());
            let (dp, dl) = (p2 - p1, (b.lon_deg - a.lon_deg).to_radians());
            let h = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
            let ground = 2.0 * 6_371_000.0 * h.sqrt().asin();
            ground.hypot(b.alt_m - a.alt_m)
        })
        .sum();
    assert!(
        (r.route_length_m / expected - 1.0).abs() < 0.005,
        "{} m against {expected} m",
        r.route_length_m
    );
    // The legs are flown at their own speeds (4, 15, 10, 16 m/s): slower than all at 16.
    let t = r.flight_time_s.as_ref().unwrap().mean;
    assert!(
        t > r.route_length_m / 16.0 + 20.0,
        "{t} s for {} m",
        r.route_length_m
    );
    // MAVSDK's sample commands 25 m/s (its first item, DO_CHANGE_SPEED), past what the
    // Matrice 100's energy model answers for: refused, naming the mission.
    let sample = "mavsdk-qgroundcontrol-sample.plan";
    let Err(UseCaseError::Invalid(errors)) = assess(&request("qgc_plan", sample), &ctx, &|_, _| {})
    else {
        panic!("25 m/s was accepted");
    };
    assert_eq!(errors[0].field, "routes[0].mission", "{errors:?}");
    assert!(
        errors[0].detail.contains("a leg speed of 25 m/s"),
        "{errors:?}"
    );
    // At 10 m/s it flies its gimbal items through, and the answer says so.
    let mut plan: serde_json::Value = serde_json::from_str(&file(sample)).unwrap();
    plan["mission"]["items"][0]["params"][1] = json!(10);
    let mut slower = request("qgc_plan", sample);
    slower.routes[0].mission.as_mut().unwrap().content = json!(plan.to_string());
    let gimbal = assess(&slower, &ctx, &|_, _| {}).unwrap();
    let w = &gimbal.routes[0].warnings;
    assert!(
        w.iter().any(
            |w| w.starts_with("mission.items[2]: command 205 (DO_MOUNT_CONTROL) flown through")
        ),
        "{w:?}"
    );
    // A jump is refused, naming the item.
    let mut bad = request("qgc_wpl", "ardupilot-nav-delay.txt");
    bad.routes[0].mission = Some(MissionDto {
        format: MissionFormatDto::QgcWpl,
        content: json!(file("ardupilot-nav-delay.txt").replacen("\t93\t", "\t177\t", 1)),
        release_kg: None,
    });
    let Err(UseCaseError::Invalid(errors)) = assess(&bad, &ctx, &|_, _| {}) else {
        panic!("a mission with a jump was accepted");
    };
    assert!(
        errors[0].field.starts_with("routes[0].mission.items["),
        "{errors:?}"
    );
    assert!(errors[0].detail.contains("177 (DO_JUMP)"), "{errors:?}");
    // A mission and waypoints together, or a format that is not its content.
    let mut both = request("qgc_wpl", "ardupilot-nav-delay.txt");
    both.routes[0].waypoints = request_waypoints();
    let Err(UseCaseError::Invalid(errors)) = assess(&both, &ctx, &|_, _| {}) else {
        panic!("waypoints and a mission were accepted");
    };
    assert_eq!(errors[0].field, "routes[0].mission", "{errors:?}");
    let mut wrong = request("qgc_plan", "ardupilot-nav-delay.txt");
    wrong.routes[0].mission = Some(MissionDto {
        format: MissionFormatDto::QgcPlan,
        content: json!(file("ardupilot-nav-delay.txt")),
        release_kg: None,
    });
    let Err(UseCaseError::Invalid(errors)) = assess(&wrong, &ctx, &|_, _| {}) else {
        panic!("a WPL file read as a plan was accepted");
    };
    assert_eq!(errors[0].field, "routes[0].mission", "{errors:?}");
    assert!(
        errors[0].detail.contains("not a QGroundControl plan"),
        "{errors:?}"
    );
}

fn request_waypoints() -> Vec<flightrisk::assess::dto::WaypointDto> {
    serde_json::from_value(json!([
        {"east_m": 0.0, "north_m": 0.0, "alt_m": 0.0},
        {"east_m": 0.0, "north_m": 0.0, "alt_m": 20.0}
    ]))
    .unwrap()
}

/// PX4's geofence test plan (an exclusion polygon and circle inside an inclusion polygon):
/// its waypoints skirt the polygon, but its return to launch cuts through the exclusion
/// circle. Without a decision that is a 422 naming the zone; with one, `no_go` saying where.
#[test]
fn a_geofence_breach_is_caught_on_px4s_geofence_mission() {
    let name = "px4-multicopter-mission-geofence-avoid.plan";
    let m = parse(MissionFormat::QgcPlan, MissionSource::Text(&file(name))).unwrap();
    assert_eq!(m.geofence.zones.len(), 3);
    let b = m.geofence.first_breach(&m.waypoints).expect("a breach");
    assert_eq!(b.zone, "geoFence.circles[0]");
    assert!(b.into_exclusion);
    assert_eq!(b.leg_to, Source::Item(4), "the return to launch");
    // On the circle's edge, where the return leg enters it (111 m from its centre).
    let (m_lat, m_lon) = (111_200.0, 111_200.0 * 47.3953f64.to_radians().cos());
    let r =
        ((b.lat_deg - 47.395306422855064) * m_lat).hypot((b.lon_deg - 8.54286777893347) * m_lon);
    assert!((r - 111.05).abs() < 2.0, "{r} m from the centre");
    let ctx = context();
    let mut request: AssessmentRequest = serde_json::from_value(json!({"routes": [{
        "mission": {"format": "qgc_plan", "content": file(name)}, "runs": 8, "seed": 1
    }]}))
    .unwrap();
    let Err(UseCaseError::Invalid(errors)) = assess(&request, &ctx, &|_, _| {}) else {
        panic!("a route through its own exclusion zone was accepted");
    };
    assert_eq!(
        errors[0].field, "routes[0].mission.geoFence.circles[0]",
        "{errors:?}"
    );
    assert!(
        errors[0]
            .detail
            .contains("enters the exclusion zone geoFence.circles[0]")
            && errors[0].detail.contains("on the leg to items[4]"),
        "{errors:?}"
    );
    request.routes[0].decision = serde_json::from_value(json!({"risk_limit": 0.9})).unwrap();
    request.routes[0].limits = serde_json::from_value(json!({"payload_kg": {}})).unwrap();
    let out = assess(&request, &ctx, &|_, _| {}).unwrap();
    let d = out.routes[0].decision.as_ref().unwrap();
    assert_eq!(serde_json::to_value(d.verdict).unwrap(), json!("no_go"));
    assert!(
        d.reason
            .starts_with("the planned path enters the exclusion zone"),
        "{}",
        d.reason
    );
    assert!(out.routes[0].limits.is_none(), "no margin to search");
    // Without the circle, the same leg clips the exclusion polygon's south-east corner
    // (47.39677, 8.54425); without both, the path stays inside the inclusion polygon.
    let mut plan: serde_json::Value = serde_json::from_str(&file(name)).unwrap();
    plan["geoFence"]["circles"] = json!([]);
    let m = parse(MissionFormat::QgcPlan, MissionSource::Json(&plan)).unwrap();
    let b = m
        .geofence
        .first_breach(&m.waypoints)
        .expect("the polygon's corner");
    assert_eq!(
        (b.zone.as_str(), b.leg_to),
        ("geoFence.polygons[0]", Source::Item(4))
    );
    plan["geoFence"]["polygons"]
        .as_array_mut()
        .unwrap()
        .remove(0);
    let m = parse(MissionFormat::QgcPlan, MissionSource::Json(&plan)).unwrap();
    assert_eq!(m.geofence.first_breach(&m.waypoints), None);
    // Shrink the inclusion polygon to a corner: the path leaves it.
    plan["geoFence"]["polygons"][0]["polygon"] = json!([
        [47.3977, 8.5450],
        [47.3980, 8.5450],
        [47.3980, 8.5460],
        [47.3977, 8.5460]
    ]);
    let m = parse(MissionFormat::QgcPlan, MissionSource::Json(&plan)).unwrap();
    let b = m
        .geofence
        .first_breach(&m.waypoints)
        .expect("leaves the inclusion zone");
    assert!(
        !b.into_exclusion && b.zone == "geoFence.polygons[0]",
        "{b:?}"
    );
}

/// A plan's rally points give the contingency figure: the energy from the route's farthest
/// point to the nearest rally point, flown with the route's settings.
#[test]
fn rally_points_give_the_energy_to_the_nearest_from_the_farthest_point() {
    let mut p = plan(json!([
        [22, 3, [0, 0, 0, null, 0, 0, 25]],
        [16, 3, [0, 0, 0, null, 40.0018, -80.0, 25]],
        [20, 2, [0, 0, 0, 0, 0, 0, 0]]
    ]));
    // 118 m east of the far point, and one farther away.
    p["rallyPoints"] =
        json!({"points": [[40.0018, -79.9986, 25], [40.0, -79.99, 25]], "version": 2});
    let req: AssessmentRequest = serde_json::from_value(json!({"routes": [{
        "mission": {"format": "qgc_plan", "content": p}, "runs": 32, "seed": 2
    }]}))
    .unwrap();
    let out = assess(&req, &context(), &|_, _| {}).unwrap();
    let r = &out.routes[0];
    let c = r.contingency.as_ref().expect("a contingency figure");
    assert_eq!((c.from.as_str(), c.rally_index), ("items[1]", 0));
    let east_m = 0.0014 * 111_320.0 * 40.0018f64.to_radians().cos();
    assert!((c.distance_m - east_m).abs() < 1.0, "{} m", c.distance_m);
    let e = c.energy_kj.unwrap();
    assert_eq!(c.completed_runs, 32);
    assert!(e.mean > 0.0 && e.p95 >= e.mean, "{e:?}");
    // Shorter than the route (200 m out and back at 25 m): it costs less.
    assert!(e.mean < r.energy_kj.as_ref().unwrap().mean, "{e:?}");
    // A rally point off the globe is refused naming it.
    p["rallyPoints"]["points"][1] = json!([140.0, -80.0, 25]);
    let e = parse(MissionFormat::QgcPlan, MissionSource::Json(&p)).unwrap_err();
    assert_eq!(e.at, "rallyPoints.points[1]", "{e}");
}

/// A return to launch flies each autopilot's return mode at its default parameters: PX4 climbs
/// in place to 60 m (30 m to 60 m near home, its 45 degree cone), ArduCopter to 15 m (less
/// within 5 m of home: 3 times the distance, at least 2 m) and loiters 5 s over home; neither
/// descends before it returns.
#[test]
fn a_return_to_launch_flies_each_autopilots_return_altitude() {
    // (firmwareType, the last waypoint's offset north in degrees and height) -> the heights
    // of the return: (in place, over home, hover over home s).
    let home = flightrisk::math::GeoOrigin {
        lat_deg: 40.0,
        lon_deg: -80.0,
        height_m: 0.0,
    };
    let cone_m = 3.0 * home.to_enu(40.00001, -80.0, 0.0).y;
    let cases = [
        (12, 0.001, 25.0, (Some(60.0), 60.0, 0.0)),
        (12, 0.001, 80.0, (None, 80.0, 0.0)),
        // 11 m from home: PX4's cone allows 11 m, at least its 30 m descent altitude.
        (12, 0.0001, 20.0, (Some(30.0), 30.0, 0.0)),
        (3, 0.001, 25.0, (None, 25.0, 5.0)),
        (3, 0.001, 10.0, (Some(15.0), 15.0, 5.0)),
        // 1.1 m from home: ArduCopter's cone limits the climb to 3.3 m.
        (3, 0.00001, 3.0, (Some(cone_m), cone_m, 5.0)),
    ];
    for (firmware, north_deg, alt_m, (climb, over_home, hover_s)) in cases {
        let mut p = plan(json!([
            [22, 3, [0, 0, 0, null, 0, 0, alt_m]],
            [16, 3, [0, 0, 0, null, 40.0 + north_deg, -80.0, alt_m]],
            [20, 2, [0, 0, 0, 0, 0, 0, 0]]
        ]));
        p["mission"]["firmwareType"] = json!(firmware);
        let r = parse_plan(&p).unwrap();
        let tail: Vec<(f64, f64, f64, f64)> = r
            .iter()
            .skip(3)
            .map(|w| (w.lat_deg, w.lon_deg, w.alt_m, w.hover_s))
            .collect();
        let mut expected = Vec::new();
        if let Some(h) = climb {
            expected.push((40.0 + north_deg, -80.0, h, 0.0));
        }
        expected.push((40.0, -80.0, over_home, hover_s));
        expected.push((40.0, -80.0, 0.0, 0.0));
        assert_eq!(
            tail.len(),
            expected.len(),
            "{firmware} {north_deg} {alt_m}: {tail:?}"
        );
        for (got, want) in tail.iter().zip(&expected) {
            assert_eq!((got.0, got.1, got.3), (want.0, want.1, want.3), "{tail:?}");
            assert!(
                (got.2 - want.2).abs() < 0.01,
                "{firmware}: {tail:?} against {expected:?}"
            );
        }
        assert!(r.iter().skip(3).all(|w| w.from == Source::Item(2)));
    }
}

/// ArduPilot's PAUSE_CONTINUE autotest mission, whose waypoints 2, 3 and 8 are at altitude 0:
/// ArduCopter holds the current altitude there (20 m), so the route is 762.3 m (computed
/// independently from the file with local WGS84 radii: take-off in place, 0 as the current
/// altitude, 0, 0 as the current position, the return at 20 m, above its 15 m RTL_ALT), not a
/// flight along the ground.
#[test]
fn ardupilots_altitude_0_mission_holds_the_current_altitude() {
    let r = route("ardupilot-pause-continue.txt");
    let at = |item: usize| r.iter().find(|w| w.from == Source::Item(item)).unwrap();
    assert_eq!(at(1).alt_m, 20.0, "the take-off");
    for item in [2, 3, 8] {
        assert_eq!(at(item).alt_m, 20.0, "item {item}: {:?}", at(item));
    }
    assert_eq!(at(4).alt_m, 40.0);
    assert_eq!(
        (at(8).lat_deg, at(8).lon_deg),
        (-35.364652, 149.163995),
        "0, 0 is where the vehicle is"
    );
    let origin = flightrisk::math::GeoOrigin {
        lat_deg: r[0].lat_deg,
        lon_deg: r[0].lon_deg,
        height_m: 0.0,
    };
    let enu: Vec<_> = r
        .iter()
        .map(|w| {
            origin.to_enu(w.lat_deg, w.lon_deg, 0.0)
                + flightrisk::math::Vec3::new(0.0, 0.0, w.alt_m)
        })
        .collect();
    let length_m: f64 = enu.windows(2).map(|p| (p[1] - p[0]).norm()).sum();
    assert!((length_m - 762.3).abs() < 1.0, "{length_m} m");
    let last = r.last().unwrap();
    assert_eq!(
        (last.lat_deg, last.lon_deg, last.alt_m),
        (-35.363262, 149.165237, 0.0)
    );
    assert_eq!(
        r[r.len() - 2].hover_s,
        5.0,
        "ArduCopter's RTL_LOIT_TIME over home"
    );
}
