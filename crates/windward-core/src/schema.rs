//! The file format's sections that are the core's own structs, as JSON Schemas.
//!
//! A section whose fields map to a core struct by the units in their names alone (`x_rad` in
//! the core is `x_deg` in a file, `x_radps` is `x_dps`; every other field as it is) is
//! declared once, as that struct: its fields, their documentation (the doc comments), their
//! ranges (`#[schemars(range(..))]`, `exclusiveMinimum`) and the defaults a file may leave
//! out (`#[serde(default ..)]`). [`file_sections`] gives their schemas (draft 2020-12, made
//! by schemars from the structs); the Python package builds its file models from them
//! (`windward.config`), so a new field is written here and nowhere else.
use schemars::{schema_for, Schema};

/// (file table, core struct) of every section generated from the core: the vessel's
/// `[windage]`, `[damping]` and `[mass]` (by their named terms, which the core assembles),
/// each thruster's `mount` and `map` (tagged unions: one schema per `kind`; the table map's
/// file form is the Python layer's) and `uncertainty`, the thruster's own fields and the
/// vessel's own; the scenario's `[wind]`, `[waves]`, `[current]`, `[initial]`,
/// `[weather_change]`, `[controller]` (with the in-loop estimator's and the heading mode's
/// settings), `[[setpoints]]`, `[[open_loop]]` with each thruster's command, `[sensors]`
/// with each channel, and the scenario itself ([`crate::scenario::ScenarioSpec`]: all of it
/// but its description and the vessel by name, the file format's own).
pub fn file_sections() -> Vec<(&'static str, Schema)> {
    vec![
        ("wind", schema_for!(crate::weather::Wind)),
        ("waves", schema_for!(crate::weather::Waves)),
        ("current", schema_for!(crate::weather::Current)),
        ("initial", schema_for!(crate::sim::Initial)),
        ("windage", schema_for!(crate::model::Windage)),
        ("damping", schema_for!(crate::model::DampingTerms)),
        ("mass", schema_for!(crate::model::MassTerms)),
        ("mount", schema_for!(crate::thruster::Mount)),
        ("thrust_map", schema_for!(crate::thruster::ThrustMap)),
        ("uncertainty", schema_for!(crate::thruster::UncertaintySpec)),
        ("thruster", schema_for!(crate::thruster::Thruster)),
        (
            "uncertainty_correlation",
            schema_for!(crate::thruster::UncertaintyCorrelation),
        ),
        ("vessel", schema_for!(crate::model::Vessel)),
        (
            "weather_change",
            schema_for!(crate::scenario::WeatherChange),
        ),
        ("controller", schema_for!(crate::scenario::ControllerSpec)),
        ("setpoint", schema_for!(crate::scenario::SetpointSpec)),
        ("helm_command", schema_for!(crate::scenario::HelmCommand)),
        ("segment", schema_for!(crate::scenario::SegmentSpec)),
        ("gnss_position", schema_for!(crate::sensors::GnssSpec)),
        ("velocity", schema_for!(crate::sensors::VelocitySpec)),
        ("heading", schema_for!(crate::sensors::HeadingSpec)),
        ("yaw_rate", schema_for!(crate::sensors::YawRateSpec)),
        ("sensors", schema_for!(crate::sensors::SensorsSpec)),
        ("scenario", schema_for!(crate::scenario::ScenarioSpec)),
    ]
}
