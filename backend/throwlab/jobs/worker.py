"""What runs inside the worker processes: checking an upload, and analysing a session.

Workers never touch the database. They read and write raw files through the
:class:`~throwlab.store.raw.RawStore` (content-addressed: safe from any process), call the core through its
one entry point (``load_bundle`` → ``analyze_session``), and return plain picklable values; the server
process stores them through its single writer. Progress goes to the server through a queue set up by
:func:`init_worker`.

The worker pool is created by :mod:`throwlab.jobs.runner`; the functions here also run in-process (the demo
seeding, tests) — without :func:`init_worker` progress is simply not reported.
"""

from __future__ import annotations

import hashlib
import importlib
import json
import os
import signal
import tempfile
import threading
import time
import zlib
from dataclasses import dataclass, replace
from pathlib import Path, PurePosixPath
from typing import Any

import throwlab
from throwlab.formats.errors import InputError
from throwlab.store.raw import RawStoreConfig

#: The analysis version stored with every result (re-analysis replaces results of older versions).
ANALYSIS_VERSION = f"throwlab {throwlab.__version__}"
#: zlib level for stored results: level 1 is ~8x faster than 6 for ~15 % larger blobs.
RESULT_ZLIB_LEVEL = 1

_state: dict[str, Any] = {}


def init_worker(progress_queue: Any, raw_config: RawStoreConfig, stage_delay_s: float, parent_pid: int) -> None:
    """Pool initializer: keep the progress queue and raw store, import the core, and exit with the parent.

    ``stage_delay_s`` (tests only, ``THROWLAB_TEST_WORKER_STAGE_DELAY_S``) sleeps at every progress stage."""
    # Ctrl+C and systemd's SIGTERM reach the whole process group; the server stops the workers itself once it
    # has given their jobs back to the queue (a worker dying first would count its job as a failed attempt)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    _state.update(queue=progress_queue, raw=raw_config.open(), delay=stage_delay_s)

    def watchdog() -> None:  # a worker whose server was killed (kill -9) must not linger
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(0.5)

    threading.Thread(target=watchdog, daemon=True, name="throwlab-parent-watchdog").start()
    for module in ("throwlab.formats.bundle", "throwlab.formats.results_json", "throwlab.motion.pipeline"):
        importlib.import_module(module)  # warm: the first job should not pay the imports


def warm() -> int:
    """A no-op task, to start the pool's processes before the first upload; returns the worker's pid."""
    return os.getpid()


def _report(job_id: int | None, stage: str, fraction: float) -> None:
    q = _state.get("queue")
    if q is not None and job_id is not None:
        q.put((job_id, stage, float(fraction)))
    delay = _state.get("delay", 0.0)
    if delay and job_id is not None:
        time.sleep(delay)


def _raw_store(raw_config: RawStoreConfig | None):
    if raw_config is not None:
        return raw_config.open()
    return _state["raw"]


# ------------------------------------------------------------------------------------------------ uploads


@dataclass(frozen=True)
class ParsedBundle:
    """A loaded bundle without its bytes: handed from the upload check to the first analysis, so a fresh
    upload is not parsed twice. Derived data only — re-analysis always reads the raw files again."""

    recording: Any
    athlete: Any
    ball_mass_kg: float
    has_session_json: bool
    calibrated: tuple[str, ...] = ()   # the IMUs the bundle's own calibration.json calibrated


@dataclass(frozen=True)
class UploadCheck:
    """A valid upload: its files (name, sha256, size) in the raw store, digest, reader warnings, the bundle's
    athlete (session.json's, as JSON, or None) and the parsed bundle for the first analysis."""

    files: tuple[tuple[str, str, int], ...]
    digest: str
    warnings: tuple[str, ...]
    athlete_json: dict | None
    parsed: ParsedBundle


def bundle_digest(files: dict[str, str]) -> str:
    """SHA-256 over the sorted ``name NUL sha256 LF`` lines: the same files give the same digest whether
    they came as a zip or one by one."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(f"{name}\0{files[name]}\n".encode())
    return h.hexdigest()


def safe_member_name(name: str) -> str:
    """A bundle member name as a relative POSIX path; raises InputError for absolute or escaping names."""
    pure = PurePosixPath(name.replace("\\", "/"))
    if not name or pure.is_absolute() or ".." in pure.parts or pure.as_posix() in (".", ""):
        raise InputError(name or "(unnamed file)", "not an acceptable file name inside a bundle")
    return pure.as_posix()


#: The name the upload's zip has on the worker's disk while it is read (never shown: see :func:`_as_sent`).
_UPLOAD_TEMP_NAME = "throwlab-upload-bundle.zip"


def _zip_names(path: Path) -> list[str]:
    """The file entries of a zip as its sender named them (POSIX separators, without macOS' ``__MACOSX/``
    junk), or [] if it cannot be listed. Only for a zip whose entry count the reader has accepted."""
    import zipfile

    try:
        with zipfile.ZipFile(path) as zf:
            names = [i.filename.replace("\\", "/") for i in zf.infolist() if not i.is_dir()]
    except (zipfile.BadZipFile, OSError, ValueError, RuntimeError):
        return []
    return [n for n in names if not n.startswith("__MACOSX/")]


def _as_sent(exc: InputError, path: Path, source: str) -> InputError:
    """``exc`` of the zip read at ``path`` restated with the names the user sent: the bundle as ``source``
    (never the server's temporary path), a member as it is named inside the zip (with the one folder the reader
    looks through when everything is inside it, e.g. ``session_03/upper_arm.csv``)."""
    from throwlab.formats.bundle import FOREARM_FILE, UPPER_ARM_FILE

    folder = str(path.parent)

    def shown(text: str) -> str:
        return text.replace(str(path), source).replace(folder, source).replace(_UPLOAD_TEMP_NAME, source)

    if exc.file in (str(path), path.name) or exc.file.startswith(folder):
        file = source
    else:  # a member: the reader accepted the zip's directory, so listing it is bounded
        names = _zip_names(path)
        tops = {n.split("/", 1)[0] for n in names}
        inside = (len(tops) == 1 and all("/" in n for n in names)
                  and not {UPPER_ARM_FILE, FOREARM_FILE} & set(names))
        prefix = f"{tops.pop()}/" if inside else ""
        file = prefix + exc.file if prefix + exc.file in names else exc.file
    return InputError(file, shown(exc.reason), exc.line, exc.field)


def check_upload(zip_bytes: bytes | None, files: dict[str, bytes] | None, source: str,
                 raw_config: RawStoreConfig | None = None, limits: Any = None,
                 staging: str | None = None) -> UploadCheck:
    """Validate an upload with the reader and, only if it is valid, put its files into the raw store.

    Args:
        zip_bytes: a bundle ``.zip`` (or None), or
        files: the bundle's files by name (``upper_arm.csv``, ``forearm.csv``, ``session.json``, …).
        source: the name the user knows the upload by (for messages), e.g. ``session.zip``.
        raw_config: where to store; default the pool's store (set by :func:`init_worker`).
        limits: a :class:`~throwlab.formats.bundle.BundleLimits` (the server's ``THROWLAB_MAX_*`` settings);
            default its defaults. A zip over a limit is refused from its directory, before it is unpacked.
        staging: an upload id (:meth:`~throwlab.store.raw.LocalRawStore.begin_upload`): the files go to that
            upload's staging area, for the server to promote when it commits the session; None: straight into
            the store (the demo seeding, tests).

    Raises:
        InputError: whatever ``load_bundle`` finds wrong (file, line, field and a readable reason), names it
            cannot keep included (see :func:`throwlab.formats.bundle.check_member_names`). The file is named
            as the user sent it: ``source`` for the bundle, a zip member as it is named in the zip.
        OSError: the files could not be written (e.g. ENOSPC: the disk is full).
    """
    from throwlab.formats.bundle import SESSION_FILE, BundleLimits, athlete_to_json, load_bundle, load_bundle_files

    limits = limits if limits is not None else BundleLimits()
    if zip_bytes is not None:
        with tempfile.TemporaryDirectory(prefix="throwlab-upload-") as tmp:
            path = Path(tmp) / _UPLOAD_TEMP_NAME  # not the user's name: any name they send must work
            path.write_bytes(zip_bytes)
            try:
                bundle = load_bundle(path, limits)
                for name in bundle.raw_files:  # a zip may name members "../x" or "/x"; they could not be written back
                    safe_member_name(name)
            except InputError as exc:
                raise _as_sent(exc, path, source) from None
    else:  # in memory: the names never touch a file system
        bundle = load_bundle_files(files or {}, source, limits)
        for name in bundle.raw_files:
            safe_member_name(name)
    raw = _raw_store(raw_config)
    stored = []
    for name, content in sorted(bundle.raw_files.items()):
        stored.append((name, raw.put(content) if staging is None else raw.stage(staging, content), len(content)))
    digest = bundle_digest({n: s for n, s, _ in stored})
    has_json = SESSION_FILE in bundle.raw_files
    return UploadCheck(
        files=tuple(stored), digest=digest, warnings=bundle.warnings,
        athlete_json=athlete_to_json(bundle.athlete) if has_json else None,
        parsed=ParsedBundle(bundle.recording, bundle.athlete, bundle.ball_mass_kg, has_json, bundle.calibrated))


# ----------------------------------------------------------------------------------------------- analysis


@dataclass(frozen=True)
class AnalysisInputs:
    """What the server gives a job besides the raw files: ``files`` (name → sha256), the athlete record's body
    parameters (session.json's ``"athlete"`` format; used when the bundle has no session.json), the sensor
    setup's alignment (the output contract's ``alignment`` object; used only when the recording has no
    alignment trial of its own) and its sensors' calibrations (a ``calibration.json`` object; applied to the
    IMUs the bundle's own ``calibration.json`` does not calibrate)."""

    files: dict[str, str]
    athlete_json: dict | None = None
    setup_alignment: dict | None = None
    setup_calibration: dict | None = None


@dataclass(frozen=True)
class ThrowRow:
    """One throw ready to insert: metric columns and the compressed contract JSON."""

    metrics: dict[str, Any]
    result_z: bytes


@dataclass(frozen=True)
class AnalysisOutput:
    """A session's analysis as the store wants it: the session part of the contract (everything but
    ``throws``), the throws, the athlete used and the analysis version."""

    session: dict
    throws: tuple[ThrowRow, ...]
    handedness: str
    version: str


def _load(files: dict[str, str], raw_config: RawStoreConfig | None):
    """The stored raw files, loaded from memory (never written out: whatever names the upload check
    accepted load again), without size limits (they were checked when the files were accepted)."""
    from throwlab.formats.bundle import NO_LIMITS, SESSION_FILE, load_bundle_files

    raw = _raw_store(raw_config)
    b = load_bundle_files({name: raw.get(sha) for name, sha in files.items()}, "the session's files", NO_LIMITS)
    return ParsedBundle(b.recording, b.athlete, b.ball_mass_kg, SESSION_FILE in b.raw_files, b.calibrated)


def run_analysis(job_id: int | None, files: dict[str, str], athlete_json: dict | None,
                 parsed: ParsedBundle | None = None, raw_config: RawStoreConfig | None = None,
                 prior_alignment: dict | None = None, setup_calibration: dict | None = None) -> AnalysisOutput:
    """Analyse one session from its raw files (or from ``parsed``, the upload check's bundle).

    Args:
        job_id: reported with progress (None: no progress).
        files: name → sha256 of the session's raw files.
        athlete_json: the athlete record's body parameters (session.json's ``"athlete"`` format), used when
            the bundle has no ``session.json``.
        parsed: the bundle as parsed by :func:`check_upload`, if the server still has it.
        prior_alignment: the sensor setup's alignment (the output contract's ``alignment`` object of an earlier
            session), reused only when this recording has no alignment trial of its own.
        setup_calibration: the setup's sensor calibrations (a ``calibration.json`` object), applied to each IMU
            the bundle's own ``calibration.json`` did not calibrate (the bundle's always wins).

    Raises:
        InputError: the stored files no longer load (e.g. a newer reader is stricter).
        AnalysisError: the recording cannot be analysed (e.g. no alignment trial).
        RawDataError: a raw file is missing or damaged.
    """
    from throwlab.formats.bundle import athlete_from_json
    from throwlab.formats.results_json import NonFiniteResult, dumps_strict, session_to_dict
    from throwlab.motion.errors import AnalysisError
    from throwlab.motion.pipeline import AnalysisSettings, PriorAlignment, analyze_session

    from .metrics import throw_metrics

    _report(job_id, "loading the files", 0.02)
    bundle = parsed if parsed is not None else _load(files, raw_config)
    athlete = bundle.athlete
    if not bundle.has_session_json and athlete_json is not None:
        athlete, _ = athlete_from_json(athlete_json, file="athlete record")
    settings = replace(AnalysisSettings(), ball_mass_kg=bundle.ball_mass_kg)
    recording = bundle.recording
    if setup_calibration:
        from throwlab.formats.calibration_json import parse_bundle_calibration
        from throwlab.motion.calibration import apply_calibration
        from throwlab.motion.recording import ArmRecording

        cals = parse_bundle_calibration(json.dumps(setup_calibration).encode(), "the sensor setup's calibrations")
        imus = {name: getattr(recording, name) for name in ("upper_arm", "forearm")}
        for name, cal in cals.items():
            if name not in bundle.calibrated:
                imus[name] = apply_calibration(imus[name], cal)
        recording = ArmRecording(**imus)

    def progress(stage: str, fraction: float) -> None:
        _report(job_id, stage, 0.05 + 0.85 * fraction)

    prior = None
    if prior_alignment and all(prior_alignment.get(k, {}).get("R_seg_imu") for k in ("upper_arm", "forearm")):
        prior = PriorAlignment({k: v["R_seg_imu"] for k, v in prior_alignment.items()},
                               {k: v.get("magnetic_reference_g_ut") for k, v in prior_alignment.items()})
    result = analyze_session(recording, athlete, settings, progress=progress, prior=prior)
    _report(job_id, "storing the results", 0.92)
    doc = session_to_dict(result, athlete, bundle.ball_mass_kg)
    rows = []
    for i, th in enumerate(doc.pop("throws")):  # strict JSON only: a NaN would make the API's answers invalid
        try:
            text = dumps_strict(th, separators=(",", ":"))
        except NonFiniteResult as exc:
            raise AnalysisError(str(NonFiniteResult(f"throws[{i}].{exc.path}"))) from None
        rows.append(ThrowRow(throw_metrics(th), zlib.compress(text.encode(), RESULT_ZLIB_LEVEL)))
    throws = tuple(rows)
    try:
        dumps_strict(doc)
    except NonFiniteResult as exc:
        raise AnalysisError(str(exc)) from None
    return AnalysisOutput(session=doc, throws=throws, handedness=result.handedness, version=ANALYSIS_VERSION)
