//! The file sections declared by the core's structs: their schemas' defaults are what serde
//! gives for a field left out, every field is in the schema, and unknown fields are refused.
use windward_core::scenario::{ControllerSpec, HelmCommand, SegmentSpec, SetpointSpec};
use windward_core::schema::file_sections;
use windward_core::sensors::{GnssSpec, HeadingSpec, SensorsSpec, VelocitySpec, YawRateSpec};
use windward_core::sim::Initial;
use windward_core::weather::{Current, Waves, Wind};

fn defaults(table: &str) -> serde_json::Map<String, serde_json::Value> {
    let (_, schema) = file_sections()
        .into_iter()
        .find(|(t, _)| *t == table)
        .unwrap();
    let v = schema.to_value();
    assert_eq!(
        v["additionalProperties"],
        serde_json::json!(false),
        "{table}"
    );
    v["properties"]
        .as_object()
        .unwrap()
        .iter()
        .map(|(k, p)| (k.clone(), p["default"].clone()))
        .collect()
}

fn check<T: serde::de::DeserializeOwned + serde::Serialize>(table: &str) {
    // a section left empty takes every default, and those are the schema's, field by field
    let empty: T = serde_json::from_str("{}").unwrap();
    let got = serde_json::to_value(&empty).unwrap();
    let want = defaults(table);
    assert_eq!(got.as_object().unwrap().len(), want.len(), "{table}");
    for (k, v) in &want {
        assert_eq!(&got[k], v, "{table}.{k}");
    }
    assert!(serde_json::from_str::<T>(r#"{"bogus": 1.0}"#).is_err());
}

#[test]
fn defaults_are_one_declaration() {
    check::<Wind>("wind");
    check::<Waves>("waves");
    check::<Current>("current");
    check::<Initial>("initial");
    check::<ControllerSpec>("controller");
    check::<SetpointSpec>("setpoint");
    check::<HelmCommand>("helm_command");
    check::<SegmentSpec>("segment");
    check::<GnssSpec>("gnss_position");
    check::<VelocitySpec>("velocity");
    check::<HeadingSpec>("heading");
    check::<YawRateSpec>("yaw_rate");
    check::<SensorsSpec>("sensors");
    assert_eq!(
        serde_json::to_value(Wind::file_default()).unwrap()["gust_time_constant_s"],
        serde_json::json!(10.0)
    );
}

#[test]
fn windage_needs_its_areas_and_defaults_its_coefficients() {
    let d = defaults("windage");
    assert!(d["frontal_area_m2"].is_null() && d["lateral_area_m2"].is_null());
    let w: windward_core::model::Windage =
        serde_json::from_str(r#"{"frontal_area_m2": 2.0, "lateral_area_m2": 5.0}"#).unwrap();
    assert_eq!((w.c_x, w.c_y, w.c_n), (0.55, 0.90, 0.10));
    assert_eq!(serde_json::json!(w.c_x), d["c_x"]);
    assert!(
        serde_json::from_str::<windward_core::model::Windage>(r#"{"frontal_area_m2": 2.0}"#)
            .is_err()
    );
}

#[test]
fn a_fixed_mount_defaults_to_dead_ahead_and_the_others_need_their_fields() {
    use windward_core::thruster::Mount;
    let m: Mount = serde_json::from_str(r#"{"kind": "fixed"}"#).unwrap();
    assert_eq!(m, Mount::Fixed { angle_rad: 0.0 });
    assert!(serde_json::from_str::<Mount>(r#"{"kind": "azimuth"}"#).is_err());
    assert!(serde_json::from_str::<Mount>(r#"{"kind": "fixed", "bogus": 1}"#).is_err());
    let (_, schema) = file_sections()
        .into_iter()
        .find(|(t, _)| *t == "mount")
        .unwrap();
    let kinds: Vec<String> = schema.to_value()["oneOf"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| {
            v["properties"]["kind"]["const"]
                .as_str()
                .unwrap()
                .to_string()
        })
        .collect();
    assert_eq!(kinds, ["steerable", "azimuth", "fixed"]);
}

#[test]
fn the_file_s_mass_and_damping_terms_assemble_the_core_s_matrices() {
    use windward_core::model::{DampingTerms, MassTerms};
    let m: MassTerms = serde_json::from_str(
        r#"{"mass_kg": 1000.0, "x_g_m": 0.5, "inertia_z_kgm2": 4000.0,
            "added_mass_sway_kg": 300.0, "added_mass_sway_yaw_kgm": 20.0}"#,
    )
    .unwrap();
    assert_eq!(
        m.mass_matrix().unwrap(),
        [
            [1000.0, 0.0, 0.0],
            [0.0, 1300.0, 520.0],
            [0.0, 520.0, 4000.0]
        ]
    );
    let none: MassTerms = serde_json::from_str(r#"{"mass_kg": 1.0}"#).unwrap();
    assert!(none.mass_matrix().unwrap_err().contains("inertia_z_kgm2"));
    let d: DampingTerms = serde_json::from_str(
        r#"{"surge_linear_ahead": 1.0, "surge_linear_astern": 2.0, "sway_linear": 3.0,
            "yaw_linear": 4.0, "sway_yaw_linear": 5.0, "yaw_sway_linear": 6.0}"#,
    )
    .unwrap();
    let core = d.damping();
    assert_eq!(
        core.linear,
        [[1.0, 0.0, 0.0], [0.0, 3.0, 5.0], [0.0, 6.0, 4.0]]
    );
    assert_eq!((core.surge_linear_astern, core.yaw_quadratic), (2.0, 0.0));
}
