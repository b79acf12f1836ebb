"""System identification: parameter recovery from simulated trials of a boat it does not know."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

import windward as ww
from windward import identify as idn
from windward.errors import LogError, LogWarning
from windward.estimate import circular_error_deg
from windward.perturb import IDENTIFIABLE, perturbed_vessel

BASE = ww.load_vessel("thesis-30ft")
PROGRAM = idn.trials_program(BASE)
WEATHER = {"current": {"speed_mps": 0.3, "to_deg": 60.0},
           "wind": {"speed_mps": 5.0, "from_deg": 200.0, "gust_std_mps": 0.5}}
NON_DAMPING = ["thrust_gain", "reverse_factor", "idle_ahead_n", "idle_astern_n",
               "mass_sway_kg", "mass_yaw_kgm2"]


def _value(v, name: str) -> float:
    """The vessel's value of an identified parameter."""
    return idn.parameter(name, v).value(v)


@pytest.fixture(scope="module")
def truth():
    return perturbed_vessel(BASE, np.random.default_rng(100), IDENTIFIABLE)


@pytest.fixture(scope="module")
def calm_log(truth):
    return idn.simulate_trials(PROGRAM, seed=0, truth=truth)


@pytest.fixture(scope="module")
def weather_log(truth):
    return idn.simulate_trials(PROGRAM, seed=1, truth=truth, weather=WEATHER)


def _errors(res, truth):
    tab = res.parameters.set_index("name")
    rel = {n: tab.loc[n, "value"] / _value(truth, n) - 1 for n in NON_DAMPING}
    forces = idn.damping_forces(res.vessel) / idn.damping_forces(truth) - 1
    return rel, forces


def test_recovers_an_unknown_boat_within_5_percent_in_calm_water(calm_log, truth):
    res = idn.identify(calm_log, BASE)
    rel, forces = _errors(res, truth)
    assert max(abs(v) for v in rel.values()) < 0.05, rel
    assert np.abs(forces).max() < 0.05, forces
    # and the base it started from was much further off
    base_rel = [abs(_value(BASE, n) / _value(truth, n) - 1) for n in NON_DAMPING]
    assert max(base_rel) > 0.10


def test_recovers_it_within_15_percent_in_current_and_wind(weather_log, truth):
    res = idn.identify(weather_log, BASE)
    rel, forces = _errors(res, truth)
    assert max(abs(v) for v in rel.values()) < 0.15, rel
    assert np.abs(forces).max() < 0.15, forces
    cn, ce = res.current_ne_mps
    assert abs(math.hypot(cn, ce) - 0.3) < 0.05
    assert abs((math.degrees(math.atan2(ce, cn)) - 60.0 + 180) % 360 - 180) < 10.0


def test_standard_errors_cover_the_true_values(weather_log, truth):
    res = idn.identify(weather_log, BASE)
    for _, r in res.parameters.iterrows():
        z = (r["value"] - _value(truth, r["name"])) / r["std_error"]
        assert abs(z) < 5.0, (r["name"], z)
    assert all(np.isfinite(list(s.nrmse.values())).all() for s in res.segments)


def test_writes_a_vessel_file_the_estimators_and_simulator_read(calm_log, tmp_path):
    res = idn.identify(calm_log, BASE, name="my-boat")
    p = res.write_vessel(tmp_path / "my-boat.toml")
    v = ww.load_vessel(p)
    assert v.name == "my-boat"
    assert v.thrusters[0].map.gain_n == pytest.approx(
        res.parameters.set_index("name").loc["thrust_gain", "value"])
    folder = res.report(tmp_path / "report")
    assert (folder / "summary.txt").read_text().count("\n") > 20
    assert len(list(folder.glob("segments-*.png"))) >= 3
    log = ww.simulate("thesis-facing")
    r = ww.estimate(log, v, methods=["kalman"])["kalman"]
    assert r.metrics()["median_error_deg"] < 5.0


def test_identification_drops_a_calibration_s_correlation_of_the_base(calm_log):
    # the correlation of a calibrated base belongs to its errors, not to the identified ones
    d = BASE.model_dump(mode="python")
    d["uncertainty_correlation"] = {"parameters": ["port.gain", "stbd.gain"],
                                    "matrix": [[1.0, 0.6], [0.6, 1.0]]}
    res = idn.identify(calm_log, ww.load_vessel(d))
    assert res.vessel.uncertainty_correlation is None


def test_arx_fit_predicts_validation_data(calm_log, tmp_path):
    fit = idn.fit_arx(calm_log, BASE)
    assert fit.validation["one_step_u"] < 0.3 and fit.validation["one_step_v"] < 0.5
    assert fit.validation["sim_u"] < 0.5
    assert len(fit.orders) == 9
    p = fit.write(tmp_path / "arx.toml", vessel="thesis-30ft")
    log = ww.simulate("thesis-away")
    r = ww.estimate(log, BASE, methods=["arx"], arx=p)["arx"]
    assert r.metrics()["median_error_deg"] < 10.0


def test_a_missing_manoeuvre_is_named(calm_log):
    """Without the sideways runs (and the routine that also moves her sideways) nothing
    determines the sway parameters: the error names one and the manoeuvre to add."""
    f = calm_log.frame
    names = calm_log.metadata["segments"]
    drop = [i for i, n in enumerate(names) if n.startswith(("sideways", "routine"))]
    log = ww.Log(f[~f["segment"].isin(drop)].reset_index(drop=True), dict(calm_log.metadata))
    with pytest.raises(idn.IdentificationError) as e:
        idn.identify(log, BASE)
    msg = str(e.value)
    assert "sway" in msg.split(":")[0] and "sideways" in msg, msg


def test_nan_rows_are_tolerated_and_bad_logs_are_named(calm_log, truth):
    f = calm_log.frame.copy()
    rng = np.random.default_rng(0)
    f.loc[rng.random(len(f)) < 0.05, ["u_mps", "v_mps"]] = np.nan
    gap = (f["time_s"] > 20.0) & (f["time_s"] < 30.0)  # a 10 s gap inside a steady run
    f = f[~gap].reset_index(drop=True)
    with pytest.warns(LogWarning, match=r"empty cells in u_mps \(\d+ rows\), v_mps"):
        res = idn.identify(ww.Log(f, dict(calm_log.metadata)), BASE)
    rel, _ = _errors(res, truth)
    assert max(abs(v) for v in rel.values()) < 0.05
    with pytest.raises(LogError, match="u_mps"):
        idn.identify(ww.Log(f.drop(columns=["u_mps"]), {}), BASE)
    with pytest.raises(idn.IdentificationError, match="segment"):
        idn.identify(ww.Log(f.drop(columns=["segment"]), {}), BASE)
    # a log of fixes alone (no SOG and COG): refused in one line naming what is expected
    no_velocity = f.copy()
    no_velocity[["u_mps", "v_mps"]] = np.nan
    with pytest.raises(idn.IdentificationError, match=r"have no values; expected the "
                                                      r"velocity over ground \(SOG") as e, \
            pytest.warns(LogWarning):
        idn.identify(ww.Log(no_velocity, dict(calm_log.metadata)), BASE)
    assert "\n" not in str(e.value)


def test_stepwise_thesis_procedure_is_as_good_as_its_damping_guess(calm_log, truth):
    """The thesis' steps take the damping as known (eq. 4.2) and so inherit its error (here
    10-16 %); the joint fit does not need that guess."""
    step = idn.identify(calm_log, BASE, method="stepwise").parameters.set_index("name")
    joint = idn.identify(calm_log, BASE).parameters.set_index("name")
    assert abs(step.loc["reverse_factor", "value"] / _value(truth, "reverse_factor") - 1) < 0.1
    for n in NON_DAMPING:
        e_step = abs(step.loc[n, "value"] / _value(truth, n) - 1)
        e_joint = abs(joint.loc[n, "value"] / _value(truth, n) - 1)
        assert e_step < 0.25, n
        assert e_joint <= e_step + 0.01, n


def test_trials_program_checklist_and_scenario():
    text = PROGRAM.checklist()
    for m in PROGRAM.manoeuvres:
        assert m.name in text
    scn = PROGRAM.scenario(seed=3)
    assert scn.open_loop is not None and len(scn.open_loop) == len(PROGRAM.manoeuvres)
    assert 5 * 60 < PROGRAM.duration_s < 15 * 60
    # fixed propellers and shaft speed: the Otter's program has no idle steps
    otter = idn.trials_program("otter")
    assert not [m for m in otter.manoeuvres if m.special and m.special.startswith("idle")]
    # the dock check of each steering sensor's zero, for the drives that steer, and only them
    assert "angle_offset_deg" in text and "port, stbd" in text
    assert "angle_offset_deg" not in otter.checklist()
    # and of each idle thrust, for the drives with a linear map (the otter's are quadratic)
    assert "idle_astern_n" in text and "idle thrust (for light" not in otter.checklist()
    # and where the GNSS antenna is, for every boat
    assert "gnss_antenna_m" in text and "gnss_antenna_m" in otter.checklist()


def test_a_boat_without_sway_force_holds_sway_at_the_base():
    """The Otter's fixed twin propellers make no sideways force: its sway parameters cannot be
    identified and are held, the rest is found (shaft-speed thrust maps, zero quadratic
    terms)."""
    otter = ww.load_vessel("otter")
    truth = perturbed_vessel(otter, np.random.default_rng(1), IDENTIFIABLE)
    log = idn.simulate_trials(idn.trials_program(otter), seed=0, truth=truth)
    res = idn.identify(log, otter)
    assert set(res.held) == {"mass_sway_kg", "sway_linear", "sway_quadratic"}
    tab = res.parameters.set_index("name")
    for n in ("thrust_gain", "astern_gain", "mass_yaw_kgm2", "surge_linear_ahead",
              "yaw_linear"):
        assert abs(tab.loc[n, "value"] / _value(truth, n) - 1) < 0.05, n
    assert "held at the base" in res.summary()


def test_a_bow_thruster_beside_the_main_drive_keeps_a_map_of_its_own():
    """A 7 m RIB: one outboard and an electric bow thruster (no idle thrust, as much thrust
    astern as ahead). Identification fits the outboard's map and the bow thruster's own
    gain and reverse factor from a base 10 % off in the outboard's gain; the bow thruster's
    idle thrusts stay 0. (One map shared by both drives, as before, gave the bow thruster
    the outboard's idle thrust and refused the trials.)"""
    from test_weather_heading import rib

    truth = ww.load_vessel(rib())
    d = rib()
    d["thrusters"][0]["map"] |= {"gain_n": 1.1 * 4500.0, "reverse_factor": 0.65}
    # 1.3 x 1.3 would pass the schema's largest reverse factor, 1.5: the check of each
    # parameter's excitation steps down instead
    d["thrusters"][1]["map"]["reverse_factor"] = 1.3
    base = ww.load_vessel(d)
    log = idn.simulate_trials(idn.trials_program(truth), seed=2, truth=truth)
    res = idn.identify(log, base)
    tab = res.parameters.set_index("name")
    assert "bow.gain_n" in tab.index and "bow.reverse_factor" in tab.index
    assert "bow.idle_ahead_n" not in tab.index and "bow.idle_astern_n" not in tab.index
    assert "one map per family of alike drives: main; bow" in res.summary()
    for name, true in (("thrust_gain", 4500.0), ("reverse_factor", 0.55),
                       ("idle_ahead_n", 250.0), ("idle_astern_n", 200.0),
                       ("bow.gain_n", 600.0), ("bow.reverse_factor", 1.0)):
        r = tab.loc[name]
        assert abs(r["value"] - true) < 0.025 * true, (name, r)
        assert abs(r["value"] - true) < 5.0 * r["std_error"], (name, r)
    main, bow = res.vessel.thrusters
    assert bow.map.idle_ahead_n == 0.0 and bow.map.idle_astern_n == 0.0
    assert bow.map.gain_n == pytest.approx(tab.loc["bow.gain_n", "value"])
    # each drive's gain uncertainty is its own parameter's standard error
    for t, name in ((main, "thrust_gain"), (bow, "bow.gain_n")):
        se = tab.loc[name, "std_error"] / tab.loc[name, "value"]
        assert t.resolved_uncertainty()["gain_rel"] == pytest.approx(se)


def _identified_from_a_base_off_per_drive(vessel: dict, maps: dict[str, tuple], seed: int):
    """The vessel's trials (calm, simulated on the vessel itself) identified from a base whose
    drives have the given map values, one per drive: (truth, base, result)."""
    truth = ww.load_vessel(vessel)
    d = copy.deepcopy(vessel)
    for key, values in maps.items():
        for t, x in zip(d["thrusters"], values, strict=True):
            t["map"][key] = x
    base = ww.load_vessel(d)
    log = idn.simulate_trials(idn.trials_program(truth), seed=seed, truth=truth)
    return truth, base, idn.identify(log, base)


def shafts_yacht() -> dict:
    """A 15 m motor yacht: twin fixed shafts, a bow and a stern thruster (electric)."""
    from test_weather_heading import held_out

    return held_out("yacht-15m")


def test_twin_shafts_with_bow_and_stern_thrusters_from_a_base_whose_drives_differ():
    """The twin shafts are one family (one map), the bow and the stern thruster one each
    (the yaw moment they must share tells their gains apart). The base is off per drive:
    the twins' gains 7 % and 6 % off in opposite senses, the thrusters' 1 % and 18 %. The
    twins share the fitted gain, so their base difference does not stay (kept as a ratio,
    it left the fit in a local minimum where the sway damping went to zero, and the trials
    were refused), and each thruster has its own gain and reverse factor."""
    truth, base, res = _identified_from_a_base_off_per_drive(
        shafts_yacht(), {"gain_n": (13000.0, 14850.0, 3040.0, 2060.0),
                         "reverse_factor": (0.54, 0.51, 0.93, 1.0)}, seed=3)
    tab = res.parameters.set_index("name")
    for name, true in (("thrust_gain", 14000.0), ("reverse_factor", 0.65),
                       ("bow.gain_n", 3000.0), ("stern.gain_n", 2500.0),
                       ("bow.reverse_factor", 1.0), ("stern.reverse_factor", 1.0)):
        r = tab.loc[name]
        assert abs(r["value"] - true) < max(4.0 * r["std_error"], 0.02 * true), (name, r)
    port, stbd, _, _ = res.vessel.thrusters
    assert port.map.gain_n == stbd.map.gain_n
    forces = idn.damping_forces(res.vessel) / idn.damping_forces(truth) - 1
    assert np.abs(forces).max() < 0.1, forces
    # held 120 deg off the weather, the identified boat's estimate against the base's
    scn = ww.load_scenario({
        "name": "yacht", "vessel": shafts_yacht(), "duration_s": 240.0, "seed": 4,
        "initial": {"heading_deg": 80.0}, "controller": {},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": 80.0}],
        "wind": {"speed_mps": 8.0, "from_deg": 200.0, "gust_std_mps": 0.8},
        "current": {"speed_mps": 0.2, "to_deg": 20.0},
        "waves": {"mean_force_n": 300.0, "from_deg": 200.0, "oscillation_std_n": 100.0}})
    hold = ww.simulate(scn)
    late = hold["time_s"].to_numpy() >= 60.0
    truth_deg = hold["true_weather_from_deg"].to_numpy()[late]

    def error(v) -> float:
        r = ww.estimate(hold.without_truth(), v, methods=["kalman"])["kalman"]
        return float(np.median(np.abs(circular_error_deg(r.weather_from_deg[late],
                                                         truth_deg))))

    assert error(res.vessel) < 0.5 * error(base)


def azimuth_ferry() -> dict:
    """A 40 m double-ended ferry: four azimuth thrusters with shaft-speed maps, a pair at
    each end."""
    from test_weather_heading import held_out

    return held_out("ferry-40m")


def test_an_azimuth_ferry_from_a_base_off_drive_by_drive():
    """Each end's pair of azimuths is a family with one gain; the azimuths are movable, so
    the second pair's gain is fitted on its own. The azimuths turn rather than reverse, so
    the trials never run one astern: the astern gain is held at the base, with the base's
    uncertainty. (Before, the trials were refused: for the astern gain no trial excites,
    and with that held, for the yaw damping, which the base's drive-by-drive ratios, kept in
    the fit, drove to zero.)"""
    _, base, res = _identified_from_a_base_off_per_drive(
        azimuth_ferry(), {"k_ahead_n_per_rpm2": (0.887, 0.770, 0.722, 1.043),
                          "k_astern_n_per_rpm2": (0.562, 0.710, 0.601, 0.474)}, seed=2)
    assert res.held == ["astern_gain"]
    tab = res.parameters.set_index("name")
    for name in ("thrust_gain", "az3+az4.k_ahead_n_per_rpm2"):
        assert abs(tab.loc[name, "value"] - 0.9) < 0.02 * 0.9, tab.loc[name]
    az = res.vessel.thrusters
    assert az[0].map.k_ahead_n_per_rpm2 == az[1].map.k_ahead_n_per_rpm2
    assert az[2].map.k_ahead_n_per_rpm2 == az[3].map.k_ahead_n_per_rpm2
    # the astern side is the base's, drive by drive, with the base's doubt
    assert [t.map.k_astern_n_per_rpm2 for t in az] == [0.562, 0.710, 0.601, 0.474]
    assert az[0].resolved_uncertainty()["reverse_factor_rel"] >= \
        base.thrusters[0].resolved_uncertainty()["reverse_factor_rel"]


def test_the_trials_constant_force_acts_as_the_waves_drift_on_the_hull():
    # a constant force along the body's y axis, on a hull that feels the waves' drift 3 times
    # as much abeam: the open-loop response's sway departs 3 times as fast (less as the
    # quadratic damping builds up) as on a hull with the ratio 1
    from windward import _core
    from windward.estimate import core_columns
    log = ww.simulate(ww.load_scenario("thesis-facing").with_changes(duration_s=10.0))
    cols = core_columns(log.without_truth(), BASE)
    seg = np.zeros(len(cols["time_s"]), dtype=np.int64)
    psi0 = float(cols["heading_rad"][0])
    sway = [-1000.0 * math.sin(psi0), 1000.0 * math.cos(psi0), 0.0]

    def v(k: float, force: list[float]) -> np.ndarray:
        vj = BASE.model_copy(update={"wave_drift_abeam_ratio": k}).to_core_json()
        return _core.trial_response(vj, cols, seg, [0.0, 0.0], [0.0, 0.0], [force])["v_mps"]

    still = v(1.0, [0.0, 0.0, 0.0])
    ratio = (v(3.0, sway) - still)[2:11] / (v(1.0, sway) - still)[2:11]
    assert np.all((ratio > 2.8) & (ratio < 3.01)), ratio
