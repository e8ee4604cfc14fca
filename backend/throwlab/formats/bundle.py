"""Session bundles: the two IMU files of one throwing arm plus the athlete's ``session.json``.

A bundle is a folder or a ``.zip`` holding

- ``upper_arm.csv`` and ``forearm.csv``: x-io sensor CSV (:mod:`throwlab.formats.xio_csv`), any rows: each
  sensor's own samples, put on one clock by :func:`throwlab.motion.clock.on_one_clock` (the instants both hold,
  or the forearm interpolated when the stamps come from separate clocks; trimmed to the overlap);
  or instead ``live_stream.txt``: a recorded live stream in the line protocol (``docs/live_protocol.md``),
  both sensors in one file, as a live session stores it — read the way the live analysis read it
  (:mod:`throwlab.live.assemble`); its malformed lines are skipped and reported as warnings;
- ``session.json`` (optional): ``{"athlete": {...}}``, see :func:`athlete_from_json`;
- anything else (``calibration.json``, ``truth.json``, …): kept verbatim in ``raw_files``, not interpreted.

In a zip the files may also sit inside one top-level folder (what "compress this folder" produces).
"""

from __future__ import annotations

import json
import math
import os
import zipfile
import zlib
from dataclasses import dataclass
from difflib import get_close_matches
from pathlib import Path, PurePosixPath
from typing import Any, Mapping

import numpy as np

from throwlab.formats.calibration_json import CALIBRATION_FILE, parse_bundle_calibration
from throwlab.formats.errors import InputError
from throwlab.formats.xio_csv import TIME_COLUMN, format_xio_csv, read_xio_csv
from throwlab.motion.anthropometry import (
    DEFAULT_BODY_MASS_KG,
    FOREARM_DEFAULTS,
    UPPER_ARM_DEFAULTS,
    Athlete,
    SegmentDefaults,
    SegmentParams,
    segment_params,
)
from throwlab.motion.calibration import apply_calibration
from throwlab.motion.clock import ClockError, on_one_clock
from throwlab.motion.recording import ArmRecording, ImuRecording

UPPER_ARM_FILE = "upper_arm.csv"
FOREARM_FILE = "forearm.csv"
SESSION_FILE = "session.json"
LIVE_STREAM_FILE = "live_stream.txt"

#: Plausible ranges (inclusive) checked in session.json.
BODY_MASS_RANGE_KG = (20.0, 250.0)
SEGMENT_LENGTH_RANGE_M = (0.1, 0.6)
MAX_SENSOR_DISTANCE_M = 1.0
#: A bundle larger than this (uncompressed) is refused rather than read into memory.
MAX_BUNDLE_BYTES = 2 * 1024**3

_SEGMENT_KEYS = ("length_m", "mass_kg", "com_from_proximal_m", "inertia_com_kgm2", "sensor_position_m")
_ATHLETE_KEYS = ("body_mass_kg", "handedness", "upper_arm", "forearm")


@dataclass(frozen=True)
class SessionBundle:
    """A loaded bundle.

    Attributes:
        recording: both IMUs in SI units on their shared clock.
        athlete: from ``session.json``, every missing value defaulted (``Athlete()`` without the file).
        source: the bundle path as given to :func:`load_bundle`.
        raw_files: every file of the bundle, byte for byte, keyed by its name inside the bundle (POSIX
            separators, relative to the bundle root, i.e. without the zip's top-level folder).
        warnings: things that were accepted but look wrong (e.g. unknown keys in session.json, samples one
            sensor lost, a sensor that started late or stopped early and was trimmed).
        ball_mass_kg: session.json's top-level ``ball_mass_kg`` (0–1 kg; 0 = no ball, the default).
        calibrated: the IMUs that ``calibration.json`` calibrated (applied to ``recording``, eq. 73; the raw
            values stay in ``raw_files``).
    """

    recording: ArmRecording
    athlete: Athlete
    source: str
    raw_files: dict[str, bytes]
    warnings: tuple[str, ...]
    ball_mass_kg: float = 0.0
    calibrated: tuple[str, ...] = ()


# ----------------------------------------------------------------------------------------------- loading


def load_bundle(path: str | os.PathLike) -> SessionBundle:
    """Read a session bundle (folder or ``.zip``) and validate it.

    Args:
        path: the folder or zip file.

    Returns:
        SessionBundle (see its attributes).

    Raises:
        InputError: the path does not exist, is neither a folder nor a zip, the zip is damaged, a required
            file is missing, a file is invalid (named with line and column), the two IMU files cannot be put
            on one clock (no overlap, different sample rates, a sensor that stopped mid-session or started
            late, stamps leaving the common clock: named with file and line, see
            :func:`throwlab.motion.clock.on_one_clock`), only one has magnetometer columns, or
            ``session.json`` is invalid.
    """
    source = os.fspath(path)
    files = _read_bundle_files(Path(source), source)
    bundle_name = os.path.basename(source.rstrip("/\\")) or source

    missing = [f for f in (UPPER_ARM_FILE, FOREARM_FILE) if f not in files]
    reader_warnings: list[str] = []
    if missing and LIVE_STREAM_FILE in files:
        upper, fore, reader_warnings = _read_live_stream(files[LIVE_STREAM_FILE])
        missing = []
    elif missing:
        have = ", ".join(sorted(files)) if files else "no files at all"
        nested = sorted(n for n in files if "/" in n and n.rsplit("/", 1)[1] in missing)
        wrong_case = sorted(n for n in files if n not in missing and n.lower() in missing)
        hint = (f" (found {', '.join(nested)}: the files must be at the top of the bundle)" if nested else
                f" (names must match exactly, found {', '.join(wrong_case)})" if wrong_case else "")
        raise InputError(bundle_name, f"{' and '.join(missing)} missing from the bundle{hint}; it contains: "
                                      f"{have}. A bundle needs {UPPER_ARM_FILE} and {FOREARM_FILE} (or a "
                                      f"recorded live stream, {LIVE_STREAM_FILE})")
    else:
        upper = read_xio_csv(files[UPPER_ARM_FILE], name=UPPER_ARM_FILE)
        fore = read_xio_csv(files[FOREARM_FILE], name=FOREARM_FILE)
        upper, fore, reader_warnings = _on_one_clock(upper, fore, bundle_name)
    calibration = parse_bundle_calibration(files[CALIBRATION_FILE]) if CALIBRATION_FILE in files else {}
    if "upper_arm" in calibration:  # eq. 73, before anything else
        upper = apply_calibration(upper, calibration["upper_arm"])
    if "forearm" in calibration:
        fore = apply_calibration(fore, calibration["forearm"])

    if SESSION_FILE in files:
        athlete, warnings = parse_session_json(files[SESSION_FILE])
        ball_mass_kg = parse_ball_mass(files[SESSION_FILE])
    else:
        athlete, warnings, ball_mass_kg = Athlete(), [], 0.0
    return SessionBundle(
        recording=ArmRecording(upper_arm=upper, forearm=fore),
        athlete=athlete,
        source=source,
        raw_files=files,
        warnings=tuple(reader_warnings + warnings),
        ball_mass_kg=ball_mass_kg,
        calibrated=tuple(sorted(calibration)),
    )


def _read_bundle_files(path: Path, source: str) -> dict[str, bytes]:
    """Every file of the bundle by its name inside the bundle (POSIX separators)."""
    if not path.exists():
        raise InputError(source, "no such folder or zip file")
    if path.is_dir():
        files: dict[str, bytes] = {}
        total = 0
        for p in sorted(path.rglob("*")):
            if p.is_file():
                total += p.stat().st_size
                if total > MAX_BUNDLE_BYTES:
                    raise InputError(source, f"the bundle is larger than {MAX_BUNDLE_BYTES // 1024**2} MB")
                files[p.relative_to(path).as_posix()] = p.read_bytes()
        return files
    if not zipfile.is_zipfile(path):
        kind = ("not a valid zip file (damaged, or not really a zip)" if path.suffix.lower() == ".zip"
                else "neither a folder nor a zip file")
        raise InputError(source, f"{kind}; a session bundle is a folder or a .zip holding "
                                 f"{UPPER_ARM_FILE} and {FOREARM_FILE}")
    try:
        with zipfile.ZipFile(path) as zf:
            infos = [i for i in zf.infolist() if not i.is_dir() and not _is_zip_junk(i.filename)]
            if sum(i.file_size for i in infos) > MAX_BUNDLE_BYTES:
                raise InputError(source, f"the bundle is larger than {MAX_BUNDLE_BYTES // 1024**2} MB "
                                         f"when unpacked")
            names = [PurePosixPath(i.filename.replace("\\", "/")).as_posix() for i in infos]
            prefix = _common_top_folder(names)
            files = {}
            for info, name in zip(infos, names):
                key = name[len(prefix):]
                if key in files:
                    raise InputError(source, f"the zip holds two files named {key}")
                files[key] = zf.read(info)
            return files
    except InputError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError) as exc:
        raise InputError(source, f"the zip file is damaged and cannot be read ({exc})") from None
    except (RuntimeError, NotImplementedError) as exc:  # encrypted, or an unsupported compression
        raise InputError(source, f"the zip file cannot be read: {exc}") from None


def _is_zip_junk(name: str) -> bool:
    """Entries macOS adds to zips (``__MACOSX/…`` resource forks); not files of the bundle."""
    return name.startswith("__MACOSX/")


def _common_top_folder(names: list[str]) -> str:
    """``"folder/"`` when the required files are not at the root but all entries share one top folder."""
    if UPPER_ARM_FILE in names or FOREARM_FILE in names or not names:
        return ""
    tops = {n.split("/", 1)[0] for n in names}
    if len(tops) == 1 and all("/" in n for n in names):
        return tops.pop() + "/"
    return ""


def _read_live_stream(data: bytes) -> tuple[ImuRecording, ImuRecording, list[str]]:
    """A stored live stream → the two IMUs on their shared times, and warnings for what was skipped."""
    from throwlab.live.assemble import assemble
    from throwlab.live.protocol import LineParser, stream_batches

    parser = LineParser()  # fed as the live server fed it: flushed at each device-disconnect marker
    batches = [*stream_batches(parser, data), parser.flush()]
    rec, asm = assemble(batches)
    st = parser.stats
    warnings = []
    if st.n_malformed:
        reasons = ", ".join(f"{n} {r.replace('_', ' ')}" for r, n in st.malformed.items() if n)
        first = min((e for ex in st.examples.values() for e in ex), key=lambda e: e.line_no)
        warnings.append(f"{LIVE_STREAM_FILE}: {st.n_malformed} malformed lines skipped ({reasons}); the first is "
                        f"line {first.line_no}: {first.message}")
    if sum(st.lost_samples.values()):
        warnings.append(f"{LIVE_STREAM_FILE}: {sum(st.lost_samples.values())} samples lost in transmission "
                        f"(sequence-number gaps: {dict(st.lost_samples)})")
    if sum(asm.unpaired.values()):
        warnings.append(f"{LIVE_STREAM_FILE}: {sum(asm.unpaired.values())} samples without the other sensor's "
                        f"sample at the same time were skipped ({asm.unpaired})")
    if asm.restarts:
        warnings.append(f"{LIVE_STREAM_FILE}: the device clock restarted {asm.restarts} time(s); each restart "
                        "is a gap in the session")
    if rec.upper_arm.n_samples < 2:
        have = f"{st.lines} lines, {st.lines_ok} samples" if st.lines else "no complete lines"
        raise InputError(LIVE_STREAM_FILE, f"no usable samples of both sensors at the same times ({have}); "
                                           f"see docs/live_protocol.md for the line format")
    return rec.upper_arm, rec.forearm, warnings


def _on_one_clock(upper: ImuRecording, fore: ImuRecording, bundle_name: str
                  ) -> tuple[ImuRecording, ImuRecording, list[str]]:
    """Both IMU files on one clock (:func:`throwlab.motion.clock.on_one_clock`: the instants both hold, or the
    forearm interpolated for separate clocks; trimmed to the overlap), the magnetometer in both or neither.
    Returns the two IMUs on the common times and the warnings (what was cut or left out)."""
    if upper.has_mag != fore.has_mag:
        with_mag, without = (UPPER_ARM_FILE, FOREARM_FILE) if upper.has_mag else (FOREARM_FILE, UPPER_ARM_FILE)
        raise InputError(bundle_name, f"{with_mag} has magnetometer columns but {without} does not; both files "
                                      f"must have them or neither")
    try:
        rec, report = on_one_clock(upper, fore, names=(UPPER_ARM_FILE, FOREARM_FILE))
    except ClockError as exc:  # a sample's index is its row: line index + 2 (the header is line 1)
        raise InputError(exc.file, exc.reason, line=None if exc.sample is None else exc.sample + 2,
                         field=TIME_COLUMN) from None
    return rec.upper_arm, rec.forearm, list(report.warnings)


# ------------------------------------------------------------------------------------------ session.json


def parse_session_json(content: bytes) -> tuple[Athlete, list[str]]:
    """Parse ``session.json`` content: ``{"athlete": {...}}`` (see :func:`athlete_from_json`).

    Returns:
        (athlete, warnings): ``Athlete()`` defaults when there is no ``"athlete"``; one warning per unknown
        key (which is ignored), e.g. ``session.json: unknown key "athelete" ignored (did you mean ...)``.

    Raises:
        InputError: (file ``session.json``) not UTF-8, not JSON (with the line number), not an object, or
            an invalid athlete (with the JSON path as ``field``).
    """
    warnings: list[str] = []
    try:
        text = content.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(SESSION_FILE, f"not UTF-8 text (byte {exc.start}); save it as UTF-8 JSON") from None
    if not text.strip():
        raise InputError(SESSION_FILE, 'the file is empty; expected a JSON object like {"athlete": {...}}')
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(SESSION_FILE, f"not valid JSON: {exc.msg} (column {exc.colno})", line=exc.lineno) from None
    if not isinstance(doc, dict):
        raise InputError(SESSION_FILE, f'must be a JSON object like {{"athlete": {{...}}}}, not '
                                       f"{_json_type(doc)}")
    _warn_unknown(doc, ("athlete", "ball_mass_kg"), "", warnings)
    athlete_obj = doc.get("athlete")
    if athlete_obj is None:
        return Athlete(), warnings
    athlete, more = athlete_from_json(athlete_obj)
    return athlete, warnings + more


def parse_ball_mass(content: bytes) -> float:
    """session.json's optional top-level ``ball_mass_kg`` (a baseball: 0.145), 0 when absent. Call after
    :func:`parse_session_json` has validated the file as JSON."""
    doc = json.loads(content.decode("utf-8-sig"))
    v = _number(doc, "ball_mass_kg", "", SESSION_FILE, (0.0, 1.0), "kg") if isinstance(doc, dict) else None
    return 0.0 if v is None else v


def athlete_from_json(obj: Any, file: str = SESSION_FILE, path: str = "athlete") -> tuple[Athlete, list[str]]:
    """The inverse of :func:`athlete_to_json`: validate a session.json ``"athlete"`` object.

    Every key is optional (null counts as absent): ``body_mass_kg`` (20–250 kg, default 75),
    ``handedness`` ("right"/"left", default "right"), and per segment ``upper_arm``/``forearm``:
    ``length_m`` (0.1–0.6 m), ``mass_kg`` (> 0), ``com_from_proximal_m`` (0 < com < length),
    ``inertia_com_kgm2`` ([Ixx, Iyy, Izz] > 0, kg·m², each at most the sum of the other two) and
    ``sensor_position_m`` ([x, y, z] m in the segment frame, within 1 m of the joint). Missing values default
    through ``segment_params(body_mass_kg, UPPER_ARM_DEFAULTS / FOREARM_DEFAULTS, ...)``.

    Args:
        obj: the decoded JSON value.
        file, path: where it came from, for messages (``path`` is the JSON path of ``obj``).

    Returns:
        (athlete, warnings) — warnings name unknown keys, which are ignored.

    Raises:
        InputError: with ``field`` the JSON path of the offending value.
    """
    warnings: list[str] = []
    if not isinstance(obj, dict):
        raise InputError(file, f"must be an object with keys {', '.join(_ATHLETE_KEYS)}, not {_json_type(obj)}",
                         field=path)
    _warn_unknown(obj, _ATHLETE_KEYS, path + ".", warnings, file)

    body_mass_kg = _number(obj, "body_mass_kg", path, file, BODY_MASS_RANGE_KG, "kg")
    if body_mass_kg is None:
        body_mass_kg = DEFAULT_BODY_MASS_KG
    handedness = obj.get("handedness")
    if handedness is None:
        handedness = "right"
    elif not isinstance(handedness, str) or handedness.strip().lower() not in ("right", "left"):
        raise InputError(file, f'must be "right" or "left", not {json.dumps(handedness)}',
                         field=f"{path}.handedness")
    else:
        handedness = handedness.strip().lower()

    segments = {}
    for key, defaults in (("upper_arm", UPPER_ARM_DEFAULTS), ("forearm", FOREARM_DEFAULTS)):
        segments[key] = _segment(obj.get(key), body_mass_kg, defaults, f"{path}.{key}", file, warnings)
    return Athlete(body_mass_kg=body_mass_kg, handedness=handedness, upper_arm=segments["upper_arm"],
                   forearm=segments["forearm"]), warnings


def _segment(obj: Any, body_mass_kg: float, defaults: SegmentDefaults, path: str, file: str,
             warnings: list[str]) -> SegmentParams:
    if obj is None:
        return segment_params(body_mass_kg, defaults)
    if not isinstance(obj, dict):
        raise InputError(file, f"must be an object with keys {', '.join(_SEGMENT_KEYS)}, not {_json_type(obj)}",
                         field=path)
    _warn_unknown(obj, _SEGMENT_KEYS, path + ".", warnings, file)
    length_m = _number(obj, "length_m", path, file, SEGMENT_LENGTH_RANGE_M, "m")
    mass_kg = _number(obj, "mass_kg", path, file, (0.0, None), "kg")
    com_m = _number(obj, "com_from_proximal_m", path, file, (0.0, None), "m")
    inertia = _vector(obj, "inertia_com_kgm2", path, file, positive=True)
    sensor = _vector(obj, "sensor_position_m", path, file, positive=False)
    seg = segment_params(body_mass_kg, defaults, length_m=length_m, mass_kg=mass_kg, com_from_proximal_m=com_m,
                         inertia_com_kgm2=inertia, sensor_position_m=sensor)
    if com_m is not None and not com_m < seg.length_m:
        given = "" if length_m is not None else " (the default)"
        raise InputError(file, f"the centre of mass must lie between the joints: {com_m} m is not less than "
                               f"the segment length {seg.length_m:g} m{given}", field=f"{path}.com_from_proximal_m")
    if inertia is not None:
        i = seg.inertia_com_kgm2
        if any(i[k] > i[(k + 1) % 3] + i[(k + 2) % 3] + 1e-12 for k in range(3)):
            raise InputError(file, "not physically possible: each principal moment must be at most the sum of "
                                   "the other two (check the order Ixx, Iyy, Izz and the units kg·m²)",
                             field=f"{path}.inertia_com_kgm2")
    if sensor is not None and float(np.linalg.norm(seg.sensor_position_m)) > MAX_SENSOR_DISTANCE_M:
        raise InputError(file, f"the sensor must be within {MAX_SENSOR_DISTANCE_M:g} m of the joint "
                               f"(values are in metres)", field=f"{path}.sensor_position_m")
    return seg


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _number(obj: dict, key: str, path: str, file: str, bounds: tuple[float, float | None],
            unit: str) -> float | None:
    """The finite number at ``obj[key]`` (None when absent or null), checked against ``bounds``.

    ``bounds = (lo, hi)`` is inclusive, except ``(0.0, None)``, which means strictly positive.
    """
    v = obj.get(key)
    field = f"{path}.{key}" if path else key
    if v is None:
        return None
    if not _is_number(v):
        raise InputError(file, f"must be a number ({unit}), not {json.dumps(v)}", field=field)
    x = float(v)
    if not math.isfinite(x):
        raise InputError(file, f"must be a finite number ({unit}), not {v}", field=field)
    lo, hi = bounds
    if hi is None:
        if not x > lo:
            raise InputError(file, f"must be greater than 0 {unit}, not {v:g}", field=field)
    elif not lo <= x <= hi:
        raise InputError(file, f"{v:g} {unit} is outside the plausible range {lo:g}–{hi:g} {unit}", field=field)
    return x


def _vector(obj: dict, key: str, path: str, file: str, positive: bool) -> np.ndarray | None:
    """The 3-number list at ``obj[key]`` as a (3,) float array, or None when absent or null."""
    v = obj.get(key)
    field = f"{path}.{key}" if path else key
    if v is None:
        return None
    what = "3 positive numbers" if positive else "3 numbers [x, y, z]"
    if not isinstance(v, list) or len(v) != 3 or not all(_is_number(x) for x in v):
        raise InputError(file, f"must be a list of {what}, not {json.dumps(v)}", field=field)
    arr = np.array([float(x) for x in v])
    if not np.isfinite(arr).all():
        raise InputError(file, f"must be a list of {what} (finite)", field=field)
    if positive and not (arr > 0).all():
        raise InputError(file, f"must be a list of {what}, got {json.dumps(v)}", field=field)
    return arr


def _warn_unknown(obj: dict, known: tuple[str, ...], prefix: str, warnings: list[str],
                  file: str = SESSION_FILE) -> None:
    for key in obj:
        if key not in known:
            hint = get_close_matches(key, known, n=1, cutoff=0.6)
            dym = f' (did you mean "{hint[0]}"?)' if hint else ""
            warnings.append(f'{file}: unknown key "{prefix}{key}" ignored{dym}')


def _json_type(v: Any) -> str:
    if isinstance(v, bool):
        return "true/false"
    if isinstance(v, (int, float)):
        return "a number"
    if isinstance(v, str):
        return "a string"
    if isinstance(v, list):
        return "a list"
    if v is None:
        return "null"
    return "an object"


def athlete_to_json(athlete: Athlete) -> dict:
    """The session.json ``"athlete"`` object of ``athlete`` (every value explicit; JSON-ready types).

    Inverse of :func:`athlete_from_json`: ``athlete_from_json(athlete_to_json(a))[0]`` equals ``a``.
    Units as the keys say: kg, m, kg·m²; vectors as 3-element lists.
    """
    def seg(s: SegmentParams) -> dict:
        return {
            "length_m": float(s.length_m),
            "mass_kg": float(s.mass_kg),
            "com_from_proximal_m": float(s.com_from_proximal_m),
            "inertia_com_kgm2": [float(x) for x in np.asarray(s.inertia_com_kgm2).reshape(3)],
            "sensor_position_m": [float(x) for x in np.asarray(s.sensor_position_m).reshape(3)],
        }

    return {
        "body_mass_kg": float(athlete.body_mass_kg),
        "handedness": athlete.handedness,
        "upper_arm": seg(athlete.upper_arm),
        "forearm": seg(athlete.forearm),
    }


# ----------------------------------------------------------------------------------------------- writing


def write_bundle(path: str | os.PathLike, recording: ArmRecording | Mapping[str, ImuRecording],
                 athlete: Athlete | None = None,
                 extra_files: dict[str, bytes | str] | None = None, ball_mass_kg: float = 0.0) -> None:
    """Write a session bundle: a ``.zip`` when ``path`` ends with ``.zip``, otherwise a folder.

    Args:
        path: the zip file (replaced if present) or folder (created if needed; files of the same names are
            overwritten, others left alone).
        recording: written as ``upper_arm.csv`` and ``forearm.csv`` (see ``format_xio_csv``): an
            ArmRecording (both files with the same rows), or each sensor's own samples as
            ``{"upper_arm": ImuRecording, "forearm": ImuRecording}`` (any rows, e.g. ``SimulatedSession.files``:
            sensors that lost samples independently; :func:`load_bundle` puts them on one clock).
        athlete: written as ``session.json`` (``{"athlete": athlete_to_json(athlete)}``) when given.
        ball_mass_kg: written into ``session.json`` (beside the athlete, or alone) when > 0.
        extra_files: further files by name inside the bundle (POSIX relative paths); str is written as
            UTF-8. May hold ``session.json`` only when ``athlete`` is None.

    Raises:
        ValueError: an extra file name that is absolute, escapes the bundle, or clashes with a written
            file; an athlete that would not load back (e.g. body mass outside 20–250 kg); a recording the
            x-io format cannot hold (see ``format_xio_csv``); a mapping without exactly the keys
            ``"upper_arm"`` and ``"forearm"``.
    """
    if isinstance(recording, ArmRecording):
        imus = {"upper_arm": recording.upper_arm, "forearm": recording.forearm}
    else:
        imus = dict(recording)
        if set(imus) != {"upper_arm", "forearm"}:
            raise ValueError(f'the recording must have the keys "upper_arm" and "forearm", not {sorted(imus)}')
    files: dict[str, bytes] = {
        UPPER_ARM_FILE: format_xio_csv(imus["upper_arm"]).encode("utf-8"),
        FOREARM_FILE: format_xio_csv(imus["forearm"]).encode("utf-8"),
    }
    if athlete is not None:
        obj = athlete_to_json(athlete)
        try:
            athlete_from_json(obj)
        except InputError as exc:
            raise ValueError(f"this athlete could not be loaded back: {exc}") from None
        doc = {"athlete": obj, **({"ball_mass_kg": ball_mass_kg} if ball_mass_kg > 0 else {})}
        files[SESSION_FILE] = (json.dumps(doc, indent=2) + "\n").encode("utf-8")
    elif ball_mass_kg > 0:  # the reader's default athlete, this ball
        files[SESSION_FILE] = (json.dumps({"ball_mass_kg": ball_mass_kg}, indent=2) + "\n").encode("utf-8")
    for name, content in (extra_files or {}).items():
        pure = PurePosixPath(name)
        if not name or pure.is_absolute() or ".." in pure.parts or "\\" in name:
            raise ValueError(f"bad file name inside a bundle: {name!r} (use a relative POSIX path)")
        if pure.as_posix() in files:
            raise ValueError(f"{name!r} is written by write_bundle itself; do not pass it in extra_files")
        files[pure.as_posix()] = content.encode("utf-8") if isinstance(content, str) else bytes(content)

    target = Path(path)
    if target.name.lower().endswith(".zip"):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".partial")
        try:
            with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
                for name, content in files.items():
                    zf.writestr(name, content)
            os.replace(tmp, target)
        finally:
            tmp.unlink(missing_ok=True)
    else:
        target.mkdir(parents=True, exist_ok=True)
        for name, content in files.items():
            out = target / name
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_bytes(content)
