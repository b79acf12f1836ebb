"""The baseline's sigma holds what the method leaves out (issue 10: an estimate that is
wrong must say so). Statistical bounds over seeds, never one run."""

from __future__ import annotations

import numpy as np

import windward as ww
from windward.bench import Cell, scenario_of
from windward.estimate import circular_error_deg

SEEDS = range(6)


def _run(vessel: str, weather: str, relative_deg: float, seed: int, methods: list[str]):
    d = scenario_of(Cell(vessel, weather, relative_deg, seed), 0) | {"duration_s": 200.0}
    log = ww.simulate(ww.load_scenario(d))
    model = ww.load_vessel(vessel).exactly_known()
    return ww.estimate(log.without_truth(), model, methods=methods), log


def _ok_error_over_sigma(r, log) -> np.ndarray:
    late = (r.time_s > 90.0) & (r.status == "ok")
    err = np.abs(circular_error_deg(r.weather_from_deg[late],
                                    log["true_weather_from_deg"].to_numpy()[late]))
    return err / r.sigma_deg[late]


def test_the_otter_s_drift_is_in_the_baseline_s_sigma():
    """The otter cannot push sideways: it drifts until its hull's sway damping takes the
    weather's side force, and the mean actuator force is a few degrees off. Without the hull
    force in its sigma the baseline said ok at 300 sigma (coverage 0)."""
    cover, ratio = [], []
    for seed in SEEDS:
        res, log = _run("otter", "current", 0.0, seed, ["baseline"])
        m = res["baseline"]
        m.truth_from_deg = log["true_weather_from_deg"].to_numpy()
        cover.append(m.metrics()["coverage_1sigma"])
        ratio.append(np.median(_ok_error_over_sigma(m, log)))
    assert np.median(cover) > 0.5, cover
    assert max(ratio) < 3.0, ratio


def test_the_gain_free_baseline_is_no_surer_than_its_gap_to_the_model():
    """Facing the weather with a drive idling in gear the gain-free variant is far off; it
    must not say ok beyond 3 sigma on any seed."""
    for seed in SEEDS:
        res, log = _run("thesis-30ft", "aligned", 0.0, seed, ["baseline-gain-free"])
        ratio = _ok_error_over_sigma(res["baseline-gain-free"], log)
        assert len(ratio) == 0 or np.median(ratio) < 3.0, (seed, np.median(ratio))


def test_the_arx_method_is_no_surer_than_its_disagreement_with_the_baseline():
    """The ARX method's identified dynamics are a model of their own that the thrust map's
    uncertainty does not cover. On the cruiser, its ARX model fitted from simulated trials
    and the exact thrust model, it was 7-12 deg off with a sigma of 1-3 deg and ok (44
    cells of the bench beyond 3 sigma). The model-based baseline beside it bounds its sigma
    by what the two disagree beyond the baseline's own sigma."""
    from windward import identify as idn

    truth = ww.load_vessel("cruiser-50ft")
    trials = idn.simulate_trials(idn.trials_program(truth), seed=0, weather={
        "current": {"speed_mps": 0.07, "to_deg": 45.0},
        "wind": {"speed_mps": 0.9, "from_deg": 200.0}})
    arx = idn.fit_arx(trials, truth).to_core()
    ratios = []
    for seed in SEEDS:
        d = scenario_of(Cell("cruiser-50ft", "current", 90.0 + 180.0 * (seed % 2), seed), 0)
        log = ww.simulate(ww.load_scenario(d | {"duration_s": 200.0}))
        r = ww.estimate(log.without_truth(), truth.exactly_known(), methods=["arx"],
                        arx=arx)["arx"]
        ratio = _ok_error_over_sigma(r, log)
        ratios.append(float(np.median(ratio)) if len(ratio) else 0.0)
    assert max(ratios) < 3.0, ratios
