"""A mission whose targets are where the vehicle will be, uploaded with pymavlink: accepted,
and the vehicle says so in a STATUSTEXT (as `mission check` does), since such items complete
at once (QGroundControl's simple_square.plan, 20 m above home, is all such items here)."""

from __future__ import annotations

import time

import pytest

from mission_client import MAV, Item, connect, keepalive, start_autopilot, upload


@pytest.mark.timeout(120)
def test_upload_of_targets_within_the_acceptance_band_warns(balloon_bin, spawn, free_udp_port, tmp_path):
    gcs, sim = free_udp_port(), free_udp_port()
    ap = start_autopilot(spawn, balloon_bin, gcs, sim, tmp_path)
    m = connect(gcs)
    rel = MAV.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    items = [Item(0, MAV.MAV_CMD_NAV_TAKEOFF, rel, z=20.0)] + [Item(i, MAV.MAV_CMD_NAV_WAYPOINT, rel, z=20.0) for i in range(1, 5)]
    items.append(Item(5, MAV.MAV_CMD_NAV_WAYPOINT, rel, z=15_000.0))
    transfer = upload(m, items)
    assert transfer.result == MAV.MAV_MISSION_ACCEPTED, transfer
    # STATUSTEXT is sent in 50-character chunks; the upload may have seen some already.
    texts = list(transfer.statustexts)
    deadline = time.time() + 5
    while time.time() < deadline and not any("more mission items" in t for t in texts):
        keepalive(m)
        st = m.recv_match(type="STATUSTEXT", blocking=True, timeout=0.3)
        if st is not None:
            texts.append(st.text)
    joined = "".join(t.replace("\0", "") for t in texts)
    assert "mission item 0: target 30.0 m AMSL is within the 50 m acceptance band of home" in joined, texts
    # Three named (the first three of five), the rest counted: a STATUSTEXT each.
    assert any("2 more mission items" in t for t in texts), texts
    assert ap.alive()
