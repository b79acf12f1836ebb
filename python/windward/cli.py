"""The ``windward`` command line.

Bad input ends with a one-line ``error: ...`` on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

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
out = Console()
err = Console(stderr=True)


def _fail(e: Exception) -> None:
    err.print(f"error: {e}", markup=False, highlight=False, soft_wrap=True)
    raise typer.Exit(code=2)


@app.command()
def simulate(
    scenario: Annotated[str, typer.Argument(help="built-in scenario name or scenario .toml")],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="log file, .parquet or .csv")
    ] = Path("log.parquet"),
    seed: Annotated[int | None, typer.Option(help="override the scenario's seed")] = None,
) -> None:
    """Run a scenario and write its log (with truth columns)."""
    from windward.sim import simulate as run

    try:
        scn = load_scenario(scenario)
        if seed is not None:
            scn = scn.with_changes(seed=seed)
        if output.suffix not in (".parquet", ".csv"):
            raise WindwardError(f"--output {str(output)!r}: expected a .parquet or .csv file")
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


@app.command()
def vessels(
    name: Annotated[str | None, typer.Argument(help="show this preset (or .toml) in full")] = None,
) -> None:
    """List the built-in vessels, or show one."""
    try:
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
) -> None:
    """List the built-in scenarios, or show one."""
    try:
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
    """Simulate a built-in station-keeping scenario, summarise it and draw it."""
    from windward.plot import plot_log
    from windward.sim import simulate as run

    try:
        scn = load_scenario(scenario)
        with out.status(f"simulating {scn.name}"):
            log = run(scn)
        log_path = log.write(output / f"{scn.name}.parquet")
        fig = plot_log(log, output / f"{scn.name}.png", title=f"{scn.name}: {scn.description}")
    except WindwardError as e:
        _fail(e)
    _print_summary(scn.name, log.summary())
    out.print(f"log: {log_path}\npicture: {fig}")


def main() -> None:
    """Entry point of the ``windward`` script."""
    try:
        app()
    except WindwardError as e:  # a last guard: never a traceback for bad input
        err.print(f"error: {e}", markup=False, highlight=False)
        sys.exit(2)


if __name__ == "__main__":
    main()
