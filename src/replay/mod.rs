//! Replaying the real Matrice 100 flights through the engine: each recorded flight becomes a
//! route request (its route recovered from its own rows, its commanded speed, height, payload
//! and air density, its wind estimated from the anemometer), is simulated, and its predicted
//! energy and flight time are compared with what was measured. The same rows calibrate the
//! flight profile on the training and validation flights only (`calibrate`).

pub mod reconstruct;

pub use reconstruct::{LegEstimate, ReconstructedRoute, reconstruct};
pub mod calibrate;
pub mod plots;
pub mod report;
pub mod run;
pub mod validate;
pub mod wind;
