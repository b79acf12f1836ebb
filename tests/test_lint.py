"""The code's own checks, run by the test command (issue 16): ruff over the Python (pinned in
the test extras, its rules chosen in pyproject.toml), and clippy with warnings as errors and
rustfmt over the core, where the toolchain has them."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(cmd: list[str]) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=False)


def test_ruff_finds_nothing():
    p = _run([sys.executable, "-m", "ruff", "check", "python/windward", "tests", "benchmarks",
              "scripts"])
    assert p.returncode == 0, p.stdout + p.stderr


def _cargo_has(tool: str) -> bool:
    return shutil.which("cargo") is not None and _run(["cargo", tool, "--version"]).returncode == 0


@pytest.mark.skipif(not _cargo_has("clippy"), reason="clippy is not installed "
                    "(rustup component add clippy)")
def test_clippy_finds_nothing_in_the_core():
    p = _run(["cargo", "clippy", "-q", "--release", "-p", "windward-core", "-p", "windward-ffi",
              "-p", "windward-node",
              "--all-targets",
              "--", "-D", "warnings"])
    assert p.returncode == 0, p.stderr[-4000:]


@pytest.mark.skipif(not _cargo_has("fmt"), reason="rustfmt is not installed "
                    "(rustup component add rustfmt)")
def test_the_rust_is_formatted():
    p = _run(["cargo", "fmt", "--all", "--check"])
    assert p.returncode == 0, p.stdout[-4000:]
