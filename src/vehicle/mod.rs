//! The multirotor: parameters, translational dynamics with first-order attitude response, the
//! trajectory-following controller, the named flight profiles and their fitted calibration.

pub mod calibration;
pub mod catalog;
mod controller;
mod dynamics;
pub mod envelope;
mod params;
mod profile;
pub mod registry;

pub use calibration::{AnemometerModel, M100Calibration};
pub use catalog::{Vehicle, VehicleCatalog};
pub use controller::{ControllerParams, Guidance, GuidanceState, leg_speed_mps};
pub use dynamics::{ActuatorCommand, Attitude, AttitudeTrig, Dynamics, VehicleState, drag_force_n};
pub use params::{ParamsError, VehicleParams};
pub use profile::FlightProfile;
