"""The viewer against a running `lgrhp serve`: it joins a session, another client steps three
cycles, and the viewer's state follows them."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import urllib.request

import numpy as np
import pytest
from websockets.sync.client import connect

from conftest import REPO, run_viewer_cli
from lgrhp_viewer.__main__ import free_port
from lgrhp_viewer.protocol import LiveClient, Protocol, ProtocolError, fetch_schema, repo_schema


class Stepper:
    """The other client: a plain WebSocket client that creates a session and steps it."""

    def __init__(self, url: str, proto: Protocol):
        self.ws = connect(url, max_size=16 * 1024 * 1024)
        self.proto = proto
        self.received: list[dict] = []
        self.recv()  # hello

    def recv(self) -> dict:
        msg = self.proto.parse_server(self.ws.recv(timeout=120))
        self.received.append(msg)
        return msg

    def send(self, msg: dict) -> None:
        self.proto.check_client(msg)
        self.ws.send(json.dumps(msg))

    def until(self, kind: str) -> dict:
        while True:
            m = self.recv()
            if m["type"] == "error":
                raise AssertionError(m)
            if m["type"] == kind:
                return m


def test_served_schema_is_the_repo_file(server):
    assert fetch_schema(server.ws) == repo_schema(), (
        "the server serves another protocol schema than docs/protocol/ws-protocol.schema.json: "
        "is target/release/lgrhp older than the checkout? (cargo build --release -p lgrhp-cli)"
    )
    with urllib.request.urlopen(server.http + "/api/health") as r:
        assert json.loads(r.read())["protocol"] == 1


def test_viewer_follows_a_session(server, talos):
    import viser

    from lgrhp_viewer.scene import Viewer

    proto = Protocol(fetch_schema(server.ws))
    stepper = Stepper(server.ws, proto)
    stepper.send({"v": 1, "type": "create", "req": 1, "terrain_id": 2, "method": "lg-rhp", "cycles": 6})
    sid = stepper.until("session")["session"]

    vserver = viser.ViserServer(host="127.0.0.1", port=free_port("127.0.0.1"), verbose=False)
    viewer = Viewer(vserver, talos=talos)
    client = LiveClient(server.ws, session=sid, protocol=proto, on_change=viewer.show_session)
    try:
        client.start()
        assert client.state.session == sid and client.state.cycles == []
        assert client.wait_for(lambda s: s.clients == 2, 30)
        viewer.show_session("session", client.state)
        cycles = []
        for i in range(3):
            stepper.send({"v": 1, "type": "step", "req": 10 + i})
            m = stepper.until("cycle")
            assert m["cycle"]["index"] == i
            cycles.append(m)
            assert client.wait_for(lambda s, n=i + 1: len(s.cycles) == n, 60), f"the viewer did not get cycle {i}"
            # the viewer shows the new cycle: the start of its executed step, its plan
            assert client.wait_for(lambda s, i=i: viewer.frame is not None and viewer.frame.cycle == i, 30)
            assert viewer.frame.ik is not None and viewer.frame.ik.reached
        st = client.state
        assert [c.index for c in st.cycles] == [0, 1, 2]
        assert st.gaps == [] and st.seq == cycles[-1]["seq"]
        assert st.state["cycle"] == 3 and st.locked == cycles[-1]["state"]["locked"]
        for c, m in zip(st.cycles, cycles):
            np.testing.assert_allclose(c.plan.landings, m["cycle"]["plan"]["landings"])
            assert c.compute_s == m["cycle"]["compute_s"]
            # an LG-RHP session's cycles carry the oracle's local objective (the predicted target)
            assert c.local_objective is not None
            np.testing.assert_allclose(c.local_objective.landing, m["cycle"]["local_objective"]["landing"])
        ref = viewer.reference
        assert len(ref) == 3 and ref.duration == pytest.approx(sum(m["cycle"]["motion_s"] for m in cycles))
        assert viewer.frame.t == pytest.approx(ref.cycle_start[2])
        table = viewer.gui_table.content
        assert all(f"| {i} |" in table for i in range(3))
        # the terrain slabs the robot stepped on are faded
        assert vserver.scene.get_handle_by_name("/terrain/patch_000").opacity is not None
        # the stepper saw only schema-valid messages (parse_server checked each), numbered without gaps
        seqs = [m["seq"] for m in stepper.received if m["type"] not in ("hello", "session") and "seq" in m]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        # a reset from the other client: the viewer starts over
        stepper.send({"v": 1, "type": "reset", "req": 20})
        assert stepper.until("session")["reason"] == "reset"
        assert client.wait_for(lambda s: s.cycles == [] and viewer.reference is not None and viewer.reference.empty, 30)
        assert vserver.scene.get_handle_by_name("/com/executed") is None
    finally:
        client.close()
        viewer.close()
        vserver.stop()
        stepper.ws.close()


def test_unknown_session_is_a_clear_error(server):
    with pytest.raises(ProtocolError) as e:
        LiveClient(server.ws, session="s99999").start()
    assert "refused to join session s99999" in str(e.value)


def test_cli_live_and_unreachable(server):
    proto = Protocol(fetch_schema(server.ws))
    stepper = Stepper(server.ws, proto)
    stepper.send({"v": 1, "type": "create", "req": 1, "terrain_id": 1, "method": "long", "cycles": 3})
    sid = stepper.until("session")["session"]
    proc = subprocess.Popen(
        [sys.executable, "-m", "lgrhp_viewer", "--server", server.ws, "--session", sid, "--port", "0", "--no-robot"],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    lines: list[str] = []
    done = threading.Event()

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if "viser at" in line:
                done.set()
        done.set()

    threading.Thread(target=read, daemon=True).start()
    try:
        assert done.wait(120), proc.stderr.read()
        text = "".join(lines)
        assert f"following session {sid}" in text and "viser at http://127.0.0.1:" in text
        # the viewer joined: the stepper hears about a second client
        while stepper.until("clients")["clients"] != 2:
            pass
    finally:
        proc.terminate()
        proc.wait(timeout=30)
        stepper.ws.close()
    r = run_viewer_cli("--server", f"ws://127.0.0.1:{free_port('127.0.0.1')}/ws", "--no-robot")
    assert r.returncode == 2
    assert "cannot reach the lgrhp server" in r.stderr and "Traceback" not in r.stderr
    r = run_viewer_cli("--server", "http://127.0.0.1:8080/ws", "--no-robot")
    assert r.returncode == 2 and "ws://" in r.stderr


def test_token(token_server):
    from conftest import TOKEN

    # without the token: a clear error, before anything starts
    r = run_viewer_cli("--server", token_server.ws, "--no-robot")
    assert r.returncode == 2 and "401" in r.stderr and "--token" in r.stderr and "Traceback" not in r.stderr
    with pytest.raises(ProtocolError):
        fetch_schema(token_server.ws, "wrong-token-123")
    # with it: the schema (bearer) and the WebSocket (?token=) both work
    proto = Protocol(fetch_schema(token_server.ws, TOKEN))
    with LiveClient(token_server.ws, token=TOKEN, protocol=proto, create={"terrain_id": 1, "method": "long", "cycles": 2}) as client:
        assert client.state.session and client.state.terrain is not None
        client.request({"type": "step"})
        assert client.wait_for(lambda s: len(s.cycles) == 1, 60)
        assert client.state.cycles[0].executes
        with pytest.raises(ProtocolError) as e:
            client.request({"type": "run"})  # no "cycles": refused before it is sent
        assert "cycles" in str(e.value)
