/// Invalid risk parameters. Each variant carries the offending numbers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RiskError {
    /// The CVaR level must lie strictly between 0 and 1.
    #[error("risk level nu = {nu} must be in (0, 1)")]
    InvalidLevel { nu: f64 },
    /// The reserve lambda must be positive (it bounds the exponent) and below the battery.
    #[error(
        "reserve lambda = {lambda_kj} kJ must be > 0 and below the usable battery energy ({battery_kj} kJ)"
    )]
    InvalidReserve { lambda_kj: f64, battery_kj: f64 },
    /// gamma must be non-negative and small enough against lambda for the risk to be finite.
    #[error(
        "gamma = {gamma_kj} kJ must be in [0, {max_kj}] (600 x lambda: the worst-case risk exp(gamma / lambda) - 1 must stay a finite number)"
    )]
    InvalidGamma { gamma_kj: f64, max_kj: f64 },
    /// Battery energy must be positive and physical.
    #[error("usable battery energy = {battery_kj} kJ must be > 0 and at most 100000 kJ")]
    InvalidBattery { battery_kj: f64 },
    /// Nothing to summarise.
    #[error("no samples")]
    Empty,
    /// A sample was NaN or infinite.
    #[error("sample {index} is not finite ({value})")]
    NonFinite { index: usize, value: f64 },
}
