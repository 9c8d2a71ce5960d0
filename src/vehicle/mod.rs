//! The multirotor: parameters, translational dynamics with first-order attitude response, and
//! the trajectory-following controller.

pub mod calibration;
mod controller;
mod dynamics;
mod params;

pub use calibration::{AnemometerModel, M100Calibration};
pub use controller::{ControllerParams, FlightProfile, Guidance, GuidanceState, leg_speed_mps};
pub use dynamics::{Attitude, VehicleState, drag_force_n, step_dynamics};
pub use params::{ParamsError, VehicleParams};
