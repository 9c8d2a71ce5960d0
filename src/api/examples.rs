//! The examples of the OpenAPI document: the shipped example requests and a golden response.

/// The request example of the schema: `examples/uniform-wind.json`.
pub fn example_request() -> serde_json::Value {
    serde_json::from_str(include_str!("../../examples/uniform-wind.json"))
        .expect("examples/uniform-wind.json is JSON")
}

/// A dispatcher's request: `examples/delivery-mission.json`, a QGroundControl plan with a
/// decision block and both margins.
pub fn delivery_mission_request() -> serde_json::Value {
    serde_json::from_str(include_str!("../../examples/delivery-mission.json"))
        .expect("examples/delivery-mission.json is JSON")
}

/// The uniform-wind example's response: the golden of `tests/it/golden.rs` (`FLIGHTRISK_BLESS=1 cargo test --test it golden::`).
pub fn example_response() -> serde_json::Value {
    serde_json::from_str(include_str!("../../examples/uniform-wind.response.json"))
        .expect("examples/uniform-wind.response.json is JSON")
}
