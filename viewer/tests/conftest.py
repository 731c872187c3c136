"""Shared fixtures: the lgrhp binary (built if missing), real episode records, a running server,
Talos, and the output directory of the screenshots (target/tmp/viewer-tests)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
import threading
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
OUT = REPO / "target" / "tmp" / "viewer-tests"


def lgrhp_binary() -> Path:
    exe = Path(os.environ.get("LGRHP_BIN", REPO / "target" / "release" / "lgrhp"))
    if not exe.is_file():
        cargo = shutil.which("cargo")
        if cargo is None:
            pytest.fail(f"{exe} is missing and cargo is not installed to build it")
        subprocess.run([cargo, "build", "--release", "-p", "lgrhp-cli"], cwd=REPO, check=True)
    assert exe.is_file(), f"{exe} was not built"
    return exe


@pytest.fixture(scope="session")
def lgrhp() -> Path:
    return lgrhp_binary()


@pytest.fixture(scope="session")
def out_dir() -> Path:
    OUT.mkdir(parents=True, exist_ok=True)
    return OUT


def make_record(lgrhp: Path, dest: Path, terrain: str, *method: str, cycles: int) -> Path:
    subprocess.run(
        [str(lgrhp), "episode", "--terrain", str(REPO / terrain), *method, "--cycles", str(cycles), "--out", str(dest), "--quiet"],
        cwd=REPO,
        check=True,
        capture_output=True,
    )
    return dest


@pytest.fixture(scope="session")
def record_lg(lgrhp, tmp_path_factory) -> Path:
    """A real LG-RHP episode record on the moderate demo terrain (4 cycles)."""
    return make_record(lgrhp, tmp_path_factory.mktemp("rec") / "lg.json", "terrains/demo/moderate.json", "--method", "lg-rhp", cycles=4)


@pytest.fixture(scope="session")
def record_long(lgrhp, tmp_path_factory) -> Path:
    """A real long-horizon (2 steps) record on the large-slope demo terrain (3 cycles)."""
    return make_record(
        lgrhp, tmp_path_factory.mktemp("rec") / "long.json", "terrains/demo/large-slope.json", "--method", "long", "--lookahead", "2", cycles=3
    )


@pytest.fixture(scope="session")
def record_slope(lgrhp, tmp_path_factory) -> Path:
    """A real LG-RHP record on the large-slope demo terrain far enough (8 cycles) to land on and
    leave its 22-degree patch."""
    return make_record(lgrhp, tmp_path_factory.mktemp("rec") / "slope.json", "terrains/demo/large-slope.json", "--method", "lg-rhp", cycles=8)


@pytest.fixture(scope="session")
def talos():
    from lgrhp_viewer.ik import Talos

    return Talos.load()


class Server:
    def __init__(self, proc: subprocess.Popen, http: str):
        self.proc = proc
        self.http = http
        self.ws = http.replace("http://", "ws://") + "/ws"


def start_server(lgrhp: Path, db: Path, *extra: str):
    """Start `lgrhp serve` on a free port; yields a Server, stops it afterwards."""
    proc = subprocess.Popen(
        [str(lgrhp), "serve", "--addr", "127.0.0.1:0", "--db", str(db), "--workers", "1", *extra],
        cwd=REPO,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    url: list[str] = []
    got = threading.Event()

    def read() -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            m = re.search(r"listening on (http://[0-9.]+:[0-9]+)", line)
            if m and not url:
                url.append(m.group(1))
                got.set()
        got.set()

    threading.Thread(target=read, daemon=True).start()
    got.wait(60)
    if not url:
        proc.kill()
        pytest.fail("lgrhp serve did not print its URL")
    try:
        yield Server(proc, url[0])
    finally:
        _stop(proc)


def _stop(proc: subprocess.Popen) -> None:
    proc.terminate()
    try:
        proc.wait(timeout=40)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.fixture(scope="session")
def server(lgrhp, tmp_path_factory):
    """A running `lgrhp serve` on a free port with a fresh database."""
    yield from start_server(lgrhp, tmp_path_factory.mktemp("db") / "viewer-test.sqlite")


TOKEN = "viewer-test-token-1"


@pytest.fixture(scope="module")
def token_server(lgrhp, tmp_path_factory):
    """A running `lgrhp serve` that requires the token TOKEN."""
    yield from start_server(lgrhp, tmp_path_factory.mktemp("db") / "token.sqlite", "--token", TOKEN)


def run_viewer_cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    """`python -m lgrhp_viewer ARGS` in a subprocess."""
    return subprocess.run([sys.executable, "-m", "lgrhp_viewer", *args], cwd=REPO, capture_output=True, text=True, timeout=timeout)
