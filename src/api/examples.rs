//! The examples of the OpenAPI document: the shipped example request and its golden response.

/// The request example of the schema: `examples/uniform-wind.json`.
pub fn example_request() -> serde_json::Value {
    serde_json::from_str(include_str!("../../examples/uniform-wind.json"))
        .expect("examples/uniform-wind.json is JSON")
}

/// Its response: the golden of `tests/golden.rs` (`FLIGHTRISK_BLESS=1 cargo test --test golden`).
pub fn example_response() -> serde_json::Value {
    serde_json::from_str(include_str!("../../examples/uniform-wind.response.json"))
        .expect("examples/uniform-wind.response.json is JSON")
}
