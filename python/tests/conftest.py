"""Shared fixtures: the repository, and the `coincide` binary of the same build (make
test-python builds it first), run as a subprocess to compare the package against."""

from __future__ import annotations

import json
import os
import subprocess
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
BINARY = Path(os.environ.get("COINCIDE_BIN", ROOT / "target" / "debug" / "coincide"))


@dataclass
class Cli:
    code: int
    stdout: str
    stderr: str

    def json(self):
        return json.loads(self.stdout)

    @property
    def error(self) -> str:
        """The message after ``error: `` (the whole of stderr for a clap refusal, less
        its usage lines)."""
        text = self.stderr
        at = 0 if text.startswith("error: ") else text.find("\nerror: ") + 1
        text = text[at + len("error: "):] if text[at:].startswith("error: ") else text
        return text.split("\n\nUsage:")[0].rstrip()


@pytest.fixture(scope="session")
def cli():
    if not BINARY.exists():
        pytest.fail(f"{BINARY} is missing: run `cargo build --bin coincide` (make test-python does)")
    env = dict(os.environ, XDG_RUNTIME_DIR=os.environ.get("XDG_RUNTIME_DIR", "/tmp"))

    def run(*args: str) -> Cli:
        p = subprocess.run(
            [str(BINARY), *args], capture_output=True, text=True, env=env, cwd=ROOT, timeout=600
        )
        return Cli(p.returncode, p.stdout, p.stderr)

    return run


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
