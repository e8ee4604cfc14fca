"""The live 3-D view. Pure part: what is drawn from a pose event and from a stored throw (layers 1 and 3:
known geometry, invariants). Viser part: a real viser server on loopback read back by a real websocket client
that decodes viser's wire format (tests/viewer/viser_wire.py) — the arm moves at display rate to the newest
pose, a throw's paths, timing bars and peak loads arrive and the next throw replaces them, a late viewer gets
the current scene, the events of a session drive it all."""

from __future__ import annotations

import asyncio
import copy
import socket
import threading
import time

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from throwlab.formats.results_json import session_to_dict
from throwlab.live.session import WAITING_OR_SETUP
from throwlab.motion.pipeline import analyze_session
from throwlab.motion.simulate import SimulationSettings, simulate_session
from throwlab.viewer.live_view import (
    LatestPose,
    LiveView,
    LiveViewSettings,
    arm_pose,
    neutral_pose,
    plan_live_throw,
    status_text,
    timing_bars,
)

from .viser_wire import SUBPROTOCOL, ViserWatcher


def _rot(wxyz) -> Rotation:
    w, x, y, z = wxyz
    return Rotation.from_quat([x, y, z, w])


@pytest.fixture(scope="module")
def throws():
    sim = simulate_session(SimulationSettings(fs_hz=500.0, n_throws=2, seed=61))
    return session_to_dict(analyze_session(sim.recording, sim.athlete))["throws"]


# ============================================================================================= pure part


def _random_poses(n: int, seed: int = 3) -> list[dict]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        d1, d2 = rng.normal(size=3), rng.normal(size=3)
        d1, d2 = d1 / np.linalg.norm(d1), d2 / np.linalg.norm(d2)
        elbow = 0.28 * d1
        out.append({"t_s": float(rng.uniform(0, 100)), "shoulder": [0.0, 0.0, 0.0], "elbow": elbow.tolist(),
                    "wrist": (elbow + 0.26 * d2).tolist()})
    # straight down (the neutral posture), straight up (the degenerate shortest arc), along the target
    out.append({"t_s": 1.0, "shoulder": [0, 0, 0], "elbow": [0, 0, -0.3], "wrist": [0, 0, -0.57]})
    out.append({"t_s": 2.0, "shoulder": [0, 0, 0], "elbow": [0, 0, 0.3], "wrist": [0, 0, 0.57]})
    out.append({"t_s": 3.0, "shoulder": [0, 0, 0], "elbow": [0, 0.3, 0], "wrist": [0, 0.3, 0.25]})
    return out


def test_each_segment_lies_along_minus_z_of_its_frame():
    for event in _random_poses(200):
        p = arm_pose(event)
        np.testing.assert_allclose(p.shoulder + _rot(p.upper_arm_wxyz).apply([0, 0, -p.upper_arm_length_m]),
                                   event["elbow"], atol=1e-9)
        np.testing.assert_allclose(p.elbow + _rot(p.forearm_wxyz).apply([0, 0, -p.forearm_length_m]),
                                   event["wrist"], atol=1e-9)
        assert abs(np.linalg.norm(p.upper_arm_wxyz) - 1) < 1e-12 and abs(np.linalg.norm(p.forearm_wxyz) - 1) < 1e-12


def test_the_neutral_posture_is_the_identity():
    p = neutral_pose(0.31, 0.26)
    np.testing.assert_allclose(p.upper_arm_wxyz, [1, 0, 0, 0])
    np.testing.assert_allclose(p.forearm_wxyz, [1, 0, 0, 0])
    assert p.upper_arm_length_m == pytest.approx(0.31) and p.forearm_length_m == pytest.approx(0.26)


@pytest.mark.parametrize("event", [
    {"t_s": 1.0, "shoulder": [0, 0, 0], "elbow": [0, 0, -0.3]},                              # no wrist
    {"t_s": 1.0, "shoulder": [0, 0, 0], "elbow": [0, 0, float("nan")], "wrist": [0, 0, -0.5]},
    {"t_s": 1.0, "shoulder": [0, 0], "elbow": [0, 0, -0.3], "wrist": [0, 0, -0.5]},
    {"t_s": 1.0, "shoulder": [0, 0, 0], "elbow": [0, 0, 0], "wrist": [0, 0, -0.5]},          # zero length
    {"t_s": 1.0, "shoulder": "here", "elbow": [0, 0, -0.3], "wrist": [0, 0, -0.5]},
])
def test_a_bad_pose_event_is_refused(event):
    with pytest.raises(ValueError):
        arm_pose(event)


def test_the_pose_slot_hands_out_only_the_newest_pose_once():
    slot = LatestPose()
    assert slot.take() is None
    poses = [arm_pose(e) for e in _random_poses(5)]
    for p in poses:
        slot.put(p)
    assert slot.take() is poses[-1]
    assert slot.take() is None
    assert slot.skipped == len(poses) - 1


def test_timing_bars_share_one_time_axis():
    s = LiveViewSettings(timing_origin_m=(0.0, -0.5, 1.0), timing_width_m=0.75, timing_bar_m=0.04)
    timing = {"elbow_extension": {"start_s": 10.10, "end_s": 10.16, "peak_s": 10.13},
              "upper_arm_internal_rotation": {"start_s": 10.13, "end_s": 10.20, "peak_s": 10.16},
              "forearm_pronation": {"start_s": 10.17, "end_s": 10.25, "peak_s": 10.21}}
    bars = timing_bars(timing, s)
    assert [b.short for b in bars] == ["EXT", "IR", "PRO"]
    per_s = 0.75 / 0.15                                     # the chain spans 10.10 … 10.25 s
    for b in bars:
        lobe = timing[b.key]
        assert b.size[1] == pytest.approx((lobe["end_s"] - lobe["start_s"]) * per_s)
        assert b.center[1] - b.size[1] / 2 == pytest.approx(-0.5 + (lobe["start_s"] - 10.10) * per_s)
    assert bars[0].center[1] - bars[0].size[1] / 2 == pytest.approx(-0.5)
    assert bars[-1].center[1] + bars[-1].size[1] / 2 == pytest.approx(-0.5 + 0.75)
    assert bars[0].center[2] > bars[1].center[2] > bars[2].center[2]
    assert [b.label for b in bars] == ["EXT 60 ms", "IR 70 ms", "PRO 80 ms"]
    # a missing rotation leaves its row empty; the others keep theirs
    without_ir = {k: v for k, v in timing.items() if k != "upper_arm_internal_rotation"}
    two = timing_bars(without_ir, s)
    assert [b.short for b in two] == ["EXT", "PRO"]
    assert two[1].center[2] == pytest.approx(bars[2].center[2])
    assert timing_bars({}, s) == ()


def test_a_stored_throw_becomes_paths_bars_and_peak_loads(throws):
    throw = throws[1]
    plan = plan_live_throw(throw, throw_id=42)
    assert plan.throw_id == 42 and plan.number == throw["index"] + 1 == 2
    np.testing.assert_array_equal(plan.shoulder_path, np.asarray(throw["trajectory_m"]["shoulder"]))
    assert {"elbow", "wrist"} <= set(plan.scene.paths)
    assert len(plan.timing) == sum(1 for k in ("elbow_extension", "upper_arm_internal_rotation",
                                                 "forearm_pronation") if throw["timing"].get(k))
    varus = throw["kinetics"]["peaks"]["elbow_varus_torque_nm"]["value"]
    assert f"Throw 2 · peak elbow varus torque {varus:.0f} N·m" in plan.caption
    assert any("varus" in p.label and p.arrows for p in plan.scene.peak_poses)
    assert plan.timing_title.startswith("kinematic chain, throw 2:")


def test_the_status_line_says_what_a_coach_needs():
    assert "waiting for the sensors" in status_text(None, None, False)
    line = status_text({"state": "streaming", "device": "reconnecting", "throws": 1}, "Throw 1 · x", False)
    assert "streaming" in line and "device reconnecting" in line and "1 throw" in line and "Throw 1 · x" in line
    assert "3 throws" in status_text({"state": "idle", "throws": 3}, None, False)
    waiting = status_text({"state": "streaming", "analysis": "waiting for the alignment trial"}, None, False)
    assert "The arm appears after the alignment trial" in waiting
    assert "alignment" not in status_text({"state": "streaming", "analysis": "ready: throws are analysed as they end"},
                                          None, False)
    with_setup = status_text({"state": "streaming", "analysis": WAITING_OR_SETUP}, None, False)
    assert "or with the first throw (the setup's alignment)" in with_setup
    assert status_text({"state": "streaming"}, "Throw 1", True).startswith("**Session ended.**")


# ============================================================================================= viser part


async def _watch(view: LiveView) -> ViserWatcher:
    return await asyncio.to_thread(ViserWatcher, f"ws://127.0.0.1:{view.port}")


async def _until(watcher: ViserWatcher, what, label: str, timeout: float = 20.0):
    return await asyncio.to_thread(watcher.wait_for, what, timeout, label)


def _elbow_path(n: int) -> list[dict]:
    """An arm raised forward, then sideways: n poses whose elbows are all different."""
    out = []
    for k in range(n):
        a = np.pi / 2 * k / max(n - 1, 1)
        elbow = 0.3 * np.array([np.sin(a) * 0.5, np.sin(a), -np.cos(a)])
        elbow *= 0.3 / np.linalg.norm(elbow)
        out.append({"type": "pose", "t_s": 0.01 * k, "shoulder": [0.0, 0.0, 0.0], "elbow": elbow.tolist(),
                    "wrist": (elbow + [0.0, 0.2, 0.17]).tolist()})
    return out


def test_the_arm_moves_to_the_newest_pose_at_display_rate():
    async def main():
        view = LiveView(1, LiveViewSettings(fps=20.0))
        await asyncio.to_thread(view.start)
        display = asyncio.create_task(view.run_display())
        watcher = await _watch(view)
        try:
            await _until(watcher, lambda w: "/world/live/forearm/wrist" in w.nodes, "the live arm")
            poses = _elbow_path(150)
            t0 = asyncio.get_running_loop().time()
            for k in range(0, len(poses), 10):        # bursts of 10 poses every 10 ms: ~1500 poses/s
                for e in poses[k:k + 10]:
                    view.put_pose(arm_pose(e))
                await asyncio.sleep(0.01)
            last = np.asarray(poses[-1]["elbow"])
            await _until(watcher, lambda w: np.allclose(w.nodes["/world/live/forearm"]["position"], last, atol=1e-9),
                         "the newest pose")
            elapsed = asyncio.get_running_loop().time() - t0
            updates = len(watcher.history["/world/live/forearm"]) - 1   # the first is the neutral arm
            assert 2 <= updates <= elapsed * 20.0 + 3, (updates, elapsed)
            assert updates < len(poses) / 2
            assert view.poses_skipped >= len(poses) - updates - 1
            # the drawn frame is the newest pose's: its segment ends at the wrist
            node = watcher.nodes["/world/live/forearm"]
            seg = watcher.nodes["/world/live/forearm/wrist"]["position"]
            np.testing.assert_allclose(node["position"] + _rot(node["wxyz"]).apply(seg), poses[-1]["wrist"], atol=2e-3)
        finally:
            watcher.close()
            view.stop()
            display.cancel()

    asyncio.run(main())


def test_a_throw_is_drawn_on_the_arm_and_the_next_one_replaces_it(throws):
    async def main():
        view = LiveView(2)
        await asyncio.to_thread(view.start)
        watcher = await _watch(view)
        try:
            await asyncio.to_thread(view.show_throw, throws[0], 7)
            need = {"/world/throw/paths/shoulder", "/world/throw/paths/elbow", "/world/throw/paths/wrist",
                    "/world/throw/timing/ext", "/world/throw/timing/ir", "/world/throw/timing/pro",
                    "/world/throw/peaks/peak_elbow_varus_torque/arrows", "/world/throw/chain/ext_start"}
            await _until(watcher, lambda w: need <= set(w.nodes), "the first throw's drawing")
            varus = throws[0]["kinetics"]["peaks"]["elbow_varus_torque_nm"]["value"]
            assert any(f"{varus:.0f} N·m" in t for t in watcher.labels())
            assert any(t.startswith("EXT ") and t.endswith(" ms") for t in watcher.labels())
            await _until(watcher, lambda w: any("Throw 1" in m for m in w.markdown.values()), "the caption")
            # the next throw, without a pronation lobe: its bar must not linger from the previous throw
            second = copy.deepcopy(throws[1])
            second["timing"].pop("forearm_pronation")
            await asyncio.to_thread(view.show_throw, second, 8)
            await _until(watcher, lambda w: any("Throw 2" in m for m in w.markdown.values()), "the second caption")
            await _until(watcher, lambda w: "/world/throw/timing/ext" in w.nodes
                         and "/world/throw/timing/pro" not in w.nodes, "the second throw's bars")
            assert "/world/throw/timing/pro" in watcher.removed
            assert view.throw_id == 8
        finally:
            watcher.close()
            view.stop()

    asyncio.run(main())


def test_a_sessions_events_drive_the_view_and_a_late_viewer_gets_the_current_scene(throws):
    async def main():
        view = LiveView(3, LiveViewSettings(fps=30.0))
        await asyncio.to_thread(view.start)
        display = asyncio.create_task(view.run_display())
        stored = {12: throws[1]}     # what the database has (a throw event without its result is looked up)
        gate = asyncio.Event()

        async def events():
            yield {"type": "status", "state": "streaming", "device": "connected", "throws": 0}
            for e in _elbow_path(40):
                yield e
                await asyncio.sleep(0.005)
            yield {"type": "throw", "id": 11, "index": 0, "result": throws[0]}
            yield {"type": "throw", "id": 11, "index": 0, "result": throws[0]}   # a repeat is not drawn twice
            yield {"type": "pose", "t_s": 5.0, "shoulder": [0, 0, 0], "elbow": [0, 0.3, 0], "wrist": [0, 0.3, 0.26]}
            yield {"type": "pose", "t_s": 5.1, "shoulder": [0, 0, 0], "elbow": [0, 0, float("nan")],
                   "wrist": [0, 0, 0]}                                     # bad: skipped, the view goes on
            await gate.wait()
            yield {"type": "throw", "id": 12, "index": 1}                  # from the database
            yield {"type": "throw", "id": 11, "index": 0, "result": throws[0]}   # older than the drawn one
            yield {"type": "ended", "job_id": 5}
            yield {"type": "throw", "id": 13, "index": 2, "result": throws[0]}   # after the end: ignored

        follow = asyncio.create_task(view.follow(events(), stored.get))
        early = await _watch(view)
        try:
            await _until(early, lambda w: "/world/throw/paths/wrist" in w.nodes and np.allclose(
                w.nodes["/world/live/forearm"]["position"], [0, 0.3, 0], atol=1e-9), "the throw and the last pose")
            assert any("streaming" in m for m in early.markdown.values())
            late = await _watch(view)      # connects after everything happened: the server replays the scene
            try:
                await _until(late, lambda w: "/world/throw/timing/ext" in w.nodes and np.allclose(
                    w.nodes["/world/live/forearm"]["position"], [0, 0.3, 0], atol=1e-9), "the replayed scene")
                assert len(late.history["/world/live/forearm"]) <= 2     # the current pose, not the whole history
            finally:
                late.close()
            gate.set()
            await asyncio.wait_for(follow, 20)
            assert view.ended and view.throw_id == 12
            await _until(early, lambda w: any("Session ended" in m for m in w.markdown.values()), "the end")
        finally:
            early.close()
            view.stop()
            display.cancel()

    asyncio.run(main())


def test_stopping_the_view_closes_its_viewers():
    async def main():
        view = LiveView(4)
        await asyncio.to_thread(view.start)
        watcher = await _watch(view)
        await _until(watcher, lambda w: "/world/grid" in w.nodes, "the ground")
        await asyncio.to_thread(view.stop)
        await _until(watcher, lambda w: w.close_code is not None, "the viewer's socket to close", timeout=10)
        view.stop()   # idempotent

    asyncio.run(main())


# ============================================================================================= the proxy


def _send_camera(watcher: ViserWatcher, position) -> None:
    """What viser's web client sends as soon as it has a camera (msgpack, as its worker encodes it)."""
    import msgspec

    watcher.ws.send(msgspec.msgpack.encode({
        "type": "ViewerCameraMessage", "wxyz": [1.0, 0.0, 0.0, 0.0], "position": list(position), "fov": 1.0,
        "near": 0.01, "far": 100.0, "image_height": 480, "image_width": 640, "look_at": [0.0, 0.0, 0.0],
        "up_direction": [0.0, 0.0, 1.0]}))


@pytest.fixture()
def proxied_view():
    """A started LiveView behind ``proxy_viser`` on a real uvicorn server (in this process, loopback)."""
    import uvicorn
    from starlette.applications import Starlette
    from starlette.routing import WebSocketRoute

    from throwlab.viewer.live_view import proxy_viser

    view = LiveView(5)
    view.start()

    async def endpoint(websocket):
        await proxy_viser(websocket, view)

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(Starlette(routes=[WebSocketRoute("/viser", endpoint)]), host="127.0.0.1",
                                           port=port, log_level="warning", lifespan="off"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert thread.is_alive() and time.monotonic() < deadline, "uvicorn did not start"
        time.sleep(0.02)
    yield view, f"ws://127.0.0.1:{port}/viser"
    view.stop()
    server.should_exit = True
    thread.join(timeout=10)


def test_the_proxy_relays_both_ways_and_closes_with_the_view(proxied_view):
    view, url = proxied_view
    watcher = ViserWatcher(url)
    try:
        # viser → browser: the scene arrives through the proxy, with viser's subprotocol
        watcher.wait_for(lambda w: "/world/live/forearm/wrist" in w.nodes and "/world/grid" in w.nodes, 20,
                         "the scene through the proxy")
        assert watcher.ws.subprotocol == SUBPROTOCOL
        # browser → viser: the viewer's camera reaches the viser server's client handle
        _send_camera(watcher, [1.5, -2.0, 0.75])
        deadline = time.monotonic() + 20
        while True:
            clients = list(view.server.get_clients().values())
            try:
                if clients and np.allclose(clients[0].camera.position, [1.5, -2.0, 0.75]):
                    break
            except Exception:   # no camera message handled yet
                pass
            assert time.monotonic() < deadline, "the camera message did not reach the viser server"
            time.sleep(0.05)
        # a pose drawn now still reaches the proxied viewer
        view._apply_pose(arm_pose({"t_s": 1.0, "shoulder": [0, 0, 0], "elbow": [0, 0.3, 0], "wrist": [0, 0.3, 0.25]}))
        watcher.wait_for(lambda w: np.allclose(w.nodes["/world/live/forearm"]["position"], [0, 0.3, 0]), 20,
                         "the pose through the proxy")
        # the view stops (the session ended): the browser's socket closes with 4410
        view.end()
        view.stop()
        watcher.wait_for(lambda w: w.close_code is not None, 20, "the proxied socket to close")
        assert watcher.close_code == 4410
    finally:
        watcher.close()


def test_a_viewer_leaving_closes_its_upstream_connection(proxied_view):
    view, url = proxied_view
    first, second = ViserWatcher(url), ViserWatcher(url)
    for k, w in enumerate((first, second)):
        w.wait_for(lambda w: "/world/grid" in w.nodes, 20, "the scene")
        _send_camera(w, [1.0 + k, -2.0, 0.5])     # viser counts a client once its camera is known
    deadline = time.monotonic() + 20
    while len(view.server.get_clients()) != 2:
        assert time.monotonic() < deadline, "two viewers were not both connected upstream"
        time.sleep(0.05)
    first.close()
    while len(view.server.get_clients()) != 1:
        assert time.monotonic() < deadline, "the upstream connection of the viewer who left stayed open"
        time.sleep(0.05)
    assert second.close_code is None
    second.close()


# ============================================================================================= the manager


@pytest.fixture()
def live_store(tmp_path):
    """A real SQLite store (migrated) with a left-handed athlete, a live session and its coach's scope."""
    from throwlab.services import athletes as athletes_svc
    from throwlab.services import live as live_svc
    from throwlab.services import teams as teams_svc
    from throwlab.services import users as users_svc
    from throwlab.services.scope import Scope
    from throwlab.store.db import Database, connect
    from throwlab.store.migrate import migrate

    conn = connect(tmp_path / "t.db")
    migrate(conn)
    conn.close()
    db = Database(tmp_path / "t.db")
    with db.write() as w:
        admin = users_svc.create_user_unchecked(w, "admin@test", "Admin", "admin", "admin-password-1")
        team = teams_svc.create_team_unchecked(w, "A", {})
        athlete = athletes_svc.create_athlete_unchecked(w, team["id"], "Lefty", {"handedness": "left"})
        row = live_svc.create_live(w, Scope(admin), tmp_path / "data", tmp_path / "data" / "live",
                                   athlete_id=athlete["id"], setup_id=None,
                                   recorded_at=None, notes="", ball_mass_kg=0.0)
    yield db, Scope(admin), int(row["id"]), tmp_path
    db.close()


def _store_throw(db, sid: int, throw: dict) -> int:
    """Store ``throw`` as a live throw of session ``sid``, as the hub does; returns its id."""
    import json
    import zlib

    from throwlab.jobs.metrics import throw_metrics
    from throwlab.jobs.worker import ThrowRow
    from throwlab.services import live as live_svc

    with db.write() as w:
        rows = live_svc.store_live_throws(w, sid, [ThrowRow(throw_metrics(throw), zlib.compress(
            json.dumps(throw).encode()))], "test (live)")
    return int(rows[0]["id"])


def test_views_start_for_the_first_viewer_and_stop_when_idle_or_ended(live_store, throws):
    from throwlab.api.live_hub import LiveHub
    from throwlab.viewer.live_view import DbThrows, LiveViewManager, check_viewable

    db, scope, sid, root = live_store
    stored = _store_throw(db, sid, throws[0])       # a throw recorded before anyone opened the view

    async def main():
        hub = LiveHub(db, raw=None, runner=None, data_dir=root / "data", live_dir=root / "data" / "live")
        await hub.start()
        manager = LiveViewManager(hub, DbThrows(db), LiveViewSettings(idle_stop_s=1.0, ended_linger_s=0.5,
                                                                      check_every_s=0.1))
        try:
            row = check_viewable(db, scope, sid)
            first = await manager.acquire(sid, hub.describe(row))
            second = await manager.acquire(sid)
            assert first is second and first.viewers == 2 and first.handedness == "left"
            watcher = await _watch(first)
            await _until(watcher, lambda w: any("waiting for the sensors" in m for m in w.markdown.values()),
                         "the session's state")
            await _until(watcher, lambda w: "/world/throw/timing/ext" in w.nodes, "the stored throw")
            assert first.throw_id == stored
            # the hub's events reach the view (a throw with its result, a pose)
            hub.publish(sid, {"type": "throw", "id": stored + 1, "index": 1, "result": throws[1]})
            hub.publish(sid, {"type": "pose", "t_s": 1.0, "shoulder": [0, 0, 0], "elbow": [0, 0.3, 0],
                              "wrist": [0, 0.3, 0.26], "moving": True})
            await _until(watcher, lambda w: "/world/throw/paths/wrist" in w.nodes and np.allclose(
                w.nodes["/world/live/forearm"]["position"], [0, 0.3, 0]) and any(
                "Throw 2" in m for m in w.markdown.values()), "the hub's throw and pose")
            assert first.throw_id == stored + 1
            # viewers leave: the view stays while one is connected, stops idle_stop_s after the last one left
            manager.release(first)
            await asyncio.sleep(1.5)
            assert manager.view(sid) is first
            manager.release(second)
            await _until(watcher, lambda w: w.close_code is not None, "the idle view to stop", timeout=15)
            assert manager.view(sid) is None and first.stopped
            watcher.close()
            # the next viewer gets a fresh view; the ended event stops it (after ended_linger_s)
            third = await manager.acquire(sid)
            assert third is not first and not third.stopped
            watcher = await _watch(third)
            hub.publish(sid, {"type": "ended", "job_id": 1})
            await _until(watcher, lambda w: w.close_code is not None, "the ended view to stop", timeout=15)
            assert third.ended and manager.view(sid) is None
            watcher.close()
        finally:
            await manager.close()
            await hub.stop()

    asyncio.run(main())


def test_only_viewers_of_the_session_may_watch_it(live_store, tmp_path):
    from throwlab.services import athletes as athletes_svc
    from throwlab.services import teams as teams_svc
    from throwlab.services import users as users_svc
    from throwlab.services.errors import NotFound
    from throwlab.services.scope import Scope
    from throwlab.viewer.live_view import check_viewable

    db, admin, sid, _ = live_store
    with db.write() as w:
        other_team = teams_svc.create_team_unchecked(w, "B", {})
        player = users_svc.create_user_unchecked(w, "p@test", "P", "player", "player-password-1")
        athletes_svc.create_athlete_unchecked(w, other_team["id"], "Other", {}, user_id=player.id)
        staff = users_svc.create_user_unchecked(w, "s@test", "S", "staff", "staff-password-1")
        team_a = w.execute("SELECT team_id FROM athletes a JOIN sessions s ON s.athlete_id = a.id WHERE s.id = ?",
                           (sid,)).fetchone()["team_id"]
        w.execute("INSERT INTO team_members (team_id, user_id) VALUES (?, ?)", (team_a, staff.id))
    assert check_viewable(db, Scope(staff), sid)["id"] == sid         # staff watch (they may not stream)
    with pytest.raises(NotFound):
        check_viewable(db, Scope(player), sid)                        # another team's player: as if absent
    with pytest.raises(NotFound):
        check_viewable(db, admin, sid + 1000)
