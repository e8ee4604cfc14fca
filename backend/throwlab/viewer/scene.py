"""A throw's 3-D replay as a viser scene, recorded to a ``.viser`` file that viser's bundled web client plays
(``index.html?playbackPath=…``) with play/pause and a scrubber.

Everything comes from one throw of the output contract (docs/output_contract.md), nothing is recomputed:

- the arm: ``/world/upper_arm`` (a frame at the shoulder with the upper arm's attitude) and its child
  ``/world/upper_arm/forearm`` (at the elbow, ``[0, 0, −L_um]`` in the upper-arm frame, with the forearm's
  attitude relative to it), each with its segment and IMU — the scene tree mirrors the frames graph. The arm
  is animated by moving these two frames only (pose updates), never by rewriting geometry;
- the paths of the elbow and wrist (and the two IMUs), coloured by phase: cocking (before elbow extension
  starts), acceleration (elbow extension start → pronation end, seed §4.2.4), follow-through;
- the kinematic-chain timing on the wrist path: a marker where each rotation starts and peaks (seed Fig. 40);
- the arm's pose at the instant of peak elbow varus torque and of peak shoulder force, with force and torque
  arrows and a label with the value (seed Figs 44–45); ground grid and the target direction (+Y).

Display time runs ``slowdown`` times slower than the throw (a pitch's acceleration lasts ~30 ms); each
displayed frame shows one recorded sample, so a frame's wrist is exactly the core's wrist at that sample.
"""

from __future__ import annotations

import contextlib
import io
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

#: The ground is drawn this far below the shoulder's start (a standing adult's shoulder height; the IMUs
#: cannot see the ground).
GROUND_BELOW_SHOULDER_M = 1.4
PHASE_COLORS = {"cocking": (70, 130, 220), "acceleration": (220, 50, 40), "follow_through": (120, 170, 90)}
CHAIN = (("elbow_extension", "EXT", (240, 160, 0)), ("upper_arm_internal_rotation", "IR", (200, 0, 160)),
         ("forearm_pronation", "PRO", (0, 160, 160)))


@dataclass(frozen=True)
class SceneSettings:
    """fps: displayed frames per second; slowdown: display time / throw time; arrows: metres per newton and
    per newton-metre (500 N → 0.25 m, 50 N·m → 0.2 m)."""

    fps: float = 30.0
    slowdown: float = 4.0
    force_scale_m_per_n: float = 0.0005
    torque_scale_m_per_nm: float = 0.004


@dataclass(frozen=True)
class PeakPose:
    label: str
    time_s: float
    shoulder: np.ndarray
    elbow: np.ndarray
    wrist: np.ndarray
    arrows: tuple[tuple[np.ndarray, np.ndarray, tuple[int, int, int]], ...]   # (start, end, colour)
    text: str


@dataclass(frozen=True)
class ScenePlan:
    """What the recording draws, in global coordinates (m). F displayed frames, N samples."""

    upper_arm_length_m: float
    forearm_length_m: float
    frame_index: np.ndarray          # (F,) sample shown by each frame
    frame_sleep_s: np.ndarray        # (F,) display time to the next frame
    shoulder: np.ndarray             # (F, 3)
    upper_arm_wxyz: np.ndarray       # (F, 4) R_g_um
    forearm_wxyz_um: np.ndarray      # (F, 4) R_um_fm
    imu_um_in_um: np.ndarray         # (3,) upper-arm IMU in its segment frame
    imu_fm_in_fm: np.ndarray         # (3,) forearm IMU in its segment frame, from the elbow
    paths: dict[str, np.ndarray]     # "elbow", "wrist", "upper_arm_imu", "forearm_imu": (N, 3)
    phase: np.ndarray                # (N,) 0 cocking, 1 acceleration, 2 follow-through
    markers: tuple[tuple[str, np.ndarray, tuple[int, int, int]], ...]
    peak_poses: tuple[PeakPose, ...]


def _nearest(t: np.ndarray, when: float) -> int:
    return int(np.clip(np.searchsorted(t, when), 0, t.size - 1))


def plan_throw_scene(throw: dict, settings: SceneSettings = SceneSettings()) -> ScenePlan:
    """The scene of one throw (a dict in the output contract)."""
    t = np.asarray(throw["time_s"])
    traj = {k: np.asarray(v) for k, v in throw["trajectory_m"].items()}
    q_um = np.asarray(throw["attitude_wxyz"]["upper_arm"])
    q_fm = np.asarray(throw["attitude_wxyz"]["forearm"])
    R_um = Rotation.from_quat(q_um[:, [1, 2, 3, 0]])
    R_fm = Rotation.from_quat(q_fm[:, [1, 2, 3, 0]])
    L_um = float(np.median(np.linalg.norm(traj["elbow"] - traj["shoulder"], axis=1)))
    L_fm = float(np.median(np.linalg.norm(traj["wrist"] - traj["elbow"], axis=1)))
    # one displayed frame per 1/fps of display time, each showing a recorded sample
    step = 1.0 / (settings.fps * settings.slowdown)
    idx = np.unique(np.searchsorted(t, np.arange(t[0], t[-1], step)))
    idx = idx[idx < t.size]
    sleep = np.diff(t[idx], append=t[idx[-1]] + step) * settings.slowdown
    rel = (R_um[idx].inv() * R_fm[idx]).as_quat()[:, [3, 0, 1, 2]]
    q = throw.get("quality", {})
    accel = q.get("acceleration_phase_s")
    phase = np.zeros(t.size, dtype=np.int8)
    if accel:
        phase[t >= accel[0]] = 1
        phase[t > accel[1]] = 2
    markers = []
    for key, short, color in CHAIN:
        lobe = throw["timing"].get(key)
        if lobe:
            for what, when in (("start", lobe["start_s"]), ("peak", lobe["peak_s"])):
                markers.append((f"{short} {what}", traj["wrist"][_nearest(t, when)], color))
    k = throw.get("kinetics", {})
    peaks = []
    vec = k.get("vectors_g", {})
    for key, label, unit, joint in (("elbow_varus_torque_nm", "peak elbow varus torque", "N·m", "elbow"),
                                    ("shoulder_force_n", "peak shoulder force", "N", "shoulder")):
        if key not in k.get("peaks", {}):
            continue
        p = k["peaks"][key]
        i = _nearest(t, p["time_s"])
        arrows = []
        for vkey, scale, color in ((f"{joint}_force_n", settings.force_scale_m_per_n, (230, 120, 0)),
                                   (f"{joint}_torque_nm", settings.torque_scale_m_per_nm, (150, 0, 200))):
            if vkey in vec:
                origin = traj[joint][i]
                arrows.append((origin, origin + scale * np.asarray(vec[vkey][i]), color))
        peaks.append(PeakPose(label, float(t[i]), traj["shoulder"][i], traj["elbow"][i], traj["wrist"][i],
                              tuple(arrows), f"{label}: {p['value']:.0f} {unit}"))
    i0 = 0
    imu_um = R_um[i0].inv().apply(traj["upper_arm_imu"][i0] - traj["shoulder"][i0]) if "upper_arm_imu" in traj \
        else np.zeros(3)
    imu_fm = R_fm[i0].inv().apply(traj["forearm_imu"][i0] - traj["elbow"][i0]) if "forearm_imu" in traj \
        else np.zeros(3)
    return ScenePlan(
        upper_arm_length_m=L_um, forearm_length_m=L_fm, frame_index=idx, frame_sleep_s=sleep,
        shoulder=traj["shoulder"][idx], upper_arm_wxyz=q_um[idx], forearm_wxyz_um=rel,
        imu_um_in_um=imu_um, imu_fm_in_fm=imu_fm,
        paths={k2: traj[k2] for k2 in ("elbow", "wrist", "upper_arm_imu", "forearm_imu") if k2 in traj},
        phase=phase, markers=tuple(markers), peak_poses=tuple(peaks))


def suggested_camera(plan: ScenePlan) -> tuple[np.ndarray, np.ndarray]:
    """(position, look_at) for a side view from the throwing arm's side (seed Fig. 24), Z up."""
    wrist = plan.paths["wrist"]
    center = 0.5 * (wrist.min(axis=0) + wrist.max(axis=0))
    side = 1.0 if wrist[:, 0].mean() >= 0 else -1.0
    extent = float(np.max(wrist.max(axis=0) - wrist.min(axis=0)))
    return center + np.array([side * 0.95, -0.55, 0.25]) * max(extent, 0.8), center


def viewer_query(plan: ScenePlan, playback_url: str) -> str:
    """The query string for viser's client: the recording and a camera that frames the throw."""
    from urllib.parse import quote

    pos, look = suggested_camera(plan)
    vec = lambda v: ",".join(f"{x:.3f}" for x in v)  # noqa: E731
    return (f"playbackPath={quote(playback_url, safe='/')}&initialCameraPosition={vec(pos)}"
            f"&initialCameraLookAt={vec(look)}&initialCameraUp=0,0,1")


def _segments(points: np.ndarray) -> np.ndarray:
    return np.stack([points[:-1], points[1:]], axis=1)


def draw_ground(scene) -> None:
    """The ground grid (``GROUND_BELOW_SHOULDER_M`` below the shoulder's start) and the target direction (+Y)."""
    scene.add_grid("/world/grid", width=3.0, height=3.0, cell_size=0.25, section_size=1.0,
                   position=(0.0, 0.0, -GROUND_BELOW_SHOULDER_M))
    scene.add_arrows("/world/target", np.array([[[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]]), (40, 40, 40),
                     shaft_radius=0.008, head_radius=0.03, head_length=0.08)
    scene.add_label("/world/target/label", "to the target", position=(0.0, 1.05, 0.0))


def draw_path(scene, name: str, path: np.ndarray, phase: np.ndarray, thickness: float):
    """A path as line segments coloured by phase (``PHASE_COLORS``): path (N, 3) m, phase (N,) 0/1/2 (the
    segment from sample k to k+1 takes sample k's phase). Returns the handle."""
    colors = np.array([PHASE_COLORS["cocking"], PHASE_COLORS["acceleration"], PHASE_COLORS["follow_through"]],
                      dtype=np.uint8)
    seg_colors = np.repeat(colors[np.asarray(phase)[:-1]][:, None, :], 2, axis=1)
    return scene.add_line_segments(name, _segments(np.asarray(path)), seg_colors, thickness=thickness)


def draw_throw_marks(scene, plan: ScenePlan, root: str = "/world") -> None:
    """One throw's paths, chain markers and peak poses, under ``root`` (``{root}/paths/…``, ``{root}/chain/…``,
    ``{root}/peaks/…``): everything of the throw that does not move."""
    for name, path in plan.paths.items():
        draw_path(scene, f"{root}/paths/{name}", path, plan.phase, 0.004 if name.endswith("imu") else 0.01)
    for text, pos, color in plan.markers:
        slug = text.lower().replace(" ", "_")
        start = text.endswith("start")
        scene.add_icosphere(f"{root}/chain/{slug}", radius=0.018 if start else 0.012, color=color, position=pos)
        if start:  # peaks are the smaller spheres of the same colour; one label per rotation keeps it legible
            scene.add_label(f"{root}/chain/{slug}/label", text.split()[0], position=(0.0, 0.0, 0.035))
    for j, pose in enumerate(plan.peak_poses):
        slug = pose.label.replace(" ", "_")
        pts = np.stack([[pose.shoulder, pose.elbow], [pose.elbow, pose.wrist]])
        scene.add_line_segments(f"{root}/peaks/{slug}/arm", pts, (90, 90, 90), thickness=0.02)
        if pose.arrows:
            scene.add_arrows(f"{root}/peaks/{slug}/arrows", np.array([[a, b] for a, b, _ in pose.arrows]),
                             np.array([c for _, _, c in pose.arrows], dtype=np.uint8),
                             shaft_radius=0.006, head_radius=0.02, head_length=0.05)
        scene.add_label(f"{root}/peaks/{slug}/label", pose.text,
                        position=pose.elbow + np.array([0, 0, 0.15 + 0.1 * j]))


def draw_static(scene, plan: ScenePlan) -> None:
    """Ground, target, paths, chain markers and peak poses (everything that does not move)."""
    draw_ground(scene)
    draw_throw_marks(scene, plan)


def draw_arm(scene, plan: ScenePlan) -> tuple:
    """The two moving frames and their (fixed) segment geometry; returns the frame handles."""
    L_um, L_fm = plan.upper_arm_length_m, plan.forearm_length_m
    um = scene.add_frame("/world/upper_arm", axes_length=0.08, axes_radius=0.004,
                         position=plan.shoulder[0], wxyz=plan.upper_arm_wxyz[0])
    scene.add_cylinder("/world/upper_arm/segment", radius=0.04, height=L_um, color=(200, 170, 140),
                       position=(0.0, 0.0, -L_um / 2))
    scene.add_box("/world/upper_arm/imu", color=(30, 30, 30), dimensions=(0.04, 0.03, 0.012),
                  position=plan.imu_um_in_um)
    fm = scene.add_frame("/world/upper_arm/forearm", axes_length=0.08, axes_radius=0.004,
                         position=(0.0, 0.0, -L_um), wxyz=plan.forearm_wxyz_um[0])
    scene.add_cylinder("/world/upper_arm/forearm/segment", radius=0.032, height=L_fm, color=(220, 185, 150),
                       position=(0.0, 0.0, -L_fm / 2))
    scene.add_box("/world/upper_arm/forearm/imu", color=(30, 30, 30), dimensions=(0.04, 0.03, 0.012),
                  position=plan.imu_fm_in_fm)
    scene.add_icosphere("/world/upper_arm/forearm/wrist", radius=0.025, color=(240, 210, 180),
                        position=(0.0, 0.0, -L_fm))
    return um, fm


def record_throw_scene(throw: dict, settings: SceneSettings = SceneSettings()) -> bytes:
    """The ``.viser`` recording of one throw (module docstring). Starts a private viser server on a free
    loopback port only to serialise the scene; nothing is served."""
    import viser  # heavy: only here

    plan = plan_throw_scene(throw, settings)
    with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner even when not verbose
        server = viser.ViserServer(host="127.0.0.1", port=_free_port(), verbose=False)
    try:
        serializer = server.get_scene_serializer()
        draw_static(server.scene, plan)
        um, fm = draw_arm(server.scene, plan)
        for k in range(plan.frame_index.size):
            um.position = plan.shoulder[k]
            um.wxyz = plan.upper_arm_wxyz[k]
            fm.wxyz = plan.forearm_wxyz_um[k]
            serializer.insert_sleep(float(plan.frame_sleep_s[k]))
        return serializer.serialize()
    finally:
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def read_recording(data: bytes) -> dict:
    """Decode a ``.viser`` recording: ``{"durationSeconds", "messages": [(time_s, message dict)], …}``
    (viser's format: 8-byte size, zstd of [8-byte msgpack length, msgpack, binary buffers])."""
    import msgspec
    import zstandard

    size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=size)
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8:8 + n])
