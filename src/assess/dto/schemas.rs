//! Schemas written by hand where the derive cannot say what validation accepts: the ranges of
//! the normals, which differ by what they describe, and the two forms of a waypoint. A test
//! (`tests/it/api.rs`) checks every bound of the request schema against the validation.

use utoipa::openapi::schema::{
    AdditionalProperties, ArrayBuilder, KnownFormat, ObjectBuilder, OneOfBuilder, Schema,
    SchemaFormat, Type,
};
use utoipa::openapi::{Ref, RefOr};

/// The forms the `oneOf`s below offer, each a named component (registered by
/// `api::openapi`), so that generated clients name their classes after what they are
/// instead of numbering anonymous ones (`...Type0`, `...Type1`).
pub fn forms() -> Vec<(&'static str, RefOr<Schema>)> {
    vec![
        ("LocalWaypoint", local_waypoint().into()),
        ("GeoWaypoint", geo_waypoint().into()),
        (
            "LocalTakeoff",
            point(
                "A take-off point in the site's local ENU frame, m.",
                local_horizontal(),
            )
            .into(),
        ),
        (
            "GeoTakeoff",
            point("A WGS84 take-off point.", geo_horizontal()).into(),
        ),
        ("AdaptiveRuns", adaptive_runs().into()),
        (
            "JsonDocument",
            <JsonDocument as utoipa::PartialSchema>::schema(),
        ),
    ]
}

fn form(name: &str) -> Ref {
    Ref::from_schema_name(name)
}

/// A JSON document as a file or a manifest holds it: the one schema every free-form object
/// of the contract refers to (`#[schema(value_type = JsonDocument)]`), open to any key, so
/// that generated clients type it as a map instead of an empty object.
pub struct JsonDocument;

impl utoipa::PartialSchema for JsonDocument {
    fn schema() -> RefOr<Schema> {
        Schema::from(
            ObjectBuilder::new()
                .schema_type(Type::Object)
                .description(Some("A JSON document, as the file holds it."))
                .additional_properties(Some(AdditionalProperties::FreeForm(true))),
        )
        .into()
    }
}

impl utoipa::ToSchema for JsonDocument {
    fn name() -> std::borrow::Cow<'static, str> {
        "JsonDocument".into()
    }
}

fn number(description: &str, min: f64, max: f64) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Number)
        .format(Some(SchemaFormat::KnownFormat(KnownFormat::Double)))
        .description(Some(description))
        .minimum(Some(min))
        .maximum(Some(max))
}

fn closed(object: ObjectBuilder) -> ObjectBuilder {
    object
        .schema_type(Type::Object)
        .additional_properties(Some(AdditionalProperties::FreeForm(false)))
}

fn normal(description: &str, mean: ObjectBuilder, std: ObjectBuilder) -> Schema {
    closed(ObjectBuilder::new())
        .description(Some(description))
        .property("mean", mean)
        .required("mean")
        .property("std", std.default(Some(0.0.into())))
        .into()
}

/// A normal distribution of a compass bearing the wind blows from, degrees.
pub fn bearing_normal() -> Schema {
    normal(
        "A normal distribution of the compass bearing the wind blows FROM, degrees (0 = from North, 90 = from East).",
        number("Mean bearing, degrees.", -360.0, 360.0),
        number(
            "Standard deviation, degrees (beyond 360 the direction is uniform anyway). Default 0.",
            0.0,
            360.0,
        ),
    )
}

/// A normal distribution of an inlet speed, m/s.
pub fn speed_normal() -> Schema {
    let wind = crate::vehicle::envelope::m100().wind_mps;
    normal(
        "A normal distribution of the inlet speed, m/s, truncated at zero.",
        number(
            &format!(
                "Mean speed, m/s. Up to the strongest mean wind the vehicle's flights met ({} m/s for the Matrice 100) as it stands; above it, up to its band ({} m/s), with a warning and a decision at best `uncertain`; beyond, refused. The maximum here is the Matrice 100's; a package vehicle's is its envelope's (GET /v1/vehicles).",
                wind.0, wind.1
            ),
            0.0,
            wind.1,
        ),
        number(
            "Standard deviation, m/s. Default 0.",
            0.0,
            crate::wind::InletNormal::MAX_SPEED_MPS,
        ),
    )
}

fn waypoint(description: &str, horizontal: [(&str, ObjectBuilder); 2]) -> Schema {
    let mut w = closed(ObjectBuilder::new()).description(Some(description));
    for (name, schema) in horizontal {
        w = w.property(name, schema).required(name);
    }
    w.property(
        "alt_m",
        ObjectBuilder::new()
            .schema_type(Type::Number)
            .description(Some(
                "Height above the site's ground datum (z = 0 of its frame), or above the take-off point without a site, m.",
            ))
            .minimum(Some(0.0)),
    )
    .required("alt_m")
    .property(
        "hover_s",
        number("Hover time at this waypoint, s. Default 0.", 0.0, 3600.0)
            .default(Some(0.0.into())),
    )
    .property(
        "speed_mps",
        ObjectBuilder::new()
            .schema_type(Type::Number)
            .description(Some(
                "Cruise speed from this waypoint on, m/s, until a later waypoint sets another (a mission's speed change); before the first, the route's `cruise_airspeed_mps`. Checked against the vehicle's envelope as that is (the maximum here is the Matrice 100's).",
            ))
            .exclusive_minimum(Some(0.0))
            .maximum(Some(18.0)),
    )
    .into()
}

fn point(description: &str, horizontal: [(&str, ObjectBuilder); 2]) -> Schema {
    let mut p = closed(ObjectBuilder::new()).description(Some(description));
    for (name, schema) in horizontal {
        p = p.property(name, schema).required(name);
    }
    p.into()
}

/// A take-off point on the ground: local or WGS84.
pub fn takeoff_point() -> Schema {
    OneOfBuilder::new()
        .description(Some(
            "Take-off point on the ground: local ENU metres, or WGS84 on a geo-referenced site.",
        ))
        .item(form("LocalTakeoff"))
        .item(form("GeoTakeoff"))
        .into()
}

fn local_horizontal() -> [(&'static str, ObjectBuilder); 2] {
    let metres = |d: &str| {
        ObjectBuilder::new()
            .schema_type(Type::Number)
            .description(Some(d))
    };
    [
        ("east_m", metres("East of the site's origin, m.")),
        ("north_m", metres("North of the site's origin, m.")),
    ]
}

fn geo_horizontal() -> [(&'static str, ObjectBuilder); 2] {
    [
        ("lat_deg", number("Latitude, degrees.", -90.0, 90.0)),
        ("lon_deg", number("Longitude, degrees.", -180.0, 180.0)),
    ]
}

fn count(description: &str) -> ObjectBuilder {
    ObjectBuilder::new()
        .schema_type(Type::Integer)
        .description(Some(description))
        .minimum(Some(1))
        .maximum(Some(100_000))
}

/// A mission file's content: text, or JSON.
pub fn mission_content() -> Schema {
    text_or_json(
        "The mission file's content: its text as a string (every format), or the JSON document itself (`qgc_plan`, `geojson`).",
    )
}

/// A buildings file's content (`POST /v1/sites`).
pub fn buildings_content() -> Schema {
    text_or_json(
        "The buildings file's content: its text as a string (both formats), or the GeoJSON document itself.",
    )
}

fn text_or_json(description: &str) -> Schema {
    OneOfBuilder::new()
        .description(Some(description))
        .item(ObjectBuilder::new().schema_type(Type::String))
        .item(form("JsonDocument"))
        .into()
}

fn adaptive_runs() -> Schema {
    closed(ObjectBuilder::new())
        .description(Some(
            "Batches of runs in index order until the half-width of the CVaR's 95 % interval is at most `target_cvar_halfwidth`, or `max` runs are spent. Seeded: the same answer for any thread count, and the runs a fixed count of the same number would fly.",
        ))
        .property(
            "target_cvar_halfwidth",
            ObjectBuilder::new()
                .schema_type(Type::Number)
                .description(Some(
                    "Half-width of the CVaR's 95 % interval to reach (risk units, as `risk.cvar_ci95`).",
                ))
                .exclusive_minimum(Some(0.0))
                .examples([serde_json::json!(0.005)]),
        )
        .required("target_cvar_halfwidth")
        .property(
            "max",
            count("Budget: the most runs. The server's run limits apply to it.")
                .examples([serde_json::json!(20000)]),
        )
        .required("max")
        .property(
            "min",
            count("Runs of the first batch, before the interval is first looked at; at most `max`. Default 1000 (or `max` if smaller).")
                .default(Some(super::DEFAULT_FIRST_BATCH.into())),
        )
        .into()
}

/// A fixed run count, or an adaptive one.
pub fn runs() -> Schema {
    OneOfBuilder::new()
        .description(Some(
            "Monte Carlo runs: a whole number, or an adaptive count. Default 1000; at most the server's `max_runs_per_route` (default 100000, the maximum given here; a deployment may raise it to 1000000).",
        ))
        .item(count("A fixed number of runs.").default(Some(1000.into())))
        .item(form("AdaptiveRuns"))
        .into()
}

fn local_waypoint() -> Schema {
    waypoint(
        "A waypoint in the site's local ENU frame (east, north, up), m.",
        local_horizontal(),
    )
}

fn geo_waypoint() -> Schema {
    waypoint(
        "A WGS84 waypoint (on a geo-referenced site, or placed relative to the first waypoint without a site).",
        geo_horizontal(),
    )
}

/// The waypoints of a route: at least two, each local (`east_m`, `north_m` in the site's
/// ENU frame) or WGS84 (`lat_deg`, `lon_deg`); one route uses one form.
pub fn waypoints() -> Schema {
    ArrayBuilder::new()
        .description(Some(
            "Waypoints, either all local (`east_m`, `north_m`) or all WGS84 (`lat_deg`, `lon_deg`); at most the server's `max_waypoints` (default 1000).",
        ))
        .items(
            OneOfBuilder::new()
                .item(form("LocalWaypoint"))
                .item(form("GeoWaypoint")),
        )
        .min_items(Some(2))
        .max_items(Some(1000))
        .into()
}
