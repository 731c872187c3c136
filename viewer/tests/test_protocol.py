"""Protocol parsing against the server's schema (docs/protocol/ws-protocol.schema.json, served at
GET /api/protocol/schema), offline."""

from __future__ import annotations

import json

import pytest

from lgrhp_viewer.protocol import Protocol, ProtocolError, SessionState, http_base, repo_schema, with_token
from lgrhp_viewer.record import load_record


@pytest.fixture(scope="module")
def proto() -> Protocol:
    return Protocol(repo_schema())


@pytest.mark.parametrize(
    "msg",
    [
        {"v": 1, "type": "create", "req": 1, "terrain_id": 1, "method": "lg-rhp", "cycles": 10},
        {"v": 1, "type": "edit", "req": 2, "edit": {"op": "tilt", "patch": 6, "kind": "X_positive", "angle": 0.2}},
        {"v": 1, "type": "step", "req": 3},
        {"v": 1, "type": "run", "req": 4, "cycles": 5},
        {"v": 1, "type": "join", "session": "s1"},
    ],
)
def test_valid_client_messages(proto, msg):
    assert proto.client_errors(msg) is None


@pytest.mark.parametrize(
    "msg, where",
    [
        ({"v": 2, "type": "step"}, ""),
        ({"v": 1, "type": "step", "extra": 1}, ""),
        ({"v": 1, "type": "run"}, ""),
        ({"v": 1, "type": "run", "cycles": 0}, ""),
        ({"v": 1, "type": "edit", "edit": {"op": "tilt", "patch": 1, "kind": "sideways", "angle": 0.1}}, ""),
        ({"v": 1, "type": "fly"}, ""),
    ],
)
def test_invalid_client_messages(proto, msg, where):
    assert proto.client_errors(msg) is not None
    with pytest.raises(ProtocolError):
        proto.check_client(msg)


def session_message(record_path, n_cycles: int, seq: int = 0) -> dict:
    """A `session` message built from a real record's terrain and cycles (the server's cycle form)."""
    rec = json.loads(record_path.read_text())
    cycles = []
    for c in rec["cycles"][:n_cycles]:
        res = c["result"]
        cycles.append(
            {
                "index": c["index"], "status": res["status"], "converged": res["status"] in ("converged", "near_optimal"),
                "compute_s": c["compute_s"], "budget_s": c["budget_s"], "online": c["online"], "motion_s": c["motion_s"],
                "iterations": res["iterations"], "swing": c["problem"]["swing"], "feet": c["problem"]["feet"],
                "horizon": list(range(c["index"], c["index"] + len(c["problem"]["horizon"]))), "plan": res["plan"],
            }
        )
    return {
        "v": 1, "type": "session", "req": 1, "session": "s9", "reason": "joined", "seq": seq, "terrain_id": 2,
        "terrain": rec["terrain"], "revision": 0, "config": rec["config"], "cycles": cycles,
        "state": {"cycle": n_cycles, "done": False, "stepping": False, "running": False, "locked": n_cycles}, "clients": 2,
    }


def test_server_messages_validate_and_apply(proto, record_lg):
    sess = session_message(record_lg, 2, seq=5)
    proto.check_server(sess)
    st = SessionState()
    assert st.apply(sess) == "session"
    assert st.session == "s9" and st.seq == 5 and len(st.cycles) == 2
    # the live cycles carry the same geometry as the record's
    ep = load_record(record_lg)
    for live, rec in zip(st.cycles, ep.cycles):
        for f in ("left", "right"):
            assert (live.patches[f].vertices == rec.patches[f].vertices).all()
        assert (live.plan.landings == rec.plan.landings).all()
    third = session_message(record_lg, 3)["cycles"][2]
    msg = {"v": 1, "type": "cycle", "session": "s9", "seq": 6, "cycle": third, "state": {"cycle": 3, "done": False, "stepping": False, "running": False, "locked": 3}, "done": False}
    proto.check_server(msg)
    assert st.apply(msg) == "cycle" and len(st.cycles) == 3 and st.gaps == []
    # a broadcast that skips a number is noticed
    clients = {"v": 1, "type": "clients", "session": "s9", "seq": 8, "clients": 1}
    proto.check_server(clients)
    st.apply(clients)
    assert st.gaps == [(7, 8)] and st.clients == 1


def test_bad_server_messages(proto, record_lg):
    sess = session_message(record_lg, 1)
    del sess["state"]
    assert "state" in proto.server_errors(sess)
    bad = session_message(record_lg, 1)
    bad["cycles"][0]["plan"]["knots"][0]["com"] = [0, 0]
    assert proto.server_errors(bad) is not None
    with pytest.raises(ProtocolError) as e:
        proto.parse_server("not json")
    assert "not JSON" in str(e.value)
    # unknown server fields are ignored (clients must ignore what they do not know)
    ok = {"v": 1, "type": "pong", "req": 3, "future_field": True}
    assert proto.server_errors(ok) is None


def test_urls():
    assert http_base("ws://127.0.0.1:8080/ws") == "http://127.0.0.1:8080"
    assert http_base("wss://example.invalid/ws") == "https://example.invalid"
    with pytest.raises(ProtocolError):
        http_base("http://127.0.0.1:8080/ws")
    assert with_token("ws://h/ws", "a b") == "ws://h/ws?token=a%20b"
