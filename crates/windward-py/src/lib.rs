//! PyO3 bindings of windward-core, imported in Python as `windward._core`.
//!
//! Scenarios and vessels cross the boundary as JSON in the core's form, produced by the
//! Python configuration layer; the sections that are the core's own structs come with their
//! schemas ([`file_sections`]), from which that layer builds its file models.
//! Long runs release the GIL.
use numpy::{IntoPyArray, PyReadonlyArray1};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use windward_core::allocation::Allocator;
use windward_core::estimators::{self, Method, MethodConfig, Pipeline, Sample};
use windward_core::model::{Model, Vessel};
use windward_core::scenario::ScenarioSpec;
use windward_core::sim::{self, Scenario, SimLog};
use windward_core::{CoreError, MAX_THRUSTERS};

fn core_err(e: CoreError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn parse<T: serde::de::DeserializeOwned>(what: &str, json: &str) -> PyResult<T> {
    serde_json::from_str(json).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
}

/// A scenario from its JSON (`Scenario.to_core_json`: the file's form in the core's units),
/// resolved into the simulator's form; what does not fit together is the core's one line
/// (prefixed by `what` for one of many).
fn scenario(what: &str, json: &str) -> PyResult<Scenario> {
    parse::<ScenarioSpec>(what, json)?
        .resolve()
        .map_err(|e| match what {
            "scenario" => core_err(e),
            _ => PyValueError::new_err(format!("{what}: {e}")),
        })
}

fn log_to_dict<'py>(py: Python<'py>, log: SimLog) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (name, col) in log.names.into_iter().zip(log.columns) {
        d.set_item(name, col.into_pyarray(py))?;
    }
    Ok(d)
}

/// Runs one scenario (core-form JSON); returns {column: numpy array} in log order.
#[pyfunction]
fn simulate<'py>(py: Python<'py>, scenario_json: &str) -> PyResult<Bound<'py, PyDict>> {
    let scn = scenario("scenario", scenario_json)?;
    let log = py.detach(|| sim::run(&scn)).map_err(core_err)?;
    log_to_dict(py, log)
}

/// Runs many scenarios in parallel on `workers` threads (all cores by default).
#[pyfunction]
#[pyo3(signature = (scenario_jsons, workers=None))]
fn simulate_many<'py>(
    py: Python<'py>,
    scenario_jsons: Vec<String>,
    workers: Option<usize>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let scns = scenario_jsons
        .iter()
        .enumerate()
        .map(|(i, j)| scenario(&format!("scenarios[{i}]"), j))
        .collect::<PyResult<Vec<_>>>()?;
    let logs = py.detach(|| sim::run_many(&scns, workers));
    logs.into_iter()
        .enumerate()
        .map(|(i, r)| match r {
            Ok(log) => log_to_dict(py, log),
            Err(e) => Err(PyValueError::new_err(format!(
                "scenarios[{i}] ({}): {e}",
                scns[i].name
            ))),
        })
        .collect()
}

/// Allocates a demanded [X, Y, N] on a vessel (core-form JSON).
///
/// Returns a dict with `thrust_n`, `alpha_rad` (one per thruster), `achieved` and `saturated`.
#[pyfunction]
fn allocate<'py>(
    py: Python<'py>,
    vessel_json: &str,
    demand: [f64; 3],
) -> PyResult<Bound<'py, PyDict>> {
    let vessel: Vessel = parse("vessel", vessel_json)?;
    let model = Model::new(vessel).map_err(core_err)?;
    let alloc = Allocator::new(&model);
    let a = alloc.allocate(&model, &demand, &[0.0; MAX_THRUSTERS]);
    let n = model.n_thrusters;
    let d = PyDict::new(py);
    d.set_item("thrust_n", a.thrust_n[..n].to_vec())?;
    d.set_item("alpha_rad", a.alpha_rad[..n].to_vec())?;
    d.set_item("achieved", a.achieved.to_vec())?;
    d.set_item("saturated", a.saturated)?;
    Ok(d)
}

/// The JSON Schemas of the file sections declared by the core's structs
/// (`windward_core::schema::file_sections`), as one JSON object {table: schema}.
#[pyfunction]
fn file_sections() -> PyResult<String> {
    let map: serde_json::Map<String, serde_json::Value> = windward_core::schema::file_sections()
        .into_iter()
        .map(|(name, schema)| (name.to_string(), schema.to_value()))
        .collect();
    serde_json::to_string(&map).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// The core's damping (JSON) from a vessel file's `[damping]` terms (JSON).
#[pyfunction]
fn damping_from_terms(terms_json: &str) -> PyResult<String> {
    let t: windward_core::model::DampingTerms = parse("damping", terms_json)?;
    serde_json::to_string(&t.damping()).map_err(|e| PyValueError::new_err(e.to_string()))
}

/// M of eq. 3.5 from a vessel file's `[mass]` (JSON); ValueError with the reason when the
/// table gives neither or both of its forms.
#[pyfunction]
fn mass_matrix_from_terms(terms_json: &str) -> PyResult<[[f64; 3]; 3]> {
    let t: windward_core::model::MassTerms = parse("mass", terms_json)?;
    t.mass_matrix().map_err(PyValueError::new_err)
}

/// Checks a vessel (core-form JSON) the way the simulator does; raises ValueError.
#[pyfunction]
fn check_vessel(vessel_json: &str) -> PyResult<()> {
    let vessel: Vessel = parse("vessel", vessel_json)?;
    Model::new(vessel).map(|_| ()).map_err(core_err)
}

/// Checks a scenario (core-form JSON) the way the simulator does, before any work; raises
/// ValueError naming the field.
#[pyfunction]
fn check_scenario(scenario_json: &str) -> PyResult<()> {
    let scn = scenario("scenario", scenario_json)?;
    sim::check(&scn).map(|_| ()).map_err(core_err)
}

/// Log columns in the core's form (SI, radians), each thruster's signals as a list of arrays.
struct Columns {
    time_s: Vec<f64>,
    north_m: Vec<f64>,
    east_m: Vec<f64>,
    heading_rad: Vec<f64>,
    u_mps: Vec<f64>,
    v_mps: Vec<f64>,
    r_radps: Vec<f64>,
    throttle: Vec<Vec<f64>>,
    gear: Vec<Vec<f64>>,
    shaft_rpm: Vec<Vec<f64>>,
    angle_rad: Vec<Vec<f64>>,
    /// an anemometer's true wind (air velocity, NED); NaN when the columns are not given
    wind_north_mps: Vec<f64>,
    wind_east_mps: Vec<f64>,
}

/// An optional column: NaN (not measured) when absent.
fn optional_column(d: &Bound<'_, PyDict>, name: &str, n: usize) -> PyResult<Vec<f64>> {
    match d.get_item(name)? {
        None => Ok(vec![f64::NAN; n]),
        Some(item) => {
            let arr: PyReadonlyArray1<f64> = item.extract()?;
            Ok(arr.as_slice()?.to_vec())
        }
    }
}

fn column(d: &Bound<'_, PyDict>, name: &str) -> PyResult<Vec<f64>> {
    let item = d
        .get_item(name)?
        .ok_or_else(|| PyValueError::new_err(format!("columns: missing {name}")))?;
    let arr: PyReadonlyArray1<f64> = item.extract()?;
    Ok(arr.as_slice()?.to_vec())
}

fn per_thruster(d: &Bound<'_, PyDict>, name: &str) -> PyResult<Vec<Vec<f64>>> {
    let item = d
        .get_item(name)?
        .ok_or_else(|| PyValueError::new_err(format!("columns: missing {name}")))?;
    let list: Vec<PyReadonlyArray1<f64>> = item.extract()?;
    list.iter().map(|a| Ok(a.as_slice()?.to_vec())).collect()
}

impl Columns {
    fn from_dict(d: &Bound<'_, PyDict>, n_thrusters: usize) -> PyResult<Self> {
        let time_s = column(d, "time_s")?;
        let n = time_s.len();
        let c = Columns {
            wind_north_mps: optional_column(d, "wind_north_mps", n)?,
            wind_east_mps: optional_column(d, "wind_east_mps", n)?,
            time_s,
            north_m: column(d, "north_m")?,
            east_m: column(d, "east_m")?,
            heading_rad: column(d, "heading_rad")?,
            u_mps: column(d, "u_mps")?,
            v_mps: column(d, "v_mps")?,
            r_radps: column(d, "r_radps")?,
            throttle: per_thruster(d, "throttle")?,
            gear: per_thruster(d, "gear")?,
            shaft_rpm: per_thruster(d, "shaft_rpm")?,
            angle_rad: per_thruster(d, "angle_rad")?,
        };
        let lens = [
            c.wind_north_mps.len(),
            c.wind_east_mps.len(),
            c.north_m.len(),
            c.east_m.len(),
            c.heading_rad.len(),
            c.u_mps.len(),
            c.v_mps.len(),
            c.r_radps.len(),
        ];
        if lens.iter().any(|&l| l != n) {
            return Err(PyValueError::new_err(
                "columns: every column must have the same length",
            ));
        }
        for (name, v) in [
            ("throttle", &c.throttle),
            ("gear", &c.gear),
            ("shaft_rpm", &c.shaft_rpm),
            ("angle_rad", &c.angle_rad),
        ] {
            if v.len() != n_thrusters || v.iter().any(|a| a.len() != n) {
                return Err(PyValueError::new_err(format!(
                    "columns: {name} needs {n_thrusters} arrays (one per thruster) of {n} samples"
                )));
            }
        }
        Ok(c)
    }

    fn sample(&self, k: usize) -> Sample {
        let mut s = Sample {
            time_s: self.time_s[k],
            north_m: self.north_m[k],
            east_m: self.east_m[k],
            heading_rad: self.heading_rad[k],
            u_mps: self.u_mps[k],
            v_mps: self.v_mps[k],
            r_radps: self.r_radps[k],
            wind_north_mps: self.wind_north_mps[k],
            wind_east_mps: self.wind_east_mps[k],
            ..Sample::default()
        };
        for i in 0..self.throttle.len() {
            s.throttle[i] = self.throttle[i][k];
            s.gear[i] = self.gear[i][k];
            s.shaft_rpm[i] = self.shaft_rpm[i][k];
            s.angle_rad[i] = self.angle_rad[i][k];
        }
        s
    }
}

fn pipeline(method_json: &str, vessel_json: &str) -> PyResult<(Pipeline, usize)> {
    let cfg: MethodConfig = parse("method", method_json)?;
    let vessel: Vessel = parse("vessel", vessel_json)?;
    let n = vessel.thrusters.len();
    Model::new(vessel.clone()).map_err(core_err)?;
    Ok((Pipeline::new(&cfg, &vessel).map_err(core_err)?, n))
}

/// Estimates over a block of samples, as columns: what `estimate` and `Estimator.run` return.
#[derive(Default)]
struct EstimateColumns {
    weather_from_rad: Vec<f64>,
    relative_rad: Vec<f64>,
    force_n: Vec<f64>,
    sigma_rad: Vec<f64>,
    status: Vec<u8>,
    skipped: Vec<bool>,
    misfit: Vec<f64>,
    /// per sample and thruster the learnt thrust scale and its sigma, for a method with them
    thrust_scale: Vec<f64>,
    thrust_scale_sigma: Vec<f64>,
}

impl EstimateColumns {
    fn with_capacity(n: usize) -> Self {
        EstimateColumns {
            weather_from_rad: Vec::with_capacity(n),
            relative_rad: Vec::with_capacity(n),
            force_n: Vec::with_capacity(n),
            sigma_rad: Vec::with_capacity(n),
            status: Vec::with_capacity(n),
            skipped: Vec::with_capacity(n),
            misfit: Vec::with_capacity(n),
            thrust_scale: Vec::new(),
            thrust_scale_sigma: Vec::new(),
        }
    }

    fn push(&mut self, e: &estimators::Estimate) {
        self.weather_from_rad.push(e.weather_from_rad);
        self.relative_rad.push(e.relative_rad);
        self.force_n.push(e.force_n);
        self.sigma_rad.push(e.sigma_rad);
        self.status.push(e.status as u8);
        self.skipped.push(e.skipped);
        self.misfit.push(e.misfit);
    }

    fn into_dict(self, py: Python<'_>) -> PyResult<Bound<'_, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("weather_from_rad", self.weather_from_rad.into_pyarray(py))?;
        d.set_item("relative_rad", self.relative_rad.into_pyarray(py))?;
        d.set_item("force_n", self.force_n.into_pyarray(py))?;
        d.set_item("sigma_rad", self.sigma_rad.into_pyarray(py))?;
        d.set_item("status", self.status.into_pyarray(py))?;
        d.set_item("skipped", self.skipped.into_pyarray(py))?;
        let n = self.misfit.len();
        d.set_item("misfit", self.misfit.into_pyarray(py))?;
        if !self.thrust_scale.is_empty() {
            let k = self.thrust_scale.len() / n.max(1);
            let shape = |v: Vec<f64>| numpy::ndarray::Array2::from_shape_vec((n, k), v);
            let bad = |e: numpy::ndarray::ShapeError| PyValueError::new_err(e.to_string());
            d.set_item(
                "thrust_scale",
                shape(self.thrust_scale).map_err(bad)?.into_pyarray(py),
            )?;
            d.set_item(
                "thrust_scale_sigma",
                shape(self.thrust_scale_sigma)
                    .map_err(bad)?
                    .into_pyarray(py),
            )?;
        }
        Ok(d)
    }
}

/// Runs the pipeline from `state` over the columns' samples, one at a time (batch is the
/// streaming update in a loop, so the two agree exactly); the state is left after the last.
fn run_block(
    pipe: &Pipeline,
    state: &mut <Pipeline as Method>::State,
    cols: &Columns,
) -> EstimateColumns {
    let n = cols.time_s.len();
    let mut out = EstimateColumns::with_capacity(n);
    let thrusters = cols.throttle.len();
    for k in 0..n {
        out.push(&pipe.update(state, &cols.sample(k)));
        if let Some(scales) = pipe.thrust_scales(state) {
            for sc in &scales[..thrusters] {
                out.thrust_scale.push(sc[0]);
                out.thrust_scale_sigma.push(sc[1]);
            }
        }
    }
    out
}

/// Runs a method (core-form JSON) over a whole log's columns; returns arrays per output.
#[pyfunction]
fn estimate<'py>(
    py: Python<'py>,
    method_json: &str,
    vessel_json: &str,
    columns: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyDict>> {
    let (pipe, n) = pipeline(method_json, vessel_json)?;
    let cols = Columns::from_dict(columns, n)?;
    let mut state = pipe.init();
    let out = py.detach(|| run_block(&pipe, &mut state, &cols));
    out.into_dict(py)
}

/// The actuator force the estimators' thruster model gives, sample by sample, with the
/// thrust lag carried from one block of samples to the next.
#[pyclass]
struct Actuators {
    model: estimators::ActuatorModel,
    state: estimators::ActuatorState,
    prev_time_s: f64,
    n: usize,
}

#[pymethods]
impl Actuators {
    #[new]
    fn new(vessel_json: &str) -> PyResult<Self> {
        let vessel: Vessel = parse("vessel", vessel_json)?;
        Model::new(vessel.clone()).map_err(core_err)?; // physics and thruster count
        Ok(Actuators {
            model: estimators::ActuatorModel::new(&vessel, false),
            state: estimators::ActuatorState::default(),
            prev_time_s: f64::NAN,
            n: vessel.thrusters.len(),
        })
    }

    /// [X, Y, N] (body) for a block of columns: dict of `x_n`, `y_n`, `n_nm`.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        columns: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let cols = Columns::from_dict(columns, self.n)?;
        let len = cols.time_s.len();
        let mut out = [
            Vec::with_capacity(len),
            Vec::with_capacity(len),
            Vec::with_capacity(len),
        ];
        for k in 0..len {
            let s = cols.sample(k);
            let dt = estimators::time_step(self.prev_time_s, s.time_s);
            match self.model.tau(&self.state, &s, dt) {
                Some((st, tau)) => {
                    self.state = st;
                    self.prev_time_s = s.time_s;
                    for (o, v) in out.iter_mut().zip(tau) {
                        o.push(v);
                    }
                }
                None => {
                    for o in out.iter_mut() {
                        o.push(f64::NAN);
                    }
                }
            }
        }
        let d = PyDict::new(py);
        let [x, y, nn] = out;
        d.set_item("x_n", x.into_pyarray(py))?;
        d.set_item("y_n", y.into_pyarray(py))?;
        d.set_item("n_nm", nn.into_pyarray(py))?;
        Ok(d)
    }
}

/// Advice per sample (issue 12): from each estimate (weather from, force, status code) at the
/// boat's heading, the suggested heading and the summed thrust the model predicts now and
/// there, and the saving in per cent (NaN where the estimate is not ok). `wave_share`: the
/// prediction's prior share of the force for the waves (default the core's `WAVE_SHARE`;
/// for `scripts/tune_advice_shares.py`).
#[pyfunction]
#[pyo3(signature = (vessel_json, weather_from_rad, force_n, status, heading_rad, offset_rad,
                    wave_share=None))]
#[allow(clippy::too_many_arguments)]
fn advise<'py>(
    py: Python<'py>,
    vessel_json: &str,
    weather_from_rad: PyReadonlyArray1<f64>,
    force_n: PyReadonlyArray1<f64>,
    status: PyReadonlyArray1<u8>,
    heading_rad: PyReadonlyArray1<f64>,
    offset_rad: f64,
    wave_share: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let vessel: Vessel = parse("vessel", vessel_json)?;
    let mut adv = windward_core::advice::Advisor::new(&vessel, offset_rad).map_err(core_err)?;
    if let Some(ws) = wave_share {
        if !(0.0..=1.0).contains(&ws) {
            return Err(PyValueError::new_err(format!(
                "advise: wave_share {ws}; expected a share in [0, 1]"
            )));
        }
        adv.wave_share = ws;
    }
    let (w, f, st, h) = (
        weather_from_rad.as_slice()?,
        force_n.as_slice()?,
        status.as_slice()?,
        heading_rad.as_slice()?,
    );
    if [f.len(), st.len(), h.len()].iter().any(|&l| l != w.len()) {
        return Err(PyValueError::new_err(
            "advise: every column must have the same length",
        ));
    }
    let n = w.len();
    let mut out: [Vec<f64>; 4] = core::array::from_fn(|_| Vec::with_capacity(n));
    py.detach(|| {
        for k in 0..n {
            let est = windward_core::estimators::Estimate {
                weather_from_rad: w[k],
                force_n: f[k],
                status: if st[k] == 1 {
                    windward_core::estimators::Status::Ok
                } else {
                    windward_core::estimators::Status::Unobservable
                },
                ..Default::default()
            };
            let a = adv.advise(&est, h[k]);
            out[0].push(a.suggested_heading_rad);
            out[1].push(a.thrust_now_n);
            out[2].push(a.thrust_suggested_n);
            out[3].push(a.thrust_saving_pct);
        }
    });
    let d = PyDict::new(py);
    for (key, v) in [
        "suggested_heading_rad",
        "thrust_now_n",
        "thrust_suggested_n",
        "thrust_saving_pct",
    ]
    .iter()
    .zip(out)
    {
        d.set_item(*key, v.into_pyarray(py))?;
    }
    Ok(d)
}

/// The force balance of a boat at its logged motion, body frame, per sample: the weather's
/// force (wind through the windage, current through the damping of the relative velocity)
/// for one current and wind (NED, m/s), and the boat's own `C(nu) nu + d(nu)`, as X, Y and
/// the yaw moment N. In steady
/// station keeping `tau + weather = M nu_dot + own` (thesis eq. 4.1); `windward calibrate`
/// fits the thrust map to it.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn force_balance<'py>(
    py: Python<'py>,
    vessel_json: &str,
    heading_rad: PyReadonlyArray1<f64>,
    u_mps: PyReadonlyArray1<f64>,
    v_mps: PyReadonlyArray1<f64>,
    r_radps: PyReadonlyArray1<f64>,
    current_ne_mps: [f64; 2],
    wind_ne_mps: [f64; 2],
) -> PyResult<Bound<'py, PyDict>> {
    let vessel: Vessel = parse("vessel", vessel_json)?;
    let model = Model::new(vessel).map_err(core_err)?;
    let (h, u, v, r) = (
        heading_rad.as_slice()?,
        u_mps.as_slice()?,
        v_mps.as_slice()?,
        r_radps.as_slice()?,
    );
    if [u.len(), v.len(), r.len()].iter().any(|&l| l != h.len()) {
        return Err(PyValueError::new_err(
            "force_balance: every column must have the same length",
        ));
    }
    let w = windward_core::model::WeatherInput {
        wind_north_mps: wind_ne_mps[0],
        wind_east_mps: wind_ne_mps[1],
        air_density_kgpm3: 1.224,
        current_north_mps: current_ne_mps[0],
        current_east_mps: current_ne_mps[1],
        ..Default::default()
    };
    let n = h.len();
    let mut out: [Vec<f64>; 6] = core::array::from_fn(|_| Vec::with_capacity(n));
    for k in 0..n {
        let nu = [u[k], v[k], if r[k].is_finite() { r[k] } else { 0.0 }];
        let (s, c) = h[k].sin_cos();
        let env = model.env_forces(c, s, &nu, &w);
        let own = model.own_force(&nu);
        out[0].push(env.wind[0] + env.current[0]);
        out[1].push(env.wind[1] + env.current[1]);
        out[2].push(own[0]);
        out[3].push(own[1]);
        out[4].push(env.wind[2] + env.current[2]);
        out[5].push(own[2]);
    }
    let d = PyDict::new(py);
    let [wx, wy, ox, oy, wn, on] = out;
    d.set_item("weather_n_nm", wn.into_pyarray(py))?;
    d.set_item("own_n_nm", on.into_pyarray(py))?;
    d.set_item("weather_x_n", wx.into_pyarray(py))?;
    d.set_item("weather_y_n", wy.into_pyarray(py))?;
    d.set_item("own_x_n", ox.into_pyarray(py))?;
    d.set_item("own_y_n", oy.into_pyarray(py))?;
    Ok(d)
}

/// The GNSS fix and velocity referred from the antenna at `antenna_m` (the vessel's
/// `gnss_antenna_m`) to the body origin, sample by sample (`Sample::at_origin`, the
/// estimators' own rule): for the offline fits (identification, calibration) that read the
/// columns without a pipeline. Returns north_m, east_m, u_mps, v_mps.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn at_origin<'py>(
    py: Python<'py>,
    antenna_m: [f64; 2],
    north_m: PyReadonlyArray1<f64>,
    east_m: PyReadonlyArray1<f64>,
    heading_rad: PyReadonlyArray1<f64>,
    u_mps: PyReadonlyArray1<f64>,
    v_mps: PyReadonlyArray1<f64>,
    r_radps: PyReadonlyArray1<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let (n, e, h, u, v, r) = (
        north_m.as_slice()?,
        east_m.as_slice()?,
        heading_rad.as_slice()?,
        u_mps.as_slice()?,
        v_mps.as_slice()?,
        r_radps.as_slice()?,
    );
    if [e.len(), h.len(), u.len(), v.len(), r.len()]
        .iter()
        .any(|&l| l != n.len())
    {
        return Err(PyValueError::new_err(
            "at_origin: every column must have the same length",
        ));
    }
    let mut out: [Vec<f64>; 4] = core::array::from_fn(|_| Vec::with_capacity(n.len()));
    for k in 0..n.len() {
        let s = Sample {
            north_m: n[k],
            east_m: e[k],
            heading_rad: h[k],
            u_mps: u[k],
            v_mps: v[k],
            r_radps: r[k],
            ..Sample::default()
        }
        .at_origin(antenna_m);
        out[0].push(s.north_m);
        out[1].push(s.east_m);
        out[2].push(s.u_mps);
        out[3].push(s.v_mps);
    }
    let d = PyDict::new(py);
    let [on, oe, ou, ov] = out;
    d.set_item("north_m", on.into_pyarray(py))?;
    d.set_item("east_m", oe.into_pyarray(py))?;
    d.set_item("u_mps", ou.into_pyarray(py))?;
    d.set_item("v_mps", ov.into_pyarray(py))?;
    Ok(d)
}

/// A thruster's uncertainty with the default rule filled in where its table leaves a field
/// out (the rule lives in the core alone: `ThrusterUncertainty::default_for`).
#[pyfunction]
fn resolved_uncertainty<'py>(py: Python<'py>, thruster_json: &str) -> PyResult<Bound<'py, PyDict>> {
    let t: windward_core::thruster::Thruster = parse("thruster", thruster_json)?;
    let u = t.uncertainty();
    let d = PyDict::new(py);
    d.set_item("gain_rel", u.gain_rel)?;
    d.set_item("reverse_factor_rel", u.reverse_factor_rel)?;
    d.set_item("idle_ahead_n", u.idle_ahead_n)?;
    d.set_item("idle_astern_n", u.idle_astern_n)?;
    d.set_item("angle_rad", u.angle_rad)?;
    Ok(d)
}

/// The actuator force [X, Y, N] (body) the estimators' thruster model gives for a log.
#[pyfunction]
fn actuator_tau<'py>(
    py: Python<'py>,
    vessel_json: &str,
    columns: &Bound<'py, PyDict>,
) -> PyResult<Bound<'py, PyDict>> {
    Actuators::new(vessel_json)?.run(py, columns)
}

/// Open-loop response [u, v, r] of a vessel (core-form JSON) to a trial log's helm signals,
/// segment by segment (`segment`: int per sample, negative = none), with one current [N, E]
/// one wind [N, E] (air velocity) and a constant [F_N, F_E, N] per segment. See
/// `windward_core::identification`.
#[pyfunction]
fn trial_response<'py>(
    py: Python<'py>,
    vessel_json: &str,
    columns: &Bound<'py, PyDict>,
    segment: PyReadonlyArray1<i64>,
    current_ne_mps: [f64; 2],
    wind_ne_mps: [f64; 2],
    forces: Vec<[f64; 3]>,
) -> PyResult<Bound<'py, PyDict>> {
    let vessel: Vessel = parse("vessel", vessel_json)?;
    let n = vessel.thrusters.len();
    let model = Model::new(vessel.clone()).map_err(core_err)?;
    let act = estimators::ActuatorModel::new(&vessel, false);
    let cols = Columns::from_dict(columns, n)?;
    let seg = segment.as_slice()?.to_vec();
    if seg.len() != cols.time_s.len() {
        return Err(PyValueError::new_err(
            "segment: one entry per sample expected",
        ));
    }
    let out = py.detach(|| {
        let samples: Vec<Sample> = (0..cols.time_s.len()).map(|k| cols.sample(k)).collect();
        let mut out = vec![[f64::NAN; 3]; samples.len()];
        let weather = windward_core::identification::TrialWeather {
            current_ne_mps,
            wind_ne_mps,
            forces: &forces,
        };
        windward_core::identification::trial_response(
            &model, &act, &samples, &seg, &weather, &mut out,
        );
        out
    });
    let d = PyDict::new(py);
    for (i, name) in ["u_mps", "v_mps", "r_radps"].iter().enumerate() {
        d.set_item(
            *name,
            out.iter()
                .map(|o| o[i])
                .collect::<Vec<f64>>()
                .into_pyarray(py),
        )?;
    }
    Ok(d)
}

/// Helm commands for thrusts and body directions (the inverse of eq. 3.15), one dict per
/// thruster with `throttle`, `gear`, `shaft_rpm`, `angle_rad`.
#[pyfunction]
fn helm_commands<'py>(
    py: Python<'py>,
    vessel_json: &str,
    thrust_n: Vec<f64>,
    alpha_rad: Vec<f64>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let vessel: Vessel = parse("vessel", vessel_json)?;
    if thrust_n.len() != vessel.thrusters.len() || alpha_rad.len() != vessel.thrusters.len() {
        return Err(PyValueError::new_err(
            "helm_commands: one thrust and one direction per thruster expected",
        ));
    }
    vessel
        .thrusters
        .iter()
        .zip(thrust_n.iter().zip(&alpha_rad))
        .map(|(t, (&f, &a))| {
            let c = t.command_from_thrust(f, t.angle_for_direction(a));
            let d = PyDict::new(py);
            d.set_item("throttle", c.throttle)?;
            d.set_item("gear", c.gear)?;
            d.set_item("shaft_rpm", c.shaft_rpm)?;
            d.set_item("angle_rad", c.angle_rad)?;
            Ok(d)
        })
        .collect()
}

/// The keys a streaming sample may have (a missing one is NaN: not measured).
const SAMPLE_KEYS: [&str; 13] = [
    "time_s",
    "north_m",
    "east_m",
    "heading_rad",
    "u_mps",
    "v_mps",
    "r_radps",
    "throttle",
    "gear",
    "shaft_rpm",
    "angle_rad",
    "wind_north_mps",
    "wind_east_mps",
];

/// A streaming estimator: `update(sample)` takes one sample (a dict of floats, per-thruster
/// signals as lists) and returns one estimate (a dict).
#[pyclass]
struct Estimator {
    pipe: Pipeline,
    state: <Pipeline as Method>::State,
    n: usize,
}

#[pymethods]
impl Estimator {
    #[new]
    fn new(method_json: &str, vessel_json: &str) -> PyResult<Self> {
        let (pipe, n) = pipeline(method_json, vessel_json)?;
        let state = pipe.init();
        Ok(Estimator { pipe, state, n })
    }

    fn update<'py>(
        &mut self,
        py: Python<'py>,
        sample: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, PyDict>> {
        for key in sample.keys() {
            let k: String = key.extract()?;
            if !SAMPLE_KEYS.contains(&k.as_str()) {
                return Err(PyValueError::new_err(format!(
                    "sample: unknown key {k:?}; expected some of {}",
                    SAMPLE_KEYS.join(", ")
                )));
            }
        }
        let get = |k: &str| -> PyResult<f64> {
            Ok(match sample.get_item(k)? {
                Some(v) => v.extract()?,
                None => f64::NAN,
            })
        };
        let list = |k: &str| -> PyResult<Vec<f64>> {
            Ok(match sample.get_item(k)? {
                Some(v) => v.extract()?,
                None => vec![f64::NAN; self.n],
            })
        };
        let mut s = Sample {
            time_s: get("time_s")?,
            north_m: get("north_m")?,
            east_m: get("east_m")?,
            heading_rad: get("heading_rad")?,
            u_mps: get("u_mps")?,
            v_mps: get("v_mps")?,
            r_radps: get("r_radps")?,
            wind_north_mps: get("wind_north_mps")?,
            wind_east_mps: get("wind_east_mps")?,
            ..Sample::default()
        };
        let (th, ge, rpm, ang) = (
            list("throttle")?,
            list("gear")?,
            list("shaft_rpm")?,
            list("angle_rad")?,
        );
        for i in 0..self.n {
            s.throttle[i] = *th.get(i).unwrap_or(&f64::NAN);
            s.gear[i] = *ge.get(i).unwrap_or(&f64::NAN);
            s.shaft_rpm[i] = *rpm.get(i).unwrap_or(&f64::NAN);
            s.angle_rad[i] = *ang.get(i).unwrap_or(&f64::NAN);
        }
        let (next, e) = self.pipe.step(&self.state, &s);
        self.state = next;
        let d = PyDict::new(py);
        d.set_item("weather_from_rad", e.weather_from_rad)?;
        d.set_item("relative_rad", e.relative_rad)?;
        d.set_item("force_n", e.force_n)?;
        d.set_item("sigma_rad", e.sigma_rad)?;
        d.set_item("status", e.status as u8)?;
        d.set_item("skipped", e.skipped)?;
        d.set_item("misfit", e.misfit)?;
        if let Some(scales) = self.pipe.thrust_scales(&self.state) {
            let sc = &scales[..self.n];
            d.set_item("thrust_scale", sc.iter().map(|v| v[0]).collect::<Vec<_>>())?;
            d.set_item(
                "thrust_scale_sigma",
                sc.iter().map(|v| v[1]).collect::<Vec<_>>(),
            )?;
        }
        Ok(d)
    }

    /// Runs on over a block of samples given as columns (the form of `estimate`), from the
    /// state the previous call left: a log estimated block by block equals one batch run.
    fn run<'py>(
        &mut self,
        py: Python<'py>,
        columns: &Bound<'py, PyDict>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let cols = Columns::from_dict(columns, self.n)?;
        let (pipe, state) = (&self.pipe, &mut self.state);
        let out = py.detach(|| run_block(pipe, state, &cols));
        out.into_dict(py)
    }
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(estimate, m)?)?;
    m.add_function(wrap_pyfunction!(actuator_tau, m)?)?;
    m.add_function(wrap_pyfunction!(resolved_uncertainty, m)?)?;
    m.add_function(wrap_pyfunction!(force_balance, m)?)?;
    m.add_function(wrap_pyfunction!(at_origin, m)?)?;
    m.add_function(wrap_pyfunction!(advise, m)?)?;
    m.add_function(wrap_pyfunction!(trial_response, m)?)?;
    m.add_function(wrap_pyfunction!(helm_commands, m)?)?;
    m.add_class::<Estimator>()?;
    m.add_class::<Actuators>()?;
    m.add("METHOD_NAMES", estimators::METHOD_NAMES.to_vec())?;
    // the status names by code, so that no Python module copies them
    let statuses: Vec<&str> = estimators::Status::ALL.iter().map(|s| s.as_str()).collect();
    m.add("STATUS_NAMES", statuses)?;
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_many, m)?)?;
    m.add_function(wrap_pyfunction!(allocate, m)?)?;
    m.add_function(wrap_pyfunction!(check_vessel, m)?)?;
    m.add_function(wrap_pyfunction!(check_scenario, m)?)?;
    m.add_function(wrap_pyfunction!(file_sections, m)?)?;
    m.add_function(wrap_pyfunction!(damping_from_terms, m)?)?;
    m.add_function(wrap_pyfunction!(mass_matrix_from_terms, m)?)?;
    m.add("MAX_THRUSTERS", MAX_THRUSTERS)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
