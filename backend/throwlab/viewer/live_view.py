"""The live 3-D view of a live session (issue #6): one viser server per viewed session, on loopback only, fed
from the session's events (``LiveHub.subscribe``, docs/live_api.md). Browsers reach it only through the API's
websocket proxy (``api/routes/live_view.py`` → :func:`proxy_viser`), so its port is never exposed.

The scene (names mirror the frames, as in the recorded throw view of ``viewer/scene.py``):

- ``/world/grid``, ``/world/target``: the ground and the direction to the target (``scene.draw_ground``);
- ``/world/live/upper_arm``: a frame at the shoulder whose Z axis runs from the elbow to the shoulder (the
  upper-arm segment frame's Z; joint positions do not fix the twist about Z, so it is the shortest rotation
  from +Z), holding the segment (a cylinder along −Z) and the shoulder sphere; ``/world/live/forearm``: the
  same at the elbow, with the forearm, the elbow and the wrist spheres. The arm is moved by these two frames
  only, at most ``fps`` times a second, always to the newest pose: poses arriving within one display frame
  are coalesced (only the newest is drawn);
- ``/world/throw``: the last completed throw — the shoulder, elbow and wrist paths coloured by phase, the
  chain markers and the peak-load poses with their force/torque arrows (``scene.draw_throw_marks``), and the
  kinematic-chain timing bars above the arm (``/world/throw/timing/…``, seed Fig. 39 in 3-D). The next throw
  replaces it;
- ``gui_status``: one line for the coach (waiting / streaming, the last throw's numbers, ended).

Pure part (no viser, no I/O): :func:`arm_pose`, :class:`LatestPose`, :func:`timing_bars`,
:func:`plan_live_throw`, :func:`status_text`. Viser part: :class:`LiveView` (one session's server),
:class:`LiveViewManager` (start on the first viewer, stop when the session ends or no viewer has been connected
for ``idle_stop_s``), :func:`proxy_viser` (browser websocket ⇄ local viser server, both directions at once) and
:func:`check_viewable` (the access rule of the routes).
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import json
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any, AsyncIterator, Callable, Protocol

import numpy as np

from throwlab.live.session import WAITING, WAITING_OR_SETUP
from throwlab.services.errors import ServiceError
from throwlab.services.scope import Scope

from .scene import CHAIN, SceneSettings, ScenePlan, draw_ground, draw_path, draw_throw_marks, plan_throw_scene

log = logging.getLogger("throwlab.live_view")

ARM_COLORS = {"upper_arm": (200, 170, 140), "forearm": (220, 185, 150), "joint": (240, 210, 180)}
#: The arm drawn before the first pose arrives: hanging, elbow extended (the neutral posture), these long.
NEUTRAL_UPPER_ARM_M = 0.30
NEUTRAL_FOREARM_M = 0.27


@dataclass(frozen=True)
class LiveViewSettings:
    """fps: display rate, the most pose updates per second sent to viewers; idle_stop_s: a view no viewer has
    been connected to for this long is stopped; ended_linger_s: a view stays up this long after the session's
    ``ended`` event (so viewers read "ended") before it stops; check_every_s: how often the manager looks;
    relength_m: a segment's drawn length follows the pose when it differs by more than this;
    timing_origin_m: where (global frame, m) the timing bars' time axis starts; they run along +Y (toward the
    target) for timing_width_m over the chain's span, one row per rotation (timing_bar_m high, twice that
    apart), downwards; camera_m / look_at_m: the initial camera (right-handed thrower; mirrored in X for a
    left-hander), from the throwing arm's side and a little behind, Z up."""

    fps: float = 30.0
    idle_stop_s: float = 60.0
    ended_linger_s: float = 3.0
    check_every_s: float = 0.5
    relength_m: float = 0.005
    timing_origin_m: tuple[float, float, float] = (0.0, -0.5, 0.85)
    timing_width_m: float = 1.0
    timing_bar_m: float = 0.05
    camera_m: tuple[float, float, float] = (1.35, -0.6, 0.5)
    look_at_m: tuple[float, float, float] = (0.0, 0.25, 0.15)
    scene: SceneSettings = field(default_factory=SceneSettings)


# ============================================================================================= pure part


def _shortest_arc_wxyz(z_axis: np.ndarray) -> np.ndarray:
    """The rotation (wxyz) taking +Z onto the unit vector ``z_axis`` (3,) by the shortest arc; 180° about X
    when ``z_axis`` is −Z."""
    d = np.asarray(z_axis, dtype=float)
    w = 1.0 + d[2]
    if w < 1e-9:
        return np.array([0.0, 1.0, 0.0, 0.0])
    q = np.array([w, -d[1], d[0], 0.0])
    return q / np.linalg.norm(q)


@dataclass(frozen=True)
class ArmPose:
    """The arm at one instant, global frame, metres, shoulder at the origin (docs/live_api.md's pose event).

    ``upper_arm_wxyz`` is R_g_um of a frame at the shoulder with Z from the elbow to the shoulder,
    ``forearm_wxyz`` R_g_fm of a frame at the elbow with Z from the wrist to the elbow (twist: shortest arc
    from +Z, see the module docstring). Each segment lies along −Z of its frame, its length away."""

    t_s: float
    shoulder: np.ndarray            # (3,)
    elbow: np.ndarray               # (3,)
    wrist: np.ndarray               # (3,)
    upper_arm_length_m: float
    forearm_length_m: float
    upper_arm_wxyz: np.ndarray      # (4,)
    forearm_wxyz: np.ndarray        # (4,)


def arm_pose(event: dict) -> ArmPose:
    """The :class:`ArmPose` of a pose event ``{"t_s": s, "shoulder": [x, y, z], "elbow": …, "wrist": …}`` (m,
    global frame). ValueError for a missing joint, a wrong shape, a non-finite value or a zero-length
    segment."""
    try:
        t_s = float(event.get("t_s", math.nan))
        pts = [np.asarray(event[k], dtype=float) for k in ("shoulder", "elbow", "wrist")]
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"not a pose event: {e}") from None
    if any(p.shape != (3,) for p in pts) or not all(np.all(np.isfinite(p)) for p in pts):
        raise ValueError("a pose needs three finite (x, y, z) joints")
    shoulder, elbow, wrist = pts
    L_um, L_fm = float(np.linalg.norm(elbow - shoulder)), float(np.linalg.norm(wrist - elbow))
    if L_um < 1e-6 or L_fm < 1e-6:
        raise ValueError("a segment of the pose has zero length")
    return ArmPose(t_s, shoulder, elbow, wrist, L_um, L_fm,
                   _shortest_arc_wxyz((shoulder - elbow) / L_um), _shortest_arc_wxyz((elbow - wrist) / L_fm))


def neutral_pose(upper_arm_m: float = NEUTRAL_UPPER_ARM_M, forearm_m: float = NEUTRAL_FOREARM_M) -> ArmPose:
    """The arm hanging with the elbow extended (the segment frames equal ``g``), shoulder at the origin."""
    return arm_pose({"t_s": 0.0, "shoulder": [0.0, 0.0, 0.0], "elbow": [0.0, 0.0, -upper_arm_m],
                     "wrist": [0.0, 0.0, -upper_arm_m - forearm_m]})


class LatestPose:
    """Coalescing slot between the event stream and the display: :meth:`put` keeps only the newest pose,
    :meth:`take` hands it out once. ``skipped`` counts the poses replaced before anyone took them."""

    def __init__(self) -> None:
        self._pose: ArmPose | None = None
        self.skipped = 0

    def put(self, pose: ArmPose) -> None:
        if self._pose is not None:
            self.skipped += 1
        self._pose = pose

    def take(self) -> ArmPose | None:
        pose, self._pose = self._pose, None
        return pose


@dataclass(frozen=True)
class TimingBar:
    """One rotation's positive lobe (seed §4.2.4) as a box: from its start to its end (s, the throw's clock),
    drawn centred at ``center`` (3,) m with edge lengths ``size`` (3,) m; ``label`` e.g. ``"EXT 66 ms"``."""

    key: str
    short: str
    color: tuple[int, int, int]
    start_s: float
    end_s: float
    peak_s: float
    center: np.ndarray
    size: np.ndarray
    label: str


def timing_bars(timing: dict, settings: LiveViewSettings = LiveViewSettings()) -> tuple[TimingBar, ...]:
    """The timing bars of a throw's ``timing`` (output contract: ``{rotation: {"start_s", "end_s", "peak_s",
    …}}``) on one time axis from the first start to the last end, mapped onto ``timing_width_m`` along +Y
    from ``timing_origin_m``; rows in the order EXT, IR, PRO from the top. Missing lobes leave their row
    empty. () when there is no lobe."""
    lobes = [(key, short, color, timing.get(key)) for key, short, color in CHAIN]
    present = [lobe for *_, lobe in lobes if lobe]
    if not present:
        return ()
    t0 = min(lobe["start_s"] for lobe in present)
    span = max(max(lobe["end_s"] for lobe in present) - t0, 1e-6)
    x0, y0, z0 = settings.timing_origin_m
    per_s = settings.timing_width_m / span
    bars = []
    for row, (key, short, color, lobe) in enumerate(lobes):
        if not lobe:
            continue
        y_a, y_b = y0 + (lobe["start_s"] - t0) * per_s, y0 + (lobe["end_s"] - t0) * per_s
        z = z0 - row * 2.0 * settings.timing_bar_m
        length = max(y_b - y_a, 0.005)
        bars.append(TimingBar(key, short, color, float(lobe["start_s"]), float(lobe["end_s"]),
                              float(lobe["peak_s"]), np.array([x0, y_a + length / 2, z]),
                              np.array([0.012, length, settings.timing_bar_m]),
                              f"{short} {1000 * (lobe['end_s'] - lobe['start_s']):.0f} ms"))
    return tuple(bars)


@dataclass(frozen=True)
class LiveThrowPlan:
    """What the live view draws for one completed throw (global frame, m; N samples of the throw)."""

    throw_id: int
    number: int                     # 1-based, as the dashboard shows it
    scene: ScenePlan                # paths, chain markers, peak poses: the recorded view's plan
    shoulder_path: np.ndarray       # (N, 3)
    timing: tuple[TimingBar, ...]
    timing_title: str
    caption: str


def plan_live_throw(throw: dict, throw_id: int, settings: LiveViewSettings = LiveViewSettings()) -> LiveThrowPlan:
    """The live view's drawing of a throw (a dict in the output contract) stored as ``throw_id``."""
    plan = plan_throw_scene(throw, settings.scene)
    bars = timing_bars(throw.get("timing") or {}, settings)
    span_ms = 1000 * (max(b.end_s for b in bars) - min(b.start_s for b in bars)) if bars else 0.0
    number = int(throw.get("index", 0)) + 1
    peaks = (throw.get("kinetics") or {}).get("peaks") or {}
    varus = (peaks.get("elbow_varus_torque_nm") or {}).get("value")
    verdict = (throw.get("quality") or {}).get("verdict")
    parts = [f"Throw {number}"]
    if varus is not None:
        parts.append(f"peak elbow varus torque {varus:.0f} N·m")
    if verdict:
        parts.append(f"quality {verdict}")
    return LiveThrowPlan(throw_id=throw_id, number=number, scene=plan,
                         shoulder_path=np.asarray(throw["trajectory_m"]["shoulder"], dtype=float), timing=bars,
                         timing_title=f"kinematic chain, throw {number}: {span_ms:.0f} ms" if bars else "",
                         caption=" · ".join(parts))


def status_text(snapshot: dict | None, last_throw: str | None, ended: bool) -> str:
    """The view's one-line status (markdown) from a ``LiveSession`` dict (docs/live_api.md), the last throw's
    caption and whether the session ended."""
    if ended:
        return "**Session ended.** The throws are on the session page."
    state = (snapshot or {}).get("state") or "waiting"
    words = {"waiting": "waiting for the sensors", "streaming": "streaming", "idle": "the sensors went quiet"}
    line = f"**Live** · {words.get(state, state)}"
    device = (snapshot or {}).get("device")
    if device and device != "connected":
        line += f" · device {device}"
    n = (snapshot or {}).get("throws")
    if n is not None:
        line += f" · {n} throw{'s' if n != 1 else ''}"
    analysis = (snapshot or {}).get("analysis")
    if state == "streaming" and analysis == WAITING:
        line += ("  \nThe arm appears after the alignment trial: 3 s still in the neutral posture, 5 straight-arm "
                 "raises forward, still again")
    elif state == "streaming" and analysis == WAITING_OR_SETUP:
        line += "  \nThe arm appears after the alignment trial, or with the first throw (the setup's alignment)"
    if last_throw:
        line += f"  \nLast: {last_throw}"
    return line


# ============================================================================================= viser part


def _quiet(fn: Callable[[], Any]) -> Any:
    """Run ``fn`` with stdout captured: viser prints a banner and "Server stopped" even when not verbose."""
    with contextlib.redirect_stdout(io.StringIO()):
        return fn()


class LiveView:
    """One live session's 3-D view: a viser server on 127.0.0.1 (a free port) and the handles it moves.

    Use from one asyncio loop: :meth:`start` (blocking ~0.1 s: call it in a thread), then :meth:`put_pose`
    (any rate; coalesced), :meth:`run_display` (a task: draws the newest pose at most ``fps`` times a second),
    :meth:`show_throw` (blocking, tens of ms: in a thread), :meth:`set_status`, :meth:`end`, :meth:`stop`.
    :meth:`follow` maps a hub's event stream onto these."""

    def __init__(self, session_id: int, settings: LiveViewSettings = LiveViewSettings(),
                 handedness: str = "right") -> None:
        self.session_id = session_id
        self.settings = settings
        self.handedness = handedness
        self.server: Any = None
        self.port: int | None = None
        self.ended = False
        self.stopped = False
        self.viewers = 0
        self.idle_since = time.monotonic()
        self.poses_drawn = 0
        self.throw_id: int | None = None
        self._slot = LatestPose()
        self._pose_ready: asyncio.Event | None = None
        self._drawing = asyncio.Lock()
        self._handles: dict[str, Any] = {}
        self._lengths = (0.0, 0.0)
        self._snapshot: dict | None = None
        self._caption: str | None = None

    # ------------------------------------------------------------------------------------------ lifecycle

    def start(self) -> int:
        """Start the viser server and draw the ground and the neutral arm; returns the port."""
        import viser  # heavy: only here

        server = _quiet(lambda: viser.ViserServer(host="127.0.0.1", port=0, verbose=False))
        self.server = server
        self.port = int(server.get_port())
        server.gui.configure_theme(control_width="medium", show_logo=False,
                                   show_share_button=False)
        server.scene.set_up_direction("+z")
        side = np.array([-1.0 if self.handedness == "left" else 1.0, 1.0, 1.0])
        server.initial_camera.position = tuple(side * self.settings.camera_m)
        server.initial_camera.look_at = tuple(side * self.settings.look_at_m)
        server.initial_camera.up = (0.0, 0.0, 1.0)
        self._handles["gui_status"] = server.gui.add_markdown(status_text(None, None, False))
        draw_ground(server.scene)
        self._draw_arm(neutral_pose())
        return self.port

    def stop(self) -> None:
        """Stop the viser server (its viewers' connections close). Idempotent."""
        self.stopped = True
        if self._pose_ready is not None:
            self._pose_ready.set()
        if self.server is not None:
            server, self.server = self.server, None
            _quiet(server.stop)

    # ------------------------------------------------------------------------------------------ the arm

    def _draw_arm(self, pose: ArmPose) -> None:
        scene = self.server.scene
        L_um, L_fm = pose.upper_arm_length_m, pose.forearm_length_m
        h = self._handles
        h["upper_arm"] = scene.add_frame("/world/live/upper_arm", show_axes=False, position=pose.shoulder,
                                         wxyz=pose.upper_arm_wxyz)
        h["upper_arm_segment"] = scene.add_cylinder("/world/live/upper_arm/segment", radius=0.04, height=L_um,
                                                    color=ARM_COLORS["upper_arm"], position=(0.0, 0.0, -L_um / 2))
        scene.add_icosphere("/world/live/upper_arm/shoulder", radius=0.05, color=ARM_COLORS["joint"])
        h["forearm"] = scene.add_frame("/world/live/forearm", show_axes=False, position=pose.elbow,
                                       wxyz=pose.forearm_wxyz)
        h["forearm_segment"] = scene.add_cylinder("/world/live/forearm/segment", radius=0.032, height=L_fm,
                                                  color=ARM_COLORS["forearm"], position=(0.0, 0.0, -L_fm / 2))
        scene.add_icosphere("/world/live/forearm/elbow", radius=0.042, color=ARM_COLORS["joint"])
        h["wrist"] = scene.add_icosphere("/world/live/forearm/wrist", radius=0.032, color=ARM_COLORS["joint"],
                                         position=(0.0, 0.0, -L_fm))
        self._lengths = (L_um, L_fm)

    def _apply_pose(self, pose: ArmPose) -> None:
        h = self._handles
        with self.server.atomic():
            h["upper_arm"].position = pose.shoulder
            h["upper_arm"].wxyz = pose.upper_arm_wxyz
            h["forearm"].position = pose.elbow
            h["forearm"].wxyz = pose.forearm_wxyz
            L_um, L_fm = self._lengths
            if abs(pose.upper_arm_length_m - L_um) > self.settings.relength_m:
                L_um = pose.upper_arm_length_m
                h["upper_arm_segment"].height = L_um
                h["upper_arm_segment"].position = (0.0, 0.0, -L_um / 2)
            if abs(pose.forearm_length_m - L_fm) > self.settings.relength_m:
                L_fm = pose.forearm_length_m
                h["forearm_segment"].height = L_fm
                h["forearm_segment"].position = (0.0, 0.0, -L_fm / 2)
                h["wrist"].position = (0.0, 0.0, -L_fm)
            self._lengths = (L_um, L_fm)
        self.poses_drawn += 1

    def put_pose(self, pose: ArmPose) -> None:
        """Offer a pose; the display draws the newest one at its next frame."""
        self._slot.put(pose)
        if self._pose_ready is not None:
            self._pose_ready.set()

    @property
    def poses_skipped(self) -> int:
        return self._slot.skipped

    async def run_display(self) -> None:
        """Draw the newest pose, at most ``fps`` times a second, until stopped (run as a task)."""
        self._pose_ready = asyncio.Event()
        period = 1.0 / self.settings.fps
        while not self.stopped:
            await self._pose_ready.wait()
            self._pose_ready.clear()
            pose = self._slot.take()
            if pose is not None and self.server is not None:
                self._apply_pose(pose)
            await asyncio.sleep(period)

    # ------------------------------------------------------------------------------------------ throws, status

    def show_throw(self, throw: dict, throw_id: int) -> LiveThrowPlan:
        """Replace the drawn throw by this one (a dict in the output contract, stored as ``throw_id``)."""
        plan = plan_live_throw(throw, throw_id, self.settings)
        scene = self.server.scene
        with self.server.atomic():
            old = self._handles.pop("throw", None)
            if old is not None:
                old.remove()
            self._handles["throw"] = scene.add_frame("/world/throw", show_axes=False)
            draw_throw_marks(scene, plan.scene, root="/world/throw")
            draw_path(scene, "/world/throw/paths/shoulder", plan.shoulder_path, plan.scene.phase, 0.008)
            x0, y0, z0 = self.settings.timing_origin_m
            for bar in plan.timing:   # the labels in a column left of the time axis, one per row
                slug = f"/world/throw/timing/{bar.short.lower()}"
                scene.add_box(slug, color=bar.color, dimensions=tuple(bar.size), position=bar.center)
                scene.add_label(f"{slug}_label", bar.label, position=(x0, y0 - 0.06, bar.center[2]))
            if plan.timing:
                top = z0 + 2 * self.settings.timing_bar_m
                scene.add_label("/world/throw/timing/title", plan.timing_title,
                                position=(x0, y0 + self.settings.timing_width_m / 2, top))
        self.throw_id = throw_id
        self._caption = plan.caption
        self._update_status()
        return plan

    def set_status(self, snapshot: dict) -> None:
        """A ``LiveSession`` dict (status event)."""
        self._snapshot = snapshot
        if snapshot.get("state") == "ended":
            self.ended = True
        self._update_status()

    def end(self) -> None:
        """The session ended (its ``ended`` event)."""
        self.ended = True
        self._update_status()

    def _update_status(self) -> None:
        handle = self._handles.get("gui_status")
        if handle is not None and self.server is not None:
            handle.content = status_text(self._snapshot, self._caption, self.ended)

    async def follow(self, events: AsyncIterator[dict], load_throw: Callable[[int], dict | None]) -> None:
        """Apply a session's events until ``ended`` or the stream stops (then the view counts as ended), in
        ``LiveHub.subscribe``'s format: ``{"type": "pose", "t_s", "shoulder", "elbow", "wrist", …}``,
        ``{"type": "throw", …ThrowPublic, "result": contract throw}``, ``{"type": "status", …LiveSession}``,
        ``{"type": "ended", "job_id"}``. A throw is drawn from its ``result`` (else ``load_throw(throw_id)``,
        blocking, run in a thread) unless a later throw is drawn already. ``events.close()`` is called at
        the end when it has one (a hub ``Subscription``)."""
        try:
            async for event in events:
                if self.stopped:
                    return
                kind = event.get("type")
                if kind == "pose":
                    try:
                        self.put_pose(arm_pose(event))
                    except ValueError as e:
                        log.debug("live view %s: skipped a pose: %s", self.session_id, e)
                elif kind == "throw":
                    try:
                        await self.show_stored_throw(int(event["id"]), load_throw, event.get("result"))
                    except Exception:  # a throw that cannot be drawn must not stop the live view
                        log.exception("live view %s: could not draw throw %s", self.session_id, event.get("id"))
                elif kind == "status":
                    self.set_status(event)
                elif kind == "ended":
                    self.end()
                    return
        finally:
            close = getattr(events, "close", None)
            if callable(close):
                close()
            if not self.stopped:
                self.end()

    async def show_stored_throw(self, throw_id: int, load_throw: Callable[[int], dict | None],
                                result: dict | None = None) -> bool:
        """Draw throw ``throw_id`` (its contract dict ``result``, else ``load_throw(throw_id)``) unless it or a
        later one (higher id) is drawn already. True if drawn."""
        async with self._drawing:  # one drawing at a time, in id order
            if self.throw_id is not None and throw_id <= self.throw_id:
                return False
            throw = result if isinstance(result, dict) else await asyncio.to_thread(load_throw, throw_id)
            if throw is None or self.server is None:
                return False
            await asyncio.to_thread(self.show_throw, throw, throw_id)
            return True


# ============================================================================================= the manager


class Hub(Protocol):
    """What the live view needs of ``LiveHub`` (docs/live_api.md, "In the server process")."""

    def subscribe(self, session_id: int) -> AsyncIterator[dict]: ...

    def describe(self, row: Any) -> dict: ...


class DbThrows:
    """A session's stored throws and athlete, read from the server's database (``store.db.Database``) without
    a user's scope: the routes check the session's scope first."""

    def __init__(self, db: Any) -> None:
        self.db = db

    def result(self, session_id: int, throw_id: int) -> dict | None:
        """The throw's contract dict, if ``throw_id`` is a throw of ``session_id``."""
        import zlib

        with self.db.read() as r:
            row = r.execute("SELECT tr.encoding, tr.result FROM throw_results tr JOIN throws t ON t.id = tr.throw_id "
                            "WHERE t.id = ? AND t.session_id = ?", (throw_id, session_id)).fetchone()
        if row is None or row["encoding"] != "json+zlib":
            return None
        return json.loads(zlib.decompress(row["result"]))

    def latest(self, session_id: int) -> int | None:
        """The id of the session's last throw (None before the first)."""
        with self.db.read() as r:
            row = r.execute("SELECT id FROM throws WHERE session_id = ? ORDER BY idx DESC, id DESC LIMIT 1",
                            (session_id,)).fetchone()
        return None if row is None else int(row["id"])

    def handedness(self, session_id: int) -> str:
        with self.db.read() as r:
            row = r.execute("SELECT a.handedness FROM sessions s JOIN athletes a ON a.id = s.athlete_id "
                            "WHERE s.id = ?", (session_id,)).fetchone()
        return "left" if row is not None and row["handedness"] == "left" else "right"


def check_viewable(db: Any, scope: Scope, session_id: int) -> Any:
    """The live session (``services.live.LIVE_SELECT`` row) if the user may watch it: any role that sees the
    session. NotFound outside the scope or for a session not recorded live; ``services.live.Gone`` (410) once
    it ended (its throws are on the session page)."""
    from throwlab.services import live as live_svc

    with db.read() as r:
        row = live_svc.get_live(r, scope, session_id)
    if row["live_ended_at"] is not None:
        raise live_svc.Gone(f"live session {session_id} has ended; its throws are on the session page")
    return row


@dataclass
class _Running:
    view: LiveView
    tasks: list[asyncio.Task]


class LiveViewManager:
    """The live views of one server process: started on the first viewer (:meth:`acquire`), stopped when the
    session ends (after ``ended_linger_s``) or when no viewer has been connected for ``idle_stop_s``."""

    def __init__(self, hub: Hub, throws: DbThrows, settings: LiveViewSettings = LiveViewSettings()) -> None:
        self.hub, self.throws, self.settings = hub, throws, settings
        self._running: dict[int, _Running] = {}
        self._lock = asyncio.Lock()

    def view(self, session_id: int) -> LiveView | None:
        run = self._running.get(session_id)
        return None if run is None or run.view.stopped else run.view

    async def acquire(self, session_id: int, status: dict | None = None) -> LiveView:
        """The session's running view, counted as one more viewer until :meth:`release`; started now if
        needed, showing ``status`` (its ``LiveSession`` dict) until the first event. Check the session first
        (:func:`check_viewable`)."""
        async with self._lock:
            view = self.view(session_id)
            if view is None:
                view = await self._start(session_id, status)
            view.viewers += 1
            return view

    def release(self, view: LiveView) -> None:
        view.viewers = max(0, view.viewers - 1)
        if view.viewers == 0:
            view.idle_since = time.monotonic()

    async def _start(self, session_id: int, status: dict | None) -> LiveView:
        handedness = await asyncio.to_thread(self.throws.handedness, session_id)
        view = LiveView(session_id, self.settings, handedness)
        await asyncio.to_thread(view.start)
        if status is not None:
            view.set_status(status)
        load = lambda throw_id: self.throws.result(session_id, throw_id)  # noqa: E731
        run = _Running(view, [asyncio.create_task(view.run_display(), name=f"live-view-{session_id}-display"),
                              asyncio.create_task(view.follow(self.hub.subscribe(session_id), load),
                                                  name=f"live-view-{session_id}-events")])
        self._running[session_id] = run
        try:  # a viewer opening mid-session sees the last throw so far
            latest = await asyncio.to_thread(self.throws.latest, session_id)
            if latest is not None:
                await view.show_stored_throw(latest, load)
        except Exception:
            log.exception("live view %s: could not draw the session's last throw", session_id)
        run.tasks.append(asyncio.create_task(self._supervise(view), name=f"live-view-{session_id}-supervisor"))
        log.info("live view of session %s started on 127.0.0.1:%s", session_id, view.port)
        return view

    async def _supervise(self, view: LiveView) -> None:
        s = self.settings
        ended_at = None
        try:
            while not view.stopped:
                await asyncio.sleep(s.check_every_s)
                now = time.monotonic()
                if view.ended:
                    ended_at = ended_at if ended_at is not None else now
                    if now - ended_at >= s.ended_linger_s:
                        break
                elif view.viewers == 0 and now - view.idle_since >= s.idle_stop_s:
                    break
        finally:
            await self._stop(view)

    async def _stop(self, view: LiveView) -> None:
        run = self._running.get(view.session_id)
        if run is not None and run.view is view:
            del self._running[view.session_id]
        await asyncio.to_thread(view.stop)
        if run is not None:
            me = asyncio.current_task()
            for task in run.tasks:
                if task is not me:
                    task.cancel()
        log.info("live view of session %s stopped", view.session_id)

    async def close(self) -> None:
        """Stop every view (server shut-down)."""
        for run in list(self._running.values()):
            for task in run.tasks:
                task.cancel()
            await asyncio.to_thread(run.view.stop)
        self._running.clear()


# ============================================================================================= the proxy


WS_CLOSE = {401: 4401, 403: 4403, 404: 4404, 409: 4409, 410: 4410}


async def reject(websocket: Any, error: ServiceError) -> None:
    """Refuse a browser websocket the way the live API does: accept, then close with 4401/4403/4404/4410 and
    the reason (the viser client logs it)."""
    offered = list(websocket.scope.get("subprotocols") or [])
    await websocket.accept(subprotocol=offered[0] if offered else None)
    await websocket.close(code=WS_CLOSE.get(error.status_code, 4400), reason=error.detail[:120])


async def proxy_viser(websocket: Any, view: LiveView, open_timeout_s: float = 10.0) -> None:
    """Relay a browser's websocket (Starlette ``WebSocket``, not yet accepted) to the view's viser server on
    127.0.0.1 and back, both directions concurrently, frames unchanged (binary or text), until either side
    closes; then close the other. The browser's subprotocol (``viser-v<version>``) is passed on and the one
    viser picks is accepted. When the session ended, the browser's socket is closed with 4410."""
    from starlette.websockets import WebSocketDisconnect
    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed, InvalidHandshake

    offered = list(websocket.scope.get("subprotocols") or [])
    try:
        upstream = await connect(f"ws://127.0.0.1:{view.port}", subprotocols=offered or None, max_size=None,
                                 compression=None, open_timeout=open_timeout_s, ping_interval=None)
    except (OSError, InvalidHandshake, TimeoutError) as e:
        log.warning("live view %s: cannot reach its viser server: %s", view.session_id, e)
        await websocket.accept(subprotocol=offered[0] if offered else None)
        await websocket.close(code=1013, reason="the live view is restarting; try again")
        return
    await websocket.accept(subprotocol=upstream.subprotocol)

    async def down() -> None:
        async for message in upstream:
            if isinstance(message, bytes):
                await websocket.send_bytes(message)
            else:
                await websocket.send_text(message)

    async def up() -> None:
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return
            if message.get("bytes") is not None:
                await upstream.send(message["bytes"])
            elif message.get("text") is not None:
                await upstream.send(message["text"])

    tasks = [asyncio.create_task(down()), asyncio.create_task(up())]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for task in tasks:
            task.cancel()
        results = await asyncio.gather(*tasks, return_exceptions=True)
        for r in results:
            if isinstance(r, Exception) and not isinstance(r, (ConnectionClosed, WebSocketDisconnect, OSError,
                                                                RuntimeError)):
                log.warning("live view %s proxy: %r", view.session_id, r)
        await upstream.close()
        with contextlib.suppress(Exception):
            if view.ended or view.stopped:
                await websocket.close(code=4410, reason="the live session has ended")
            else:
                await websocket.close(code=1000)
