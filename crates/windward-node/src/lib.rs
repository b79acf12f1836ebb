//! windward's streaming estimator as a Node native addon (napi-rs), for the Signal K server
//! plugin in `plugins/signalk`: the same core as the Python package and the C ABI, run inside
//! the server's process.
//!
//! `new Estimator(vesselJson, methodJson)` builds it (the vessel in the core's form, as
//! `windward vessels NAME --core` writes it; the method a name or its JSON); `update(sample)`
//! takes one sample in the core's form (SI, radians; per-thruster arrays; `NaN` or a missing
//! key for a missing signal) and returns the estimate (`weatherFromRad`, `relativeRad`,
//! `forceN`, `sigmaRad`, `status` as the core's code, `statusName`, `skipped`, `misfit`) with
//! the advice (`suggestedHeadingRad`, `thrustSavingPct`), exactly what `windward live`
//! computes from the same sample.
use napi::bindgen_prelude::*;
use napi_derive::napi;
use windward_core::advice::Advisor;
use windward_core::estimators::{Method, MethodConfig, Pipeline, Sample};
use windward_core::model::Vessel;
use windward_core::MAX_THRUSTERS;

/// One sample in the core's form; a missing field is a missing signal.
#[napi(object)]
pub struct CoreSample {
    pub time_s: f64,
    pub north_m: Option<f64>,
    pub east_m: Option<f64>,
    pub heading_rad: Option<f64>,
    pub u_mps: Option<f64>,
    pub v_mps: Option<f64>,
    pub r_radps: Option<f64>,
    pub throttle: Option<Vec<f64>>,
    pub gear: Option<Vec<f64>>,
    pub shaft_rpm: Option<Vec<f64>>,
    pub angle_rad: Option<Vec<f64>>,
}

/// The estimate and the advice at a sample.
#[napi(object)]
pub struct CoreEstimate {
    pub weather_from_rad: f64,
    pub relative_rad: f64,
    pub force_n: f64,
    pub sigma_rad: f64,
    pub status: u32,
    pub status_name: String,
    pub skipped: bool,
    pub misfit: f64,
    pub suggested_heading_rad: f64,
    pub thrust_saving_pct: f64,
}

#[napi]
pub struct Estimator {
    pipe: Pipeline,
    state: <Pipeline as Method>::State,
    initial: <Pipeline as Method>::State,
    advisor: Advisor,
    n: usize,
}

fn bad(what: &str, e: impl std::fmt::Display) -> Error {
    Error::new(Status::InvalidArg, format!("{what}: {e}"))
}

#[napi]
impl Estimator {
    #[napi(constructor)]
    pub fn new(vessel_json: String, method: String) -> Result<Self> {
        let vessel: Vessel = serde_json::from_str(&vessel_json).map_err(|e| bad("vessel", e))?;
        windward_core::model::Model::new(vessel.clone()).map_err(|e| bad("vessel", e))?;
        let m = method.trim();
        let cfg: MethodConfig = if m.starts_with('{') {
            serde_json::from_str(m).map_err(|e| bad("method", e))?
        } else {
            serde_json::from_value(serde_json::json!({ "name": m }))
                .map_err(|e| bad("method", e))?
        };
        let pipe = Pipeline::new(&cfg, &vessel).map_err(|e| Error::from_reason(e.to_string()))?;
        let advisor = Advisor::new(&vessel, 0.0).map_err(|e| bad("vessel", e))?;
        let state = pipe.init();
        Ok(Estimator {
            initial: state.clone(),
            state,
            pipe,
            advisor,
            n: vessel.thrusters.len(),
        })
    }

    /// One sample in, one estimate out.
    #[napi]
    pub fn update(&mut self, sample: CoreSample) -> CoreEstimate {
        let opt = |v: Option<f64>| v.unwrap_or(f64::NAN);
        let mut s = Sample {
            time_s: sample.time_s,
            north_m: opt(sample.north_m),
            east_m: opt(sample.east_m),
            heading_rad: opt(sample.heading_rad),
            u_mps: opt(sample.u_mps),
            v_mps: opt(sample.v_mps),
            r_radps: opt(sample.r_radps),
            ..Sample::default()
        };
        let fill = |dst: &mut [f64; MAX_THRUSTERS], src: &Option<Vec<f64>>, n: usize| {
            for (i, d) in dst.iter_mut().enumerate().take(n) {
                *d = src
                    .as_ref()
                    .and_then(|v| v.get(i).copied())
                    .unwrap_or(f64::NAN);
            }
        };
        fill(&mut s.throttle, &sample.throttle, self.n);
        fill(&mut s.gear, &sample.gear, self.n);
        fill(&mut s.shaft_rpm, &sample.shaft_rpm, self.n);
        fill(&mut s.angle_rad, &sample.angle_rad, self.n);
        let e = self.pipe.update(&mut self.state, &s);
        let a = self.advisor.advise(&e, s.heading_rad);
        CoreEstimate {
            weather_from_rad: e.weather_from_rad,
            relative_rad: e.relative_rad,
            force_n: e.force_n,
            sigma_rad: e.sigma_rad,
            status: e.status as u32,
            status_name: e.status.as_str().to_string(),
            skipped: e.skipped,
            misfit: e.misfit,
            suggested_heading_rad: a.suggested_heading_rad,
            thrust_saving_pct: a.thrust_saving_pct,
        }
    }

    /// Back to the state at creation.
    #[napi]
    pub fn reset(&mut self) {
        self.state.clone_from(&self.initial);
    }
}

/// The library's version.
#[napi]
pub fn version() -> String {
    env!("CARGO_PKG_VERSION").to_string()
}
