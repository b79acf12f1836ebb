"""Weather-optimal heading (issue 12, part 3): the heading setpoint follows the in-loop
estimate bow (or stern) into the weather, holds the position, does not chase gusts, and
needs far less thrust than holding beam-on."""

from __future__ import annotations

import numpy as np
import pytest
from test_feed_forward import calibrated_boat

import windward as ww
from windward.estimate import circular_error_deg


def beam_on(seed: int, mode: str = "fixed", offset: float = 0.0) -> ww.Scenario:
    """The calibrated thesis boat starting beam-on to moderate weather from 50 deg."""
    return ww.load_scenario({
        "name": "beam-on", "vessel": calibrated_boat(), "duration_s": 500.0, "seed": seed,
        "initial": {"heading_deg": 320.0},
        "controller": {"heading_mode": mode, "heading_offset_deg": offset},
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0, "heading_deg": 320.0}],
        "wind": {"speed_mps": 6.0, "from_deg": 50.0, "gust_std_mps": 1.0},
        "current": {"speed_mps": 0.3, "to_deg": 230.0},
        "waves": {"mean_force_n": 80.0, "from_deg": 50.0, "oscillation_std_n": 30.0}})


def summed_thrust_n(log: ww.Log, after_s: float) -> float:
    f = log.frame
    k = f["time_s"] >= after_s
    cols = [c for c in f.columns if c.startswith("true_") and c.endswith("_thrust_n")]
    return float(f.loc[k, cols].abs().sum(axis=1).mean())


@pytest.mark.parametrize("seed", [31, 32, 33])
def test_the_bow_turns_into_the_weather_and_the_thrust_falls(seed):
    fixed = ww.simulate(beam_on(seed))
    opt = ww.simulate(beam_on(seed, "weather-optimal"))
    f = opt.frame
    late = f["time_s"] >= 300.0
    # the bow ends within 15 deg of where the weather comes from (the truth)
    off = circular_error_deg(f["true_heading_deg"][late].to_numpy(),
                             f["true_weather_from_deg"][late].to_numpy())
    assert np.median(np.abs(off)) < 15.0, np.median(np.abs(off))
    # far less thrust than beam-on, for the same weather
    assert summed_thrust_n(opt, 300.0) < 0.6 * summed_thrust_n(fixed, 300.0)
    # the position is still held
    dist = np.hypot(f["true_north_m"], f["true_east_m"])[f["time_s"] >= 60.0]
    assert np.percentile(dist, 95) < 3.0
    # and the setpoint does not chase gusts once there: its travel over the last 200 s (gusts
    # of 1 m/s, the wind's direction wandering by 5 deg) is at most a couple of dead bands
    sp = f["setpoint_heading_deg"][late].to_numpy()
    travel = np.abs(circular_error_deg(sp[1:], sp[:-1])).sum()
    assert travel < 25.0, travel


def test_stern_to_turns_the_stern_into_the_weather():
    f = ww.simulate(beam_on(31, "weather-optimal", offset=180.0)).frame
    late = f["time_s"] >= 300.0
    off = circular_error_deg(f["true_heading_deg"][late].to_numpy() + 180.0,
                             f["true_weather_from_deg"][late].to_numpy())
    assert np.median(np.abs(off)) < 20.0


def test_fixed_heading_is_the_default_and_holds_the_setpoint():
    f = ww.simulate(beam_on(31)).frame
    assert "est_weather_from_deg" not in f.columns
    assert np.all(f["setpoint_heading_deg"] == 320.0)


def test_the_advice_predicts_the_saving_the_turn_then_gives():
    """Watching only (fixed heading, beam-on): windward estimate suggests the bow into the
    weather and predicts the summed-thrust saving; the weather-optimal run shows it."""
    from test_feed_forward import calibrated_boat as boat

    for seed in (34, 35):
        fixed = ww.simulate(beam_on(seed))
        r = ww.estimate(fixed.without_truth(), ww.load_vessel(boat()),
                        methods=["kalman"])["kalman"]
        f = r.final()
        assert f["status"] == "ok"
        truth = float(fixed["true_weather_from_deg"].iloc[-1])
        assert abs(circular_error_deg(np.array([f["suggested_heading_deg"]]),
                                      np.array([truth]))[0]) < 10.0
        turned = ww.simulate(beam_on(seed, "weather-optimal"))
        actual = 100.0 * (1.0 - summed_thrust_n(turned, 300.0) / summed_thrust_n(fixed, 300.0))
        # the prediction is the force's alone: bow-on the station keeper's own work against
        # the gusts and the waves' oscillation, a few per cent of the beam-on thrust, is left
        # out, so it says a little more than the turn gives (measured 96.9 against 91.5 %;
        # with the force kept as estimated it said 91.9 %)
        assert -1.0 < f["thrust_saving_pct"] - actual < 7.0, (f["thrust_saving_pct"], actual)
    # an estimate that is not ok gives no advice
    assert np.isnan(r.extra["suggested_heading_deg"][np.asarray(r.status != "ok")]).all()


def rib() -> dict:
    """A 7 m RIB with one steerable outboard and an electric bow thruster
    (tests/data/vessels/rib-7m.toml): held obliquely to the weather its sideways force needs a
    yaw moment (the outboard's steering limit ties its sideways force to its lengthwise one),
    which the weather's own moment supplies."""
    return held_out("rib-7m")


def held_out(name: str) -> dict:
    """A vessel unlike the presets, from tests/data/vessels (the tests and
    benchmarks/heldout_boats.py)."""
    import tomllib
    from pathlib import Path

    return tomllib.loads((Path(__file__).parent / "data/vessels" / f"{name}.toml").read_text())


@pytest.mark.parametrize("seed", [61, 62])
def test_a_single_outboard_with_a_bow_thruster_gets_advice_off_the_weather(seed):
    """Held 60 deg off the weather, the RIB's drives cannot make the force with no yaw
    moment; the advice still suggests a heading and a saving (the thrust now with the moment
    that suits the drives best). The heading puts the bow into the weather itself (the lumped
    force then from dead ahead; at 60 deg off the hull's sway damping turns the force 25 deg
    towards the beam), and the saving is near the one the turn gives (measured: heading 2 deg
    off, said 52-53 %, made 51-53 %)."""
    def run(mode: str) -> ww.Log:
        return ww.simulate(ww.load_scenario({
            "name": "rib", "vessel": rib(), "duration_s": 300.0, "seed": seed,
            "initial": {"heading_deg": 140.0}, "controller": {"heading_mode": mode},
            "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0,
                           "heading_deg": 140.0}],
            "wind": {"speed_mps": 5.0, "from_deg": 200.0, "gust_std_mps": 0.8},
            "current": {"speed_mps": 0.2, "to_deg": 20.0},
            "waves": {"mean_force_n": 40.0, "from_deg": 200.0, "oscillation_std_n": 20.0}}))

    fixed = run("fixed")
    r = ww.estimate(fixed.without_truth(), ww.load_vessel(rib()), methods=["kalman"])["kalman"]
    ok = np.asarray(r.status == "ok")
    assert ok[len(ok) // 2:].mean() > 0.9
    saving = r.extra["thrust_saving_pct"][ok]
    assert np.isfinite(saving).mean() > 0.95, np.isfinite(saving).mean()
    # the wind, the current and the waves all come from 200 deg; the force, at 60 deg off,
    # from about 225 (bow into that would leave the weather 25 deg on the other bow)
    off = circular_error_deg(r.extra["suggested_heading_deg"][ok], np.full(ok.sum(), 200.0))
    assert np.median(np.abs(off)) < 6.0, np.median(np.abs(off))
    turned = run("weather-optimal")
    # the force kept as estimated (the advice before) said 11 %
    actual = 100.0 * (1.0 - summed_thrust_n(turned, 150.0) / summed_thrust_n(fixed, 150.0))
    late = np.median(saving[len(saving) // 2:])
    assert abs(late - actual) < 8.0, (late, actual)


@pytest.mark.parametrize("seed", [41, 42, 43])
def test_the_hysteresis_holds_under_gusts(seed):
    """Strong gusts (35 % of the wind speed) swing the estimate; the heading setpoint starts
    a new turn no more than once a minute on average once it faces the weather."""
    d = beam_on(seed, "weather-optimal").model_dump(mode="python")
    d["wind"]["gust_std_mps"] = 2.0
    d["duration_s"] = 600.0
    log = ww.simulate(ww.load_scenario(d))
    f = log.frame
    late = f["time_s"] >= 240.0
    sp = np.unwrap(np.radians(f["setpoint_heading_deg"][late].to_numpy()))
    moving = np.abs(np.diff(sp)) > 1e-9
    starts = int(np.sum(moving[1:] & ~moving[:-1]))
    minutes = (f["time_s"][late].iloc[-1] - 240.0) / 60.0
    assert starts / minutes <= 1.0, (starts, minutes)


def wide_sigma_boat() -> dict:
    """The thesis boat told a wide idle-thrust uncertainty (3 % of each drive's largest
    thrust): holding beam-on its two drives push against each other in opposite gears, so the
    estimate's sigma is wider than the 30 deg of `ok` and its status `unobservable`."""
    d = calibrated_boat()
    for t in d["thrusters"]:
        top = ww.load_vessel("thesis-30ft").thrusters[0].map.max_thrust_ahead_n
        t["uncertainty"] |= {"idle_ahead_n": 0.03 * top, "idle_astern_n": 0.03 * top}
    return d


@pytest.mark.parametrize("seed", [51, 52, 53])
def test_an_estimate_wide_only_by_its_sigma_still_turns_the_bow(seed):
    """The heading follows an estimate whose sigma is wide (up to heading_max_sigma_deg)
    though its status is not ok: the first turn on it is what puts the drives to work
    together; a gate on `ok` alone left this boat beam-on for good."""
    d = beam_on(seed, "weather-optimal").model_dump(mode="python")
    d["vessel"] = wide_sigma_boat()
    f = ww.simulate(ww.load_scenario(d)).frame
    # the path under test: the setpoint turns on estimates that are unobservable by their
    # sigma (wider than 30 deg), by tens of degrees
    sp = f["setpoint_heading_deg"].to_numpy()
    step = np.abs(circular_error_deg(sp[1:], sp[:-1]))
    wide = ((f["est_status"] == 2) & (f["est_sigma_deg"] > 30.0)).to_numpy()[1:]
    assert step[wide].sum() > 20.0, step[wide].sum()
    late = f["time_s"] >= 300.0
    off = circular_error_deg(f["true_heading_deg"][late].to_numpy(),
                             f["true_weather_from_deg"][late].to_numpy())
    assert np.median(np.abs(off)) < 45.0, np.median(np.abs(off))
    d["controller"] = {}
    fixed = ww.simulate(ww.load_scenario(d))
    assert summed_thrust_n(ww.Log(f), 300.0) < 0.6 * summed_thrust_n(fixed, 300.0)


def test_no_weather_no_turn():
    """In calm water the estimated force is below the vessel's smallest meaningful one (its
    direction means nothing): the heading setpoint stays where it was."""
    d = beam_on(61, "weather-optimal").model_dump(mode="python")
    d["wind"]["speed_mps"] = 0.0
    d["wind"]["gust_std_mps"] = 0.0
    d["current"]["speed_mps"] = 0.0
    d["waves"]["mean_force_n"] = 0.0
    d["waves"]["oscillation_std_n"] = 0.0
    d["duration_s"] = 200.0
    f = ww.simulate(ww.load_scenario(d)).frame
    sp = f["setpoint_heading_deg"].to_numpy()
    assert np.max(np.abs(circular_error_deg(sp, np.full_like(sp, 320.0)))) < 1e-9


def supply_crossed(seed: int, heading_deg: float, mode: str = "fixed",
                   span_deg: float | None = None, duration_s: float = 600.0) -> ww.Scenario:
    """The supply vessel in a current from 90 deg with the wind 90 deg from it (from 180):
    weather whose resultant no heading meets bow-on for both."""
    controller: dict = {"heading_mode": mode}
    if span_deg is not None:
        controller["heading_least_thrust_span_deg"] = span_deg
    return ww.load_scenario({
        "name": "supply-crossed", "vessel": "supply", "duration_s": duration_s, "seed": seed,
        "initial": {"heading_deg": heading_deg}, "controller": controller,
        "setpoints": [{"time_s": 0.0, "north_m": 0.0, "east_m": 0.0,
                       "heading_deg": heading_deg}],
        "current": {"speed_mps": 0.5, "to_deg": 270.0, "speed_std_mps": 0.025},
        "wind": {"speed_mps": 10.0, "from_deg": 180.0, "gust_std_mps": 1.5}})


@pytest.mark.parametrize("seed", [41, 42, 43])
def test_the_least_thrust_heading_holds_nearly_as_cheaply_as_the_best_fixed_one(seed):
    """Bow into the resultant is not the cheapest hold when current and wind cross: the
    supply's hull lies far better bow-on to the current with the wind abeam. The search on
    the environment model's force (current, wind and residual turned with the hull) finds
    a heading within 20 % of the cheapest of 24 fixed headings (the truth, every 15 deg),
    where bow into the resultant alone needs at least a third more than the search."""
    start = 0.0  # the current on the beam, the wind from astern
    best_fixed = min(summed_thrust_n(ww.simulate(supply_crossed(seed, h, duration_s=300.0)),
                                     180.0) for h in np.arange(0.0, 360.0, 15.0))
    searched = ww.simulate(supply_crossed(seed, start, "weather-optimal"))
    resultant = ww.simulate(supply_crossed(seed, start, "weather-optimal", span_deg=0.0))
    t_search, t_resultant = summed_thrust_n(searched, 450.0), summed_thrust_n(resultant, 450.0)
    assert t_search < 1.2 * best_fixed, (t_search, best_fixed)
    assert t_resultant > 1.33 * t_search, (t_resultant, t_search)
    # the position is held no worse than bow into the resultant
    f, g = searched.frame, resultant.frame
    p95 = [float(np.percentile(np.hypot(x["true_north_m"], x["true_east_m"])[x["time_s"] >= 60],
                               95)) for x in (f, g)]
    assert p95[0] < 1.2 * p95[1] + 0.2, p95


def test_the_bow_into_the_weather_with_its_force_fed_forward_holds_tighter_than_beam_on():
    """Both uses of the estimate at once (``heading_mode = "weather-optimal"`` with
    ``feed_forward = "kalman"``) on the bench's payoff run of the supply vessel: beam-on to
    aligned weather that veers by 60° half way. Turning alone halves the hold's thrust but
    holds about as loosely as beam-on (the turns and the veer; median ratio about 1.0 on
    these seeds); with the force fed forward the hold p95 over the run falls below fixed on
    every seed (0.52-0.77 × on seeds 20-27). A statement over six seeds the bench does not
    use (its seeds are 0-5)."""
    from windward.bench import load_scenario, payoff_metrics, payoff_scenario

    seeds = range(40, 46)
    modes = ("fixed", "weather-optimal", "weather-optimal + feed-forward")
    runs = [(s, m) for s in seeds for m in modes]
    logs = ww.simulate_many([load_scenario(payoff_scenario("supply", "aligned", m, s, 0))
                             for s, m in runs])
    got = {r: payoff_metrics(lg) for r, lg in zip(runs, logs, strict=True)}
    ratio = {m: np.array([got[(s, m)]["hold_p95_m"] / got[(s, "fixed")]["hold_p95_m"]
                          for s in seeds]) for m in modes[1:]}
    both = "weather-optimal + feed-forward"
    assert np.all(ratio[both] < 1.0), ratio
    assert np.median(ratio[both]) <= 0.8, ratio
    assert np.median(ratio[both]) < np.median(ratio["weather-optimal"]) - 0.1, ratio
    thrust = [got[(s, both)]["thrust_hold_n"] / got[(s, "fixed")]["thrust_hold_n"]
              for s in seeds]
    assert np.median(thrust) <= 0.55, thrust
