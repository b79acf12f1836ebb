//! PyO3 bindings of windward-core, imported in Python as `windward._core`.
//!
//! Scenarios and vessels cross the boundary as JSON in the core's form, produced by the
//! Python configuration layer (the one place where the schema and its validation live).
//! Long runs release the GIL.
use numpy::IntoPyArray;
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use windward_core::allocation::Allocator;
use windward_core::model::{Model, Vessel};
use windward_core::sim::{self, Scenario, SimLog};
use windward_core::{CoreError, MAX_THRUSTERS};

fn core_err(e: CoreError) -> PyErr {
    PyValueError::new_err(e.to_string())
}

fn parse<T: serde::de::DeserializeOwned>(what: &str, json: &str) -> PyResult<T> {
    serde_json::from_str(json).map_err(|e| PyValueError::new_err(format!("{what}: {e}")))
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
    let scn: Scenario = parse("scenario", scenario_json)?;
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
        .map(|(i, j)| parse::<Scenario>(&format!("scenarios[{i}]"), j))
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

/// Checks a vessel (core-form JSON) the way the simulator does; raises ValueError.
#[pyfunction]
fn check_vessel(vessel_json: &str) -> PyResult<()> {
    let vessel: Vessel = parse("vessel", vessel_json)?;
    Model::new(vessel).map(|_| ()).map_err(core_err)
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(simulate_many, m)?)?;
    m.add_function(wrap_pyfunction!(allocate, m)?)?;
    m.add_function(wrap_pyfunction!(check_vessel, m)?)?;
    m.add("MAX_THRUSTERS", MAX_THRUSTERS)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
