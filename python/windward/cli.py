"""The ``windward`` command line.

Bad input ends with a one-line ``error: ...`` on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import json
import math
import shutil
import sys
from pathlib import Path
from typing import Annotated

import pandas as pd
import typer
from rich.console import Console
from rich.table import Table

from windward.config import load_scenario, load_vessel, scenario_presets, vessel_presets
from windward.errors import WindwardError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    help="windward: where the weather comes from, for boats holding station.",
)
# tables need ~100 columns; pipes and CI get that width instead of rich's default 80
_WIDTH = max(shutil.get_terminal_size((110, 24)).columns, 100)
out = Console(width=_WIDTH)
err = Console(stderr=True, width=_WIDTH)


def _say(msg: str) -> None:
    """One line of news on stderr, as it is (no markup: addresses carry brackets)."""
    err.print(msg, markup=False, highlight=False, soft_wrap=True)


def _stoppable() -> None:
    """Ctrl-C and a service manager's SIGTERM stop ``live`` and ``replay`` cleanly, also when
    they were started with SIGINT ignored (as a shell starts a background job): asyncio then
    cancels the running task and the command exits 0."""
    import signal

    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, lambda *_: signal.raise_signal(signal.SIGINT))


def _fail(e: Exception) -> None:
    err.print(f"error: {e}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


def _at_least(option: str, value: int | None, low: int) -> None:
    """Refuses an integer option below ``low`` in one line."""
    if value is not None and value < low:
        raise WindwardError(f"{option}: {value} is not usable; expected a whole number >= {low}")


PICTURE_SUFFIXES = (".png", ".pdf", ".svg")


def _picture_path(option: str, path: Path | None) -> None:
    if path is not None and path.suffix.lower() not in PICTURE_SUFFIXES:
        raise WindwardError(f"{option} {str(path)!r}: suffix {path.suffix!r}; expected one of "
                            f"{', '.join(PICTURE_SUFFIXES)}")


def _output_path(option: str, path: Path) -> None:
    if path.suffix.lower() not in (".parquet", ".csv"):
        raise WindwardError(f"{option} {str(path)!r}: expected a .parquet or .csv file")
    if path.is_dir():
        raise WindwardError(f"{option} {str(path)!r}: is a directory; expected a file path")


@app.command()
def simulate(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or scenario .toml")],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="log file, .parquet or .csv")
    ] = Path("log.parquet"),
    seed: Annotated[int | None, typer.Option(help="override the scenario's seed")] = None,
    feed_forward: Annotated[str | None, typer.Option(
        "--feed-forward", help="an estimator in the loop whose force the station keeper "
        "feeds forward (e.g. kalman); overrides the scenario's [controller] feed_forward")
    ] = None,
    heading_mode: Annotated[str | None, typer.Option(
        "--heading-mode", help="fixed or weather-optimal (the heading setpoint follows the "
        "in-loop estimate bow into the weather); overrides [controller] heading_mode")
    ] = None,
) -> None:
    """Run a scenario and write its log (with truth columns)."""
    from windward.sim import simulate as run

    try:
        _at_least("--seed", seed, 0)
        scn = load_scenario(scenario)
        if seed is not None:
            scn = scn.with_changes(seed=seed)
        changes = {k: v for k, v in (("feed_forward", feed_forward),
                                      ("heading_mode", heading_mode)) if v is not None}
        if changes:
            if scn.open_loop is not None:
                raise WindwardError(f"--{next(iter(changes)).replace('_', '-')}: scenario "
                                    f"{scn.name!r} is open loop; expected a station-keeping "
                                    "scenario")
            ctrl = (scn.controller.model_dump() if scn.controller else {}) | changes
            scn = scn.with_changes(controller=ctrl)
        _output_path("--output", output)
        with out.status(f"simulating {scn.name} ({scn.duration_s:g} s)"):
            log = run(scn)
        log.write(output)
    except WindwardError as e:
        _fail(e)
    s = log.summary()
    out.print(f"wrote {output}: {len(log)} rows x {len(log.columns)} columns")
    _print_summary(scn.name, s)


def _print_summary(name: str, s: dict[str, float]) -> None:
    table = Table(title=f"{name}: summary (truth)")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    labels = {
        "duration_s": ("duration", "{:.0f} s"),
        "hold_radius_p95_m": ("hold radius, 95th percentile", "{:.2f} m"),
        "hold_radius_max_m": ("hold radius, largest", "{:.2f} m"),
        "weather_from_deg": ("weather from (lumped force)", "{:.1f} deg"),
        "weather_force_n": ("weather force (60 s mean)", "{:.0f} N"),
        "saturated_share": ("allocation saturated", "{:.1%}"),
    }
    for key, (label, fmt) in labels.items():
        if key in s:
            table.add_row(label, fmt.format(s[key]))
    out.print(table)


def _fmt(v: float, unit: str = "") -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    if math.isinf(v):
        return "never"
    return f"{v:.1f}{unit}"


def _advice(final: dict) -> str:
    h, p = final.get("suggested_heading_deg", math.nan), final.get("thrust_saving_pct", math.nan)
    if not math.isfinite(h):
        return "–"
    if not math.isfinite(p):
        return f"{h:.0f}°"
    saving = round(p)  # a negative saving: the heading costs more (an azimuth boat, say)
    return f"{h:.0f}° {'−' if saving >= 0 else '+'}{abs(saving):.0f}%"


def _estimate_table(title: str, results: dict) -> Table:
    table = Table(title=title, caption="from, ±1σ, status: final estimate; median, p95: "
                  "|error| after convergence; →22.5°, →10°: time until the error stays within; "
                  "cover: share within ±1σ; advice: the heading with the bow into the weather, "
                  "and the summed thrust the model predicts it saves (+: costs; windward "
                  "commands nothing)")
    for col in ("method", "from", "±1σ", "status", "median", "p95", "→22.5°", "→10°", "cover"):
        table.add_column(col, justify="right" if col != "method" else "left", no_wrap=True,
                         min_width=len(max(results, key=len)) if col == "method" else None)
    table.add_column("advice", justify="right", min_width=10)  # may wrap when narrow
    for name, r in results.items():
        f = r.final()
        m = r.metrics()
        table.add_row(
            name, _fmt(f["weather_from_deg"], "°"), _fmt(f["sigma_deg"], "°"), f["status"],
            _fmt(m.get("median_error_deg", math.nan), "°"),
            _fmt(m.get("p95_error_deg", math.nan), "°"),
            _fmt(m.get("time_to_22_5_s", math.nan), " s"),
            _fmt(m.get("time_to_10_s", math.nan), " s"),
            _fmt(100 * m.get("coverage_1sigma", math.nan), " %"),
            _advice(f))
    return table


def _write_estimates(results: dict, path: Path) -> None:
    from windward.log import output_file

    _output_path("--output", path)
    frames = []
    for name, r in results.items():
        df = r.to_pandas()
        df.insert(0, "method", name)
        frames.append(df)
    table = pd.concat(frames, ignore_index=True)
    with output_file(path, "--output") as target:
        if path.suffix.lower() == ".parquet":
            table.to_parquet(target, index=False)
        else:
            table.to_csv(target, index=False, float_format="%.8g")


@app.command()
def estimate(
    log_path: Annotated[Path, typer.Argument(metavar="LOG", help="a log, .parquet or .csv")],
    vessel: Annotated[str, typer.Option("--vessel", help="vessel preset or .toml")],
    method: Annotated[str, typer.Option(
        "--method", help="comma-separated methods, or all")] = "all",
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="estimates, .parquet or .csv")] = None,
    plot: Annotated[Path | None, typer.Option("--plot", help="picture, .png")] = None,
    rls: Annotated[float | None, typer.Option(
        "--rls", help="RLS smoothing, forgetting factor per second (e.g. 0.95)")] = None,
    arx: Annotated[str | None, typer.Option(
        "--arx", help="ARX model file for the arx method")] = None,
    mapping: Annotated[Path | None, typer.Option(
        "--mapping", help="CSV mapping file, for a CSV from another source")] = None,
    fmt: Annotated[str, typer.Option(
        "--format", help="auto, log, nmea0183, nmea2000, signalk or ardupilot")] = "auto",
    wind_sensor: Annotated[bool, typer.Option(
        "--wind-sensor", help="kalman reads the anemometer's true wind (ref_wind_speed_mps, "
        "ref_wind_from_deg) and estimates only current and waves")] = False,
    thrust_scales: Annotated[bool, typer.Option(
        "--thrust-scales", help="kalman also learns a thrust scale per drive from the boat's "
        "heading changes (written as <id>_thrust_scale columns, the last shown)")] = False,
) -> None:
    """Estimate where the weather comes from, per method (logs: ours, NMEA, Signal K, CSV)."""
    from windward.estimate import estimate as run
    from windward.estimate import estimate_file
    from windward.readers import detect, import_log

    try:
        if output is not None:
            _output_path("--output", output)
        _picture_path("--plot", plot)
        if not log_path.is_file() and not (log_path.is_dir() and mapping is not None):
            import_log(log_path)  # names what is wrong with the path in one line
        kind = fmt if fmt != "auto" or mapping is not None else detect(log_path)
        with out.status(f"estimating {log_path.name}"):
            if mapping is None and kind == "log":  # our own schema: read block by block
                results = estimate_file(log_path, vessel, methods=method,
                                        rls_lambda_per_s=rls, arx=arx,
                                        wind_sensor=wind_sensor,
                                        thrust_scales=thrust_scales)
            else:
                log, _ = import_log(log_path, mapping=mapping, fmt=fmt)
                results = run(log, vessel, methods=method, rls_lambda_per_s=rls, arx=arx,
                              wind_sensor=wind_sensor, thrust_scales=thrust_scales)
        if output is not None:
            _write_estimates(results, output)
        if plot is not None:
            from windward.plot import plot_estimates

            plot_estimates(results, plot, title=f"{log_path.name}: weather from")
    except WindwardError as e:
        _fail(e)
    out.print(_estimate_table(f"{log_path.name}: where the weather comes from", results))
    for name, r in results.items():
        last = r.final()
        learnt = [(k.removesuffix("_thrust_scale"), v, last[k + "_sigma"])
                  for k, v in last.items() if k.endswith("_thrust_scale")]
        if learnt:
            out.print(f"{name} thrust scales (thrust = (1 + scale) x the model's): " + ", ".join(
                f"{t} {v:+.3f} +- {s:.3f}" for t, v, s in learnt))
    if output is not None:
        out.print(f"estimates: {output}")
    if plot is not None:
        out.print(f"picture: {plot}")


@app.command(name="import")
def import_(
    source: Annotated[Path, typer.Argument(
        help="NMEA 0183, NMEA 2000, Signal K or CSV log, or a folder of per-topic CSVs")],
    output: Annotated[Path, typer.Option("-o", "--output", help="log, .parquet or .csv")] = Path(
        "log.parquet"),
    mapping: Annotated[Path | None, typer.Option(
        "--mapping", help="CSV mapping file (TOML)")] = None,
    fmt: Annotated[str, typer.Option(
        "--format", help="auto, nmea0183, nmea2000, signalk or ardupilot")] = "auto",
    rate: Annotated[float, typer.Option(help="time base of the log, Hz")] = 10.0,
    thrusters: Annotated[str, typer.Option(
        help="thruster ids for engine/rudder instances 0, 1, ...")] = "port,stbd",
) -> None:
    """Read a real boat's log into windward's log schema."""
    from windward.readers import import_log

    try:
        _output_path("--output", output)
        log, rep = import_log(source, mapping=mapping, fmt=fmt, rate_hz=rate,
                              thrusters=tuple(t.strip() for t in thrusters.split(",")))
        log.write(output)
    except WindwardError as e:
        _fail(e)
    out.print(rep.summary(), markup=False, highlight=False)
    out.print(f"wrote {output}: {len(log)} rows x {len(log.columns)} columns")


@app.command()
def live(
    signalk: Annotated[str, typer.Option("--signalk", help="server, e.g. ws://127.0.0.1:3000")],
    vessel: Annotated[str, typer.Option("--vessel", help="vessel preset or .toml")],
    method: Annotated[str, typer.Option(
        help="estimator, a comma-separated list or all; the first is the one shown")] = "kalman",
    rate: Annotated[float, typer.Option(help="publishing rate, Hz")] = 2.0,
    duration: Annotated[float | None, typer.Option(help="stop after this many seconds")] = None,
    page: Annotated[bool, typer.Option("--page/--no-page", help="serve the live page")] = True,
    page_host: Annotated[str, typer.Option(
        help="address of the live page; 0.0.0.0 shows it to the boat's network")] = "127.0.0.1",
    page_port: Annotated[int, typer.Option(help="port of the live page (0: any)")] = 8765,
    token_file: Annotated[Path | None, typer.Option(
        help="where windward keeps its Signal K client id and token "
             "(default ~/.config/windward/signalk-tokens.json)")] = None,
) -> None:
    """Estimate live from a Signal K server, publish the estimate back, show the live page."""
    import asyncio

    from windward.live import run_live
    from windward.live_page import LivePage
    from windward.signalk import Access, TokenStore

    def show(e: dict) -> None:
        v = e["view"]
        d = "-" if v["weather_from_deg"] is None else f"{v['weather_from_deg']:6.1f}"
        s = "-" if v["sigma_deg"] is None else f"{v['sigma_deg']:5.1f}"
        more = "".join(f"  {o['method']} " + ("-" if o["weather_from_deg"] is None
                                               else f"{o['weather_from_deg']:.1f}")
                       for o in v["others"])
        h, p = v.get("suggested_heading_deg"), v.get("thrust_saving_pct")
        advice = "" if h is None else f"  bow {h:.0f} deg" + (
            "" if p is None else f" ({'saves' if p >= 0 else 'costs'} {abs(p):.0f} %)")
        err.print(f"t {v['time_s']:8.1f} s  weather from {d} deg +- {s}  {v['status']}"
                  f"{advice}{more}", highlight=False)

    async def main() -> object:
        if not (math.isfinite(rate) and 0 < rate <= 100):
            raise WindwardError(f"--rate: {rate} is not usable; expected a rate in (0, 100] Hz")
        if not 0 <= page_port <= 65535:
            raise WindwardError(f"--page-port: {page_port} is not usable; expected a port "
                                "from 0 to 65535")
        if duration is not None and not (math.isfinite(duration) and duration > 0):
            raise WindwardError(f"--duration: {duration} is not usable; expected seconds > 0")
        access = Access(signalk, role="live", store=TokenStore(token_file), say=_say)
        lp = LivePage(page_host, page_port) if page else None
        if lp is not None:
            await lp.start()
            _say(f"live page at {lp.url}")
        try:
            return await run_live(signalk, vessel, method=method, rate_hz=rate,
                                  duration_s=duration, on_estimate=show, access=access,
                                  page=lp, say=_say)
        finally:
            if lp is not None:
                await lp.stop()

    try:
        _stoppable()
        state = asyncio.run(main())
    except WindwardError as e:
        _fail(e)
    except KeyboardInterrupt:
        out.print("stopped")
        raise typer.Exit(code=0) from None
    out.print(f"stopped; {state.bad_messages} messages could not be parsed")


@app.command()
def replay(
    log_path: Annotated[Path, typer.Argument(metavar="LOG", help="a log to feed")],
    signalk: Annotated[str, typer.Option("--signalk", help="server, e.g. ws://127.0.0.1:3000")],
    vessel: Annotated[str, typer.Option("--vessel", help="vessel preset or .toml")],
    speed: Annotated[float, typer.Option(help="1 = real time, 10 = ten times faster")] = 1.0,
    token_file: Annotated[Path | None, typer.Option(
        help="where windward keeps its Signal K client id and token")] = None,
) -> None:
    """Feed a recorded or simulated log into a Signal K server as deltas."""
    import asyncio

    from windward.live import replay as run
    from windward.log import Log
    from windward.signalk import Access, TokenStore

    try:
        if not (math.isfinite(speed) and speed > 0):
            raise WindwardError(f"--speed: {speed} is not usable; expected a number > 0")
        log = Log.read(log_path)
        access = Access(signalk, role="replay", store=TokenStore(token_file), say=_say)
        _stoppable()
        n = asyncio.run(run(log.without_truth(), vessel, signalk, speed=speed, access=access,
                            say=_say))
    except WindwardError as e:
        _fail(e)
    except KeyboardInterrupt:
        raise typer.Exit(code=0) from None
    out.print(f"sent {n} deltas")


@app.command()
def trials(
    vessel: Annotated[str, typer.Option("--vessel", help="vessel preset or .toml")],
    output: Annotated[Path, typer.Option("-o", "--output", help="folder")] = Path("trials"),
    simulate_log: Annotated[bool, typer.Option(
        "--simulate", help="also run the trials in the simulator (trials.parquet)")] = False,
    seed: Annotated[int, typer.Option(help="seed of the programmed routine and simulation")] = 1,
) -> None:
    """Write the sea-trial program: a crew checklist and an open-loop scenario."""
    import tomli_w

    from windward.identify import simulate_trials, trials_program

    try:
        _at_least("--seed", seed, 0)
        if output.exists() and not output.is_dir():
            raise WindwardError(f"--output {str(output)!r}: is a file; expected a folder")
        prog = trials_program(vessel, seed=seed)
        output.mkdir(parents=True, exist_ok=True)
        (output / "checklist.md").write_text(prog.checklist())
        scn = prog.scenario_dict(seed=seed)
        (output / "trials-scenario.toml").write_text(tomli_w.dumps(scn))
        written = [output / "checklist.md", output / "trials-scenario.toml"]
        if simulate_log:
            with out.status("simulating the trials"):
                log = simulate_trials(prog, seed=seed)
            written.append(log.write(output / "trials.parquet"))
    except WindwardError as e:
        _fail(e)
    out.print(f"{len(prog.manoeuvres)} manoeuvres, {prog.duration_s / 60:.1f} minutes")
    for p in written:
        out.print(f"wrote {p}")


@app.command()
def identify(
    trial_logs: Annotated[list[Path], typer.Argument(metavar="TRIALS...", help="trial logs")],
    base: Annotated[str, typer.Option("--base", help="base vessel, preset or .toml")],
    output: Annotated[Path, typer.Option("-o", "--output", help="identified vessel .toml")] = Path(
        "boat.toml"),
    report: Annotated[Path | None, typer.Option("--report", help="report folder")] = None,
    method: Annotated[str, typer.Option(help="joint (default) or stepwise")] = "joint",
    arx_out: Annotated[Path | None, typer.Option(
        "--arx", help="also fit the 2x2 ARX model and write it here (.toml)")] = None,
    segment_from: Annotated[str | None, typer.Option(
        "--segment-from", help="cut the segments from this column's runs of one value "
        "(a mode or joystick signal, e.g. aux_mode) instead of the segment column")] = None,
    segment_min_s: Annotated[float, typer.Option(
        "--segment-min-s", help="shortest run that makes a segment, s")] = 5.0,
) -> None:
    """Identify a vessel from sea-trial logs (with a segment column, or --segment-from)."""
    from windward.identify import fit_arx, segments_from
    from windward.identify import identify as run
    from windward.log import Log

    try:
        if output.suffix.lower() != ".toml" or output.is_dir():
            raise WindwardError(f"--output {str(output)!r}: expected a .toml file path")
        logs = [Log.read(p) for p in trial_logs]
        if segment_from is not None:
            logs = [segments_from(lg, segment_from, min_duration_s=segment_min_s)
                    for lg in logs]
        with out.status("identifying"):
            res = run(logs, base, method=method, name=output.stem)
        res.write_vessel(output)
        if report is not None:
            res.report(report)
        if arx_out is not None:
            fit = fit_arx(logs, res.vessel)
            fit.write(arx_out, vessel=res.vessel.name)
    except WindwardError as e:
        _fail(e)
    out.print(res.summary(), markup=False, highlight=False)
    out.print(f"vessel: {output}")
    if report is not None:
        out.print(f"report: {report}")
    if arx_out is not None:
        out.print(f"ARX model: {arx_out} (order {fit.na}/{fit.nb}, validation simulation NRMSE "
                  f"u {fit.validation['sim_u']:.2f}, v {fit.validation['sim_v']:.2f})")


@app.command()
def calibrate(
    logs: Annotated[list[Path], typer.Argument(metavar="LOG...", help="station-keeping logs")],
    vessel: Annotated[str, typer.Option("--vessel", help="vessel preset or .toml")],
    output: Annotated[Path, typer.Option("-o", "--output", help="calibrated vessel .toml")] = Path(
        "calibrated.toml"),
    report: Annotated[Path | None, typer.Option("--report", help="report folder")] = None,
    one_weather: Annotated[bool, typer.Option(
        "--one-weather", help="the logs share one weather (holds at different headings on one "
                              "outing): the heading changes between them count too")] = False,
) -> None:
    """Fit the thrust map to ordinary station keeping with heading changes (no trials)."""
    from windward.identify import calibrate as run
    from windward.readers import import_log

    try:
        if output.suffix.lower() != ".toml" or output.is_dir():
            raise WindwardError(f"--output {str(output)!r}: expected a .toml file path")
        read = [import_log(p)[0] for p in logs]
        with out.status("calibrating"):
            res = run(read, vessel, name=output.stem, one_weather=one_weather)
        res.write_vessel(output)
        if report is not None:
            res.report(report)
    except WindwardError as e:
        _fail(e)
    out.print(res.summary(), markup=False, highlight=False)
    out.print(f"vessel: {output}")
    if report is not None:
        out.print(f"report: {report}")


@app.command()
def bench(
    output: Annotated[Path, typer.Option("-o", "--output", help="report folder")] = Path(
        "windward-bench"),
    quick: Annotated[bool, typer.Option("--quick", help="a representative subset")] = False,
    workers: Annotated[int | None, typer.Option(help="threads (default: all cores)")] = None,
    seed: Annotated[int, typer.Option(help="seed of the whole matrix")] = 0,
    seeds: Annotated[int | None, typer.Option(help="seeds per cell (default 2, quick 1)")] = None,
) -> None:
    """Run the benchmark matrix and write its report (report.md, cells.csv, pictures)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from windward.bench import run_bench, summary_table

    try:
        _at_least("--workers", workers, 1)
        _at_least("--seeds", seeds, 1)
        _at_least("--seed", seed, 0)
        if output.exists() and not output.is_dir():
            raise WindwardError(f"--output {str(output)!r}: is a file; expected a folder")
        with Progress(TextColumn("{task.description}"), BarColumn(),
                      TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                      console=err) as bar:
            tasks: dict[str, int] = {}

            def progress(what: str, i: int, n: int) -> None:
                if what not in tasks:
                    tasks[what] = bar.add_task(what, total=n)
                bar.update(tasks[what], completed=i, total=n)

            table = run_bench(output, quick=quick, workers=workers, seed=seed, seeds=seeds,
                              progress=progress)
    except WindwardError as e:
        _fail(e)
    s = summary_table(table)
    t = Table(title="benchmark summary (exact model; medians over cells)")
    t.add_column("method", no_wrap=True)
    for c in s.columns:
        t.add_column(str(c).replace(" [deg]", "").replace(" [s]", " s"), justify="right")
    for idx, row in s.iterrows():
        t.add_row(str(idx), *[_fmt(v) for v in row.values])
    out.print(t)
    out.print(f"report: {output / 'report.md'}")


@app.command()
def vessels(
    name: Annotated[str | None, typer.Argument(help="show this preset (or .toml) in full")] = None,
    core: Annotated[bool, typer.Option(
        "--core", help="the core's form (SI, radians, JSON): what the C ABI and the Signal K "
        "plugin read")] = False,
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="write it to this file instead of showing it (a .toml file: "
        "the vessel file's own form, to start a boat's description from a preset)")] = None,
) -> None:
    """List the built-in vessels, or show one."""
    try:
        if name is None and (core or output is not None):
            raise WindwardError("vessels: --core and --output need a vessel; expected "
                              "`windward vessels NAME --core -o vessel.json`")
        to_toml = output is not None and output.suffix.lower() == ".toml"
        if core and to_toml:
            raise WindwardError(f"--output: got {output}; expected a .json file with --core "
                                "(the core's form is JSON), or no --core for a vessel file")
        if name is not None and (core or output is not None):
            v = load_vessel(name)
            if to_toml:
                import tomli_w

                text = tomli_w.dumps(v.model_dump(mode="json", exclude_none=True)).rstrip()
            elif core:
                text = v.to_core_json()
            else:
                text = json.dumps(v.model_dump(mode="json"), indent=2)
            if output is None:
                out.print(text, markup=False, highlight=False, soft_wrap=True)
            else:
                from windward.log import output_file

                with output_file(output, "--output") as target:
                    target.write_text(text + "\n")
                out.print(f"wrote {output}")
            return
        if name is None:
            table = Table(title="built-in vessels")
            for col in ("name", "length", "mass", "thrusters", "description"):
                table.add_column(col)
            for n in vessel_presets():
                v = load_vessel(n)
                table.add_row(n, f"{v.length_m:g} m", f"{v.mass.mass_kg:g} kg",
                              ", ".join(t.id for t in v.thrusters), v.description)
            out.print(table)
        else:
            out.print_json(json.dumps(load_vessel(name).model_dump(mode="json")))
    except WindwardError as e:
        _fail(e)


@app.command()
def scenarios(
    name: Annotated[
        str | None, typer.Argument(help="show this built-in (or .toml) in full")
    ] = None,
    output: Annotated[Path | None, typer.Option(
        "-o", "--output", help="write it to this scenario file (.toml) instead of showing it, "
        "to start a scenario of one's own from")] = None,
) -> None:
    """List the built-in scenarios, or show one."""
    try:
        if output is not None:
            if name is None or output.suffix.lower() != ".toml":
                raise WindwardError(f"--output: got {output}; expected a .toml file and a "
                                    "scenario: `windward scenarios NAME -o mine.toml`")
            import tomli_w

            from windward.log import output_file

            scn = load_scenario(name)
            data = scn.model_dump(mode="json", exclude_none=True)
            # a preset boat by its name, any other inline, so that the file stands alone
            preset = scn.vessel.name in vessel_presets() and \
                load_vessel(scn.vessel.name) == scn.vessel
            data["vessel"] = scn.vessel.name if preset else scn.vessel.model_dump(
                mode="json", exclude_none=True)
            with output_file(output, "--output") as target:
                target.write_text(tomli_w.dumps(data))
            out.print(f"wrote {output}")
            return
        if name is None:
            table = Table(title="built-in scenarios")
            for col in ("name", "vessel", "duration", "description"):
                table.add_column(col)
            for n in scenario_presets():
                s = load_scenario(n)
                table.add_row(n, s.vessel.name, f"{s.duration_s:g} s", s.description)
            out.print(table)
        else:
            data = load_scenario(name).model_dump(mode="json")
            data["vessel"] = data["vessel"]["name"]
            out.print_json(json.dumps(data))
    except WindwardError as e:
        _fail(e)


@app.command()
def demo(
    output: Annotated[
        Path, typer.Option("-o", "--output", help="folder for the log and picture")
    ] = Path("windward-demo"),
    scenario: Annotated[str, typer.Option(help="scenario to run")] = "thesis-quarter-turn",
) -> None:
    """Simulate a station-keeping scenario, run every estimator on it, summarise and draw."""
    from windward.estimate import estimate as run_estimate
    from windward.plot import plot_estimates, plot_log
    from windward.sim import simulate as run

    try:
        scn = load_scenario(scenario)
        with out.status(f"simulating {scn.name}"):
            log = run(scn)
        log_path = log.write(output / f"{scn.name}.parquet")
        fig = plot_log(log, output / f"{scn.name}.png", title=f"{scn.name}: {scn.description}")
        with out.status("estimating"):
            results = run_estimate(log.without_truth(), scn.vessel, methods="all")
        truth = log["true_weather_from_deg"].to_numpy()
        for r in results.values():
            r.truth_from_deg = truth
        est_path = output / f"{scn.name}-estimates.parquet"
        _write_estimates(results, est_path)
        est_fig = plot_estimates(results, output / f"{scn.name}-estimates.png",
                                 title=f"{scn.name}: where the weather comes from")
    except WindwardError as e:
        _fail(e)
    _print_summary(scn.name, log.summary())
    out.print(_estimate_table(f"{scn.name}: estimates (from the log without truth)", results))
    out.print(f"log: {log_path}\npicture: {fig}\nestimates: {est_path}\n"
              f"estimates picture: {est_fig}")


def _show_warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Warnings as one line each on stderr (a log's values read as missing, ...)."""
    text = str(message).splitlines()[0] if str(message) else category.__name__
    err.print(f"warning: {text}", markup=False, highlight=False, soft_wrap=True)


def main() -> None:
    """Entry point of the ``windward`` script."""
    import warnings

    warnings.showwarning = _show_warning
    try:
        app()
    except WindwardError as e:  # a last guard: never a traceback for bad input
        err.print(f"error: {e}", markup=False, highlight=False, soft_wrap=True)
        sys.exit(2)
    except OSError as e:  # a path the system refuses (a full disk, no permission, ...)
        where = f"{e.filename}: " if e.filename else ""
        err.print(f"error: {where}{e.strerror or e}; expected a usable path", markup=False,
                  highlight=False, soft_wrap=True)
        sys.exit(2)


if __name__ == "__main__":
    main()
