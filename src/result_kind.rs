//! The `kind` each job result carries as its first field, so that `JobResult` is a union a
//! client tells apart by that field (an OpenAPI discriminator) instead of by trying each shape.
//! Results stored before the field existed read as their kind (serde default).

macro_rules! result_kind {
    ($(#[$doc:meta])* $name:ident, $variant:ident) => {
        $(#[$doc])*
        #[derive(
            Debug, Clone, Copy, Default, PartialEq, Eq,
            serde::Serialize, serde::Deserialize, utoipa::ToSchema,
        )]
        #[serde(rename_all = "snake_case")]
        pub enum $name {
            #[default]
            $variant,
        }
    };
}

result_kind!(
    /// `assessment`: the answer of `POST /v1/assessments` or of an assessment job.
    AssessmentKind,
    Assessment
);
result_kind!(
    /// `sweep`: a sweep job's answer.
    SweepKind,
    Sweep
);
result_kind!(
    /// `site_build`: what a site build made.
    SiteBuildKind,
    SiteBuild
);
result_kind!(
    /// `vehicle_fit`: the vehicle a fit installed.
    VehicleFitKind,
    VehicleFit
);

#[cfg(test)]
mod tests {
    use super::*;

    /// Each kind is written as the job kind it answers (`JobKind`'s names), and a result
    /// stored without one reads as its kind.
    #[test]
    fn kinds_are_the_job_kinds_names() {
        for (kind, job) in [
            (
                serde_json::to_value(AssessmentKind::default()),
                crate::store::JobKind::Assessment,
            ),
            (
                serde_json::to_value(SweepKind::default()),
                crate::store::JobKind::Sweep,
            ),
            (
                serde_json::to_value(SiteBuildKind::default()),
                crate::store::JobKind::SiteBuild,
            ),
            (
                serde_json::to_value(VehicleFitKind::default()),
                crate::store::JobKind::VehicleFit,
            ),
        ] {
            assert_eq!(kind.unwrap(), job.as_str());
        }
    }
}
