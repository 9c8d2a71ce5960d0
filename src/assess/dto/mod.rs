//! The JSON schema of an assessment: what `flightrisk assess` reads and prints, and what
//! `POST /v1/assessments` takes (`request.rs`) and returns (`response.rs`). snake_case, SI units
//! in the field names.
//!
//! These are wire types: the domain types they carry (vehicle parameters, energy statistics,
//! histograms) are mirrored here so that the OpenAPI derive stays out of the domain core.

mod request;
mod response;
mod runs;
pub(crate) mod schemas;

pub use crate::json_number::whole_number;
pub use request::*;
pub use response::*;
pub use runs::{AdaptiveRunsDto, DEFAULT_FIRST_BATCH, RunsDto};
