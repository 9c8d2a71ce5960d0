//! The integration tests, one binary (each test binary links the whole crate: one link instead
//! of thirteen on a cold build). Modules by what they test; `common` holds the shared harness.
//! One module alone: `cargo test --test it engine::`.
mod common;

mod adversarial;
mod api;
mod deliveries;
mod docs;
mod engine;
mod flight_profile;
mod footprints;
mod golden;
mod hawkins_import;
mod missions;
mod replay;
mod sites_api;
mod sweep;
mod training_data;
mod vehicle_logs;
mod vehicle_packages;
mod webhooks;
mod windfields;
