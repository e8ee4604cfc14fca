"""Session bundles: the two IMU files of one throwing arm plus the athlete's ``session.json``.

A bundle is a folder or a ``.zip`` holding

- ``upper_arm.csv`` and ``forearm.csv``: x-io sensor CSV (:mod:`throwlab.formats.xio_csv`), any rows: each
  sensor's own samples, put on one clock by :func:`throwlab.motion.clock.on_one_clock` (the instants both hold,
  or the forearm interpolated when the stamps come from separate clocks; trimmed to the overlap);
  or instead ``live_stream.txt``: a recorded live stream in the line protocol (``docs/live_protocol.md``),
  both sensors in one file, as a live session stores it — read the way the live analysis read it
  (:mod:`throwlab.live.assemble`); its malformed lines are skipped and reported as warnings;
- ``session.json`` (optional): ``{"athlete": {...}, "ball": "baseball"}``, see :func:`athlete_from_json` and
  :func:`parse_ball_mass`;
- anything else (``calibration.json``, ``truth.json``, …): kept verbatim in ``raw_files``, not interpreted.

In a zip the files may also sit inside one top-level folder (what "compress this folder" produces).

Reading is bounded (:class:`BundleLimits`): a zip's directory is checked first — the number of entries, each
member's name and declared size, the total — and a bundle over a limit is refused before anything is
unpacked; members are then streamed in pieces, counted against the same limits as they unpack, and the two
sensor files are parsed while they stream (:func:`throwlab.formats.xio_csv.read_xio_chunks`), so reading
stops at the first bad line instead of unpacking the rest. The memory a bundle needs is its files plus their
samples, never more than the limits allow.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import struct
import unicodedata
import zipfile
import zlib
from dataclasses import dataclass
from difflib import get_close_matches
from pathlib import Path, PurePosixPath
from typing import Any, BinaryIO, Callable, Iterator, Mapping

import numpy as np

from throwlab.formats.calibration_json import CALIBRATION_FILE, parse_bundle_calibration
from throwlab.formats.errors import InputError
from throwlab.formats.xio_csv import (
    MIN_SAMPLE_INTERVAL_S,
    PLAUSIBLE_ABS,
    TIME_COLUMN,
    XIO_COLUMNS,
    file_chunks,
    format_xio_csv,
    read_xio_chunks,
)
from throwlab.motion.anthropometry import (
    BODY_TABLES,
    DEFAULT_BODY_MASS_KG,
    DEFAULT_BODY_TABLE,
    HEIGHT_RANGE_M,
    SEGMENT_PARAMETERS,
    SEGMENTS,
    SEXES,
    Athlete,
    SegmentGiven,
    SegmentParams,
    build_athlete,
)
from throwlab.motion.calibration import apply_calibration
from throwlab.motion.clock import ClockError, on_one_clock
from throwlab.motion.recording import STANDARD_GRAVITY_MPS2, ArmRecording, ImuRecording

UPPER_ARM_FILE = "upper_arm.csv"
FOREARM_FILE = "forearm.csv"
SESSION_FILE = "session.json"
LIVE_STREAM_FILE = "live_stream.txt"

#: Plausible ranges (inclusive) checked in session.json.
BODY_MASS_RANGE_KG = (20.0, 250.0)
SEGMENT_LENGTH_RANGE_M = (0.1, 0.6)
MAX_SENSOR_DISTANCE_M = 1.0
#: A segment (upper arm; forearm with the hand) weighs more than 0 and at most this: ~2–3 % of the body mass,
#: 7 kg for 250 kg, so 25 kg is a typing error (grams for kilograms?), and 1e308 would overflow the dynamics.
MAX_SEGMENT_MASS_KG = 25.0
#: Each principal moment of inertia about the centre of mass is more than 0 and at most this: a 25 kg, 0.6 m
#: segment with all its mass at its ends has m·L²/4 = 2.25 kg·m².
MAX_SEGMENT_INERTIA_KGM2 = 2.5
#: A member name's parts (between slashes) are at most this long (what file systems allow), the whole name
#: at most MAX_MEMBER_NAME_BYTES, UTF-8.
MAX_NAME_PART_BYTES = 255
MAX_MEMBER_NAME_BYTES = 1024
#: Files that are parsed as JSON.
_JSON_FILES = (SESSION_FILE, CALIBRATION_FILE)
_MiB = 1024 * 1024

_SEGMENT_KEYS = SEGMENT_PARAMETERS
_ATHLETE_KEYS = ("body_mass_kg", "handedness", "height_m", "sex", "body_table", "upper_arm", "forearm", "estimated")
#: The values an athlete object's ``"estimated"`` list may name (the rest are segment parameters).
_ESTIMABLE = ("height_m",) + tuple(f"{seg}.{k}" for seg in SEGMENTS for k in SEGMENT_PARAMETERS)

#: The balls session.json's ``"ball"`` names, and their masses (kg): a regulation baseball (5–5.25 oz) and a
#: softball (6.25–7 oz); "none": an empty hand (a towel or shadow drill).
BALL_MASSES_KG = {"baseball": 0.145, "softball": 0.19, "none": 0.0}
#: What the thrower holds until release when neither session.json nor the caller says otherwise.
DEFAULT_BALL = "baseball"
DEFAULT_BALL_MASS_KG = BALL_MASSES_KG[DEFAULT_BALL]
BALL_MASS_RANGE_KG = (0.0, 1.0)


def ball_name(mass_kg: float) -> str:
    """The ball of :data:`BALL_MASSES_KG` that weighs ``mass_kg`` (within 0.5 g), else ``"other"``."""
    for name, m in BALL_MASSES_KG.items():
        if abs(float(mass_kg) - m) <= 5e-4:
            return name
    return "other"


@dataclass(frozen=True)
class BundleLimits:
    """How large a bundle may be; a bundle over a limit is refused naming the file (``InputError``).

    Attributes:
        max_member_bytes: one file, unpacked (256 MiB: a 1 kHz sensor file with magnetometer is ~62 MB per
            10 minutes; the server's ``THROWLAB_MAX_MEMBER_MB``).
        max_total_bytes: all files together, unpacked (512 MiB; ``THROWLAB_MAX_UNPACKED_MB``).
        max_members: entries of a zip (files, folders, macOS ``__MACOSX`` entries) or files of a folder (100;
            a bundle has 2–5; ``THROWLAB_MAX_BUNDLE_FILES``).
        max_json_bytes: ``session.json`` and ``calibration.json`` each (1 MiB; real ones are < 10 kB).
        max_samples: rows of one sensor file, or samples of one sensor in ``live_stream.txt`` (2 000 000:
            33 min at 1 kHz; the analysis needs ~0.7 kB per sample; ``THROWLAB_MAX_SAMPLES``).
        names: check member names (:func:`check_member_names`).
        None for a limit: not checked.
    """

    max_member_bytes: int | None = 256 * _MiB
    max_total_bytes: int | None = 512 * _MiB
    max_members: int | None = 100
    max_json_bytes: int | None = 1 * _MiB
    max_samples: int | None = 2_000_000
    names: bool = True


#: No size limits: for files already accepted once (a stored session's raw files, analysed again).
NO_LIMITS = BundleLimits(None, None, None, None, None, names=False)


@dataclass(frozen=True)
class SessionBundle:
    """A loaded bundle.

    Attributes:
        recording: both IMUs in SI units on their shared clock.
        athlete: from ``session.json``, every missing value estimated (:func:`athlete_from_json`; its defaults
            without the file), ``athlete.body_model`` saying which.
        source: the bundle path as given to :func:`load_bundle`.
        raw_files: every file of the bundle, byte for byte, keyed by its name inside the bundle (POSIX
            separators, relative to the bundle root, i.e. without the zip's top-level folder).
        warnings: things that were accepted but look wrong (e.g. unknown keys in session.json, samples one
            sensor lost, a sensor that started late or stopped early and was trimmed).
        ball_mass_kg: the ball held until release, from session.json's ``ball`` / ``ball_mass_kg``
            (:func:`parse_ball_mass`); a baseball, 0.145 kg, when it says nothing or there is no session.json.
        calibrated: the IMUs that ``calibration.json`` calibrated (applied to ``recording``, eq. 73; the raw
            values stay in ``raw_files``).
    """

    recording: ArmRecording
    athlete: Athlete
    source: str
    raw_files: dict[str, bytes]
    warnings: tuple[str, ...]
    ball_mass_kg: float = DEFAULT_BALL_MASS_KG
    calibrated: tuple[str, ...] = ()


# ----------------------------------------------------------------------------------------------- loading


def load_bundle(path: str | os.PathLike, limits: BundleLimits = BundleLimits()) -> SessionBundle:
    """Read a session bundle (folder or ``.zip``) and validate it.

    Args:
        path: the folder or zip file.
        limits: how large it may be (see :class:`BundleLimits`; checked before and while reading).

    Returns:
        SessionBundle (see its attributes).

    Raises:
        InputError: the path does not exist, is neither a folder nor a zip, the zip is damaged, it is over a
            limit (too many entries, a file or all of them too large unpacked, too many samples), a member
            name is unusable (see :func:`check_member_names`), a required file is missing, a file is invalid
            (named with line and column), the two IMU files cannot be put on one clock (no overlap,
            different sample rates, a sensor that stopped mid-session or started late, stamps leaving the
            common clock: named with file and line, see :func:`throwlab.motion.clock.on_one_clock`), only
            one has magnetometer columns, or ``session.json`` is invalid.
    """
    source = os.fspath(path)
    bundle_name = os.path.basename(source.rstrip("/\\")) or source
    p = Path(source)
    if not p.exists():
        raise InputError(source, "no such folder or zip file")
    if p.is_dir():
        members = _folder_members(p, bundle_name, limits)
        try:
            files, imus = _read_members(members, bundle_name, limits)
        except OSError as exc:
            raise InputError(source, f"cannot be read: {exc}") from None
        return _build(files, imus, source, bundle_name, limits)
    if not zipfile.is_zipfile(p):
        kind = ("not a valid zip file (damaged, or not really a zip)" if p.suffix.lower() == ".zip"
                else "neither a folder nor a zip file")
        raise InputError(source, f"{kind}; a session bundle is a folder or a .zip holding "
                                 f"{UPPER_ARM_FILE} and {FOREARM_FILE}")
    try:
        with open(p, "rb") as fh:
            _check_zip_entry_count(fh, bundle_name, limits)
            with zipfile.ZipFile(fh) as zf:
                files, imus = _read_members(_zip_members(zf, bundle_name, limits), bundle_name, limits)
    except InputError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, EOFError, OSError) as exc:
        raise InputError(source, f"the zip file is damaged and cannot be read ({exc})") from None
    except (RuntimeError, NotImplementedError) as exc:  # encrypted, or an unsupported compression
        raise InputError(source, f"the zip file cannot be read: {exc}") from None
    return _build(files, imus, source, bundle_name, limits)


def load_bundle_files(files: Mapping[str, bytes], source: str,
                      limits: BundleLimits = BundleLimits()) -> SessionBundle:
    """:func:`load_bundle` for a bundle's files already in memory (an upload's separate files, a stored
    session's raw files): no file system involved, so any name the limits accept loads.

    Args:
        files: name inside the bundle (POSIX separators) → content.
        source: what to call the bundle in messages and ``SessionBundle.source``.
        limits: as for :func:`load_bundle`; :data:`NO_LIMITS` for files accepted before.
    """
    members = [_Member(name, len(data), (lambda d=data: io.BytesIO(d)), data) for name, data in files.items()]
    if limits.max_members is not None and len(members) > limits.max_members:
        raise InputError(source, f"{len(members)} files; a bundle holds at most {limits.max_members}")
    _check_members(members, source, limits)
    out, imus = _read_members(members, source, limits)
    return _build(out, imus, source, source, limits)


@dataclass(frozen=True)
class _Member:
    """One file of a bundle: its name inside the bundle, its size (declared by a zip's directory), how to
    open it for reading, and its content when it is already in memory (kept as it is, not copied)."""

    key: str
    size: int
    open: Callable[[], BinaryIO]
    data: bytes | None = None


def _folder_members(path: Path, bundle_name: str, limits: BundleLimits) -> list[_Member]:
    members = []
    for p in sorted(path.rglob("*")):
        if p.is_file():
            members.append(_Member(p.relative_to(path).as_posix(), p.stat().st_size,
                                   lambda p=p: open(p, "rb")))
            if limits.max_members is not None and len(members) > limits.max_members:
                raise InputError(bundle_name, f"more than {limits.max_members} files; a bundle holds at most "
                                              f"{limits.max_members}")
    _check_members(members, bundle_name, limits)
    return members


#: The most directory bytes one zip entry may take: its 46-byte record, a name of at most
#: MAX_MEMBER_NAME_BYTES and up to 4 kB of extra fields and comment (real ones: < 100 bytes).
_MAX_DIRECTORY_BYTES_PER_ENTRY = 46 + MAX_MEMBER_NAME_BYTES + 4096


def _check_zip_entry_count(fh: BinaryIO, bundle_name: str, limits: BundleLimits) -> None:
    """Refuse a zip with more entries than ``limits.max_members``, or a larger directory than that many can
    take, from its end record alone, before the directory is parsed (zipfile parses all of it: millions of
    entries would cost gigabytes as ``ZipInfo`` objects)."""
    if limits.max_members is None:
        return
    fh.seek(0, os.SEEK_END)
    size = fh.tell()
    fh.seek(max(0, size - (22 + 0xFFFF)))
    tail = fh.read()
    at = tail.rfind(b"PK\x05\x06")
    if at < 0 or len(tail) - at < 22:
        return  # zipfile finds the record or reports the zip damaged
    entries, directory_bytes = struct.unpack("<HI", tail[at + 10:at + 16])
    if (entries == 0xFFFF or directory_bytes == 0xFFFFFFFF) and at >= 20 and tail[at - 20:at - 16] == b"PK\x06\x07":
        fh.seek(struct.unpack("<Q", tail[at - 12:at - 4])[0])  # zip64: the real numbers
        record = fh.read(56)
        if record[:4] == b"PK\x06\x06" and len(record) == 56:
            entries, directory_bytes = struct.unpack("<QQ", record[32:48])
    if entries > limits.max_members:
        raise InputError(bundle_name, f"the zip holds {entries} entries; a bundle holds at most "
                                      f"{limits.max_members} files")
    if directory_bytes > limits.max_members * _MAX_DIRECTORY_BYTES_PER_ENTRY:
        raise InputError(bundle_name, f"the zip's directory takes {directory_bytes} bytes, more than "
                                      f"{limits.max_members} files need; a damaged or crafted zip")
    fh.seek(0)


def _zip_members(zf: zipfile.ZipFile, bundle_name: str, limits: BundleLimits) -> list[_Member]:
    infos = zf.infolist()
    if limits.max_members is not None and len(infos) > limits.max_members:
        raise InputError(bundle_name, f"the zip holds {len(infos)} entries; a bundle holds at most "
                                      f"{limits.max_members} files")
    infos = [i for i in infos if not i.is_dir() and not _is_zip_junk(i.filename)]
    names = [PurePosixPath(i.filename.replace("\\", "/")).as_posix() for i in infos]
    prefix = _common_top_folder(names)
    members, seen = [], set()
    for info, name in zip(infos, names):
        key = name[len(prefix):]
        if key in seen:
            raise InputError(bundle_name, f"the zip holds two files named {key}")
        seen.add(key)
        members.append(_Member(key, info.file_size, lambda info=info: zf.open(info)))
    _check_members(members, bundle_name, limits)
    return members


def check_member_names(names: list[str]) -> None:
    """Refuse names a bundle cannot hold as files of a folder (its raw files are kept under them and may be
    unpacked again): empty, absolute or leading out of the bundle (``..``), control characters, a part (between
    slashes) longer than :data:`MAX_NAME_PART_BYTES` or the whole longer than :data:`MAX_MEMBER_NAME_BYTES`
    (UTF-8), or a name that is both a file and a folder of another (``a.txt`` and ``a.txt/b.txt``).

    Raises:
        InputError: ``file`` the offending name.
    """
    for name in names:
        pure = PurePosixPath(name)
        shown = name if len(name) <= 80 else name[:60] + "…" + name[-12:]
        if not name or pure.is_absolute() or ".." in pure.parts or pure.as_posix() in (".", ""):
            raise InputError(shown or "(unnamed file)", "not an acceptable file name inside a bundle (empty, "
                                                        "absolute, or leading out of the bundle with ..)")
        if any(unicodedata.category(c) == "Cc" for c in name):
            raise InputError(repr(shown), "not an acceptable file name inside a bundle: it holds control "
                                          "characters")
        if len(name.encode("utf-8")) > MAX_MEMBER_NAME_BYTES:
            raise InputError(shown, f"not an acceptable file name inside a bundle: longer than "
                                    f"{MAX_MEMBER_NAME_BYTES} bytes")
        part = max(pure.parts, key=lambda s: len(s.encode("utf-8")))
        if len(part.encode("utf-8")) > MAX_NAME_PART_BYTES:
            raise InputError(shown, f"not an acceptable file name inside a bundle: a name of "
                                    f"{len(part.encode('utf-8'))} bytes (file systems allow "
                                    f"{MAX_NAME_PART_BYTES})")
    files = set(names)
    for name in names:
        for parent in PurePosixPath(name).parents:
            if parent.as_posix() in files:
                raise InputError(parent.as_posix(), f"is both a file and the folder of {name} in the bundle; "
                                                    f"rename one of them")


def _check_members(members: list[_Member], bundle_name: str, limits: BundleLimits) -> None:
    """Names and declared sizes against the limits, before anything is read."""
    if limits.names:
        check_member_names([m.key for m in members])
    for m in members:
        cap = _member_cap(m.key, limits)
        if cap is not None and m.size > cap:
            raise InputError(m.key, _too_large(m.key, m.size, cap))
    total = sum(m.size for m in members)
    if limits.max_total_bytes is not None and total > limits.max_total_bytes:
        raise InputError(bundle_name, f"the bundle unpacks to {total / _MiB:.0f} MB, more than the limit of "
                                      f"{limits.max_total_bytes / _MiB:g} MB")


def _member_cap(key: str, limits: BundleLimits) -> int | None:
    caps = [c for c in (limits.max_member_bytes, limits.max_json_bytes if key in _JSON_FILES else None)
            if c is not None]
    return min(caps) if caps else None


def _too_large(key: str, size: int | None, cap: int) -> str:
    size_txt = "more" if size is None else f"{size / _MiB:.1f} MB" if size >= _MiB else f"{size} bytes"
    kind = "JSON file" if key in _JSON_FILES else "file"
    return f"unpacks to {size_txt}, more than the limit of {cap / _MiB:g} MB per {kind} of a bundle"


def _read_members(members: list[_Member], bundle_name: str, limits: BundleLimits
                  ) -> tuple[dict[str, bytes], dict[str, ImuRecording] | None]:
    """Every member's bytes, streamed against the limits; the two sensor files parsed while they stream (None
    when the bundle has not both). Nothing is read when a required file is missing."""
    keys = [m.key for m in members]
    has_csvs = UPPER_ARM_FILE in keys and FOREARM_FILE in keys
    if not has_csvs and LIVE_STREAM_FILE not in keys:
        _raise_missing(keys, bundle_name)
    total = [0]

    def pieces(m: _Member) -> Iterator[bytes]:
        cap, read = _member_cap(m.key, limits), 0
        with m.open() as fh:
            for chunk in file_chunks(fh, m.key):
                read += len(chunk)
                total[0] += len(chunk)
                if cap is not None and read > cap:   # a zip that understates a size, a file that grew
                    raise InputError(m.key, _too_large(m.key, None, cap))
                if limits.max_total_bytes is not None and total[0] > limits.max_total_bytes:
                    raise InputError(bundle_name, f"the bundle unpacks to more than the limit of "
                                                  f"{limits.max_total_bytes / _MiB:g} MB")
                yield chunk

    data: dict[str, bytes] = {}
    imus: dict[str, ImuRecording] = {}
    order = sorted(members, key=lambda m: (m.key != UPPER_ARM_FILE, m.key != FOREARM_FILE))
    for m in order:
        buf = io.BytesIO() if m.data is None else None
        with contextlib.closing(pieces(m)) as it:
            it = it if buf is None else _tee(it, buf)
            if has_csvs and m.key in (UPPER_ARM_FILE, FOREARM_FILE):
                imus[m.key] = read_xio_chunks(it, m.key, limits.max_samples)
            else:
                for _ in it:
                    pass
        data[m.key] = m.data if buf is None else buf.getvalue()  # BytesIO hands over its buffer: no copy
    return {k: data[k] for k in keys}, (imus if has_csvs else None)


def _tee(chunks: Iterator[bytes], buf: io.BytesIO) -> Iterator[bytes]:
    for chunk in chunks:
        buf.write(chunk)
        yield chunk


def _raise_missing(keys: list[str], bundle_name: str) -> None:
    missing = [f for f in (UPPER_ARM_FILE, FOREARM_FILE) if f not in keys]
    have = ", ".join(sorted(keys)) if keys else "no files at all"
    nested = sorted(n for n in keys if "/" in n and n.rsplit("/", 1)[1] in missing)
    wrong_case = sorted(n for n in keys if n not in missing and n.lower() in missing)
    hint = (f" (found {', '.join(nested)}: the files must be at the top of the bundle)" if nested else
            f" (names must match exactly, found {', '.join(wrong_case)})" if wrong_case else "")
    raise InputError(bundle_name, f"{' and '.join(missing)} missing from the bundle{hint}; it contains: "
                                  f"{have}. A bundle needs {UPPER_ARM_FILE} and {FOREARM_FILE} (or a "
                                  f"recorded live stream, {LIVE_STREAM_FILE})")


def _build(files: dict[str, bytes], imus: dict[str, ImuRecording] | None, source: str, bundle_name: str,
           limits: BundleLimits) -> SessionBundle:
    """The bundle from its files (the sensor files already parsed, or ``live_stream.txt`` to read)."""
    if imus is None:
        upper, fore, reader_warnings = _read_live_stream(files[LIVE_STREAM_FILE], limits)
    else:
        upper, fore, reader_warnings = _on_one_clock(imus[UPPER_ARM_FILE], imus[FOREARM_FILE], bundle_name)
    calibration = parse_bundle_calibration(files[CALIBRATION_FILE]) if CALIBRATION_FILE in files else {}
    if "upper_arm" in calibration:  # eq. 73, before anything else
        upper = apply_calibration(upper, calibration["upper_arm"])
    if "forearm" in calibration:
        fore = apply_calibration(fore, calibration["forearm"])

    if SESSION_FILE in files:
        athlete, warnings = parse_session_json(files[SESSION_FILE])
        ball_mass_kg = parse_ball_mass(files[SESSION_FILE])
    else:
        athlete, warnings, ball_mass_kg = build_athlete(), [], DEFAULT_BALL_MASS_KG
    return SessionBundle(
        recording=ArmRecording(upper_arm=upper, forearm=fore),
        athlete=athlete,
        source=source,
        raw_files=files,
        warnings=tuple(reader_warnings + warnings),
        ball_mass_kg=ball_mass_kg,
        calibrated=tuple(sorted(calibration)),
    )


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


def _read_live_stream(data: bytes, limits: BundleLimits = NO_LIMITS
                      ) -> tuple[ImuRecording, ImuRecording, list[str]]:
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
    for sensor, imu in (("upper_arm", rec.upper_arm), ("forearm", rec.forearm)):
        _check_plausible(imu, LIVE_STREAM_FILE, sensor, limits)
    return rec.upper_arm, rec.forearm, warnings


def _check_plausible(imu: ImuRecording, file: str, sensor: str, limits: BundleLimits) -> None:
    """What the CSV reader refuses, for samples that came another way (a live stream): more than
    ``limits.max_samples``, a value outside :data:`~throwlab.formats.xio_csv.PLAUSIBLE_ABS`, samples closer
    than :data:`~throwlab.formats.xio_csv.MIN_SAMPLE_INTERVAL_S`. Raises InputError naming the sensor and time."""
    if limits.max_samples is not None and imu.n_samples > limits.max_samples:
        raise InputError(file, f"{sensor}: more than {limits.max_samples} samples; split the session into shorter "
                               f"recordings")
    cols = [imu.t_s[:, None], np.asarray(imu.gyr_rps) * (180.0 / math.pi),
            np.asarray(imu.acc_mps2) / STANDARD_GRAVITY_MPS2] + ([imu.mag_ut] if imu.mag_ut is not None else [])
    file_units = np.hstack(cols)
    names = XIO_COLUMNS[:file_units.shape[1]]
    limit = np.array([PLAUSIBLE_ABS[c][0] for c in names])
    bad = np.argwhere(~(np.abs(file_units) <= limit))
    if bad.size:
        row, col = (int(i) for i in bad[0])
        raise InputError(file, f"{sensor} at {imu.t_s[row]:.6f} s: {file_units[row, col]:g} "
                               f"{PLAUSIBLE_ABS[names[col]][1]} is outside the plausible range (at most "
                               f"±{limit[col]:g})", field=names[col])
    close = np.flatnonzero(np.diff(imu.t_s) < MIN_SAMPLE_INTERVAL_S)
    if close.size:
        i = int(close[0])
        raise InputError(file, f"{sensor}: samples at {imu.t_s[i]!r} s and {imu.t_s[i + 1]!r} s are closer than "
                               f"{MIN_SAMPLE_INTERVAL_S * 1e6:g} µs (a sample rate of at most 1 MHz)",
                         field=TIME_COLUMN)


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
    """Parse ``session.json`` content: ``{"athlete": {...}, "ball": ..., "ball_mass_kg": ...}`` (see
    :func:`athlete_from_json` and :func:`parse_ball_mass`).

    Returns:
        (athlete, warnings): the defaults of :func:`athlete_from_json` when there is no ``"athlete"``; one
        warning per unknown key (which is ignored), e.g. ``session.json: unknown key "athelete" ignored (did
        you mean ...)``.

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
    except RecursionError:
        raise InputError(SESSION_FILE, "not a session.json: lists or objects nested too deeply (a real one is "
                                       "3 levels deep)") from None
    if not isinstance(doc, dict):
        raise InputError(SESSION_FILE, f'must be a JSON object like {{"athlete": {{...}}}}, not '
                                       f"{_json_type(doc)}")
    _warn_unknown(doc, ("athlete", "ball", "ball_mass_kg"), "", warnings)
    athlete_obj = doc.get("athlete")
    if athlete_obj is None:
        return build_athlete(), warnings
    athlete, more = athlete_from_json(athlete_obj)
    return athlete, warnings + more


def parse_ball_mass(content: bytes) -> float:
    """The ball held until release, kg, from session.json's optional top-level ``"ball"`` ("baseball" 0.145,
    "softball" 0.19 or "none" 0; :data:`BALL_MASSES_KG`) or ``"ball_mass_kg"`` (0–1 kg; both may be given
    when they agree); a baseball (:data:`DEFAULT_BALL_MASS_KG`) when neither is. Call after
    :func:`parse_session_json` has validated the file as JSON.

    Raises:
        InputError: ``field`` "ball" (not one of the names) or "ball_mass_kg" (out of range, or not the
            named ball's mass).
    """
    doc = json.loads(content.decode("utf-8-sig"))
    if not isinstance(doc, dict):
        return DEFAULT_BALL_MASS_KG
    mass = _number(doc, "ball_mass_kg", "", SESSION_FILE, BALL_MASS_RANGE_KG, "kg")
    name = doc.get("ball")
    if name is None:
        return DEFAULT_BALL_MASS_KG if mass is None else mass
    key = name.strip().lower() if isinstance(name, str) else None
    if key not in BALL_MASSES_KG:
        raise InputError(SESSION_FILE, f"must be one of {', '.join(map(json.dumps, BALL_MASSES_KG))} (or give "
                                       f'"ball_mass_kg" for another ball), not {_shown(name)}', field="ball")
    if mass is not None and abs(mass - BALL_MASSES_KG[key]) > 1e-12:
        raise InputError(SESSION_FILE, f'{mass:g} kg is not the mass of "ball": "{key}" '
                                       f"({BALL_MASSES_KG[key]:g} kg); give one of the two", field="ball_mass_kg")
    return BALL_MASSES_KG[key]


def athlete_from_json(obj: Any, file: str = SESSION_FILE, path: str = "athlete") -> tuple[Athlete, list[str]]:
    """The inverse of :func:`athlete_to_json`: validate a session.json ``"athlete"`` object.

    Every key is optional (null counts as absent): ``body_mass_kg`` (20–250 kg, default 75),
    ``handedness`` ("right"/"left", default "right"), ``height_m`` (1.0–2.5 m; default de Leva's sample
    stature for the sex), ``sex`` ("male", "female" or "unspecified", the default: the mean of the two
    tables), ``body_table`` ("de_leva_1996", the default; "dempster_winter"; "seed_table8"), and per segment
    ``upper_arm``/``forearm``: ``length_m`` (0.1–0.6 m), ``mass_kg`` (> 0, at most 25 kg),
    ``com_from_proximal_m`` (0 < com < length), ``inertia_com_kgm2`` ([Ixx, Iyy, Izz] > 0 and at most
    2.5 kg·m², each at most the sum of the other two) and ``sensor_position_m`` ([x, y, z] m in the segment
    frame, within 1 m of the joint). What is given counts as measured; the rest is estimated from the table
    (:func:`throwlab.motion.anthropometry.build_athlete`). ``estimated`` (written by
    :func:`athlete_to_json`): the paths (``"height_m"``, ``"upper_arm.mass_kg"``, …) whose values in the
    object are estimates, estimated again here (so they follow a new body mass, height or table).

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
    estimated = _estimated(obj, path, file, warnings)

    body_mass_kg = _number(obj, "body_mass_kg", path, file, BODY_MASS_RANGE_KG, "kg")
    if body_mass_kg is None:
        body_mass_kg = DEFAULT_BODY_MASS_KG
    handedness = _choice(obj, "handedness", ("right", "left"), "right", path, file)
    height_m = _number(obj, "height_m", path, file, HEIGHT_RANGE_M, "m")
    if "height_m" in estimated:
        height_m = None
    sex = _choice(obj, "sex", SEXES, "unspecified", path, file)
    table = _choice(obj, "body_table", BODY_TABLES, DEFAULT_BODY_TABLE, path, file)

    given = {key: _segment_given(obj.get(key), f"{path}.{key}", file, warnings,
                                 tuple(p.split(".", 1)[1] for p in estimated if p.startswith(key + ".")))
             for key in SEGMENTS}
    athlete = build_athlete(body_mass_kg, handedness, height_m, sex, table, given["upper_arm"], given["forearm"])
    for key in SEGMENTS:
        _check_segment(getattr(athlete, key), given[key], f"{path}.{key}", file)
    return athlete, warnings


def _choice(obj: dict, key: str, allowed: tuple[str, ...], default: str, path: str, file: str) -> str:
    """``obj[key]``, one of ``allowed`` (case and surrounding blanks ignored), ``default`` when absent/null."""
    v = obj.get(key)
    if v is None:
        return default
    if not isinstance(v, str) or v.strip().lower() not in allowed:
        names = " or ".join(f'"{a}"' for a in allowed) if len(allowed) == 2 else \
            ", ".join(f'"{a}"' for a in allowed[:-1]) + f' or "{allowed[-1]}"'
        raise InputError(file, f"must be {names}, not {_shown(v)}", field=f"{path}.{key}")
    return v.strip().lower()


def _estimated(obj: dict, path: str, file: str, warnings: list[str]) -> tuple[str, ...]:
    """The athlete object's ``"estimated"`` list (paths whose values are to be estimated again)."""
    v = obj.get("estimated")
    if v is None:
        return ()
    if not isinstance(v, list) or not all(isinstance(x, str) for x in v):
        raise InputError(file, f'must be a list of value names like "upper_arm.mass_kg", not {_shown(v)}',
                         field=f"{path}.estimated")
    for x in v:
        if x not in _ESTIMABLE:
            warnings.append(f'{file}: unknown name "{x}" in "{path}.estimated" ignored')
    return tuple(x for x in v if x in _ESTIMABLE)


def _segment_given(obj: Any, path: str, file: str, warnings: list[str], estimated: tuple[str, ...]) -> SegmentGiven:
    """A segment object's measured values (each validated on its own; ``estimated`` ones left out)."""
    if obj is None:
        return SegmentGiven()
    if not isinstance(obj, dict):
        raise InputError(file, f"must be an object with keys {', '.join(_SEGMENT_KEYS)}, not {_json_type(obj)}",
                         field=path)
    _warn_unknown(obj, _SEGMENT_KEYS, path + ".", warnings, file)
    length_m = _number(obj, "length_m", path, file, SEGMENT_LENGTH_RANGE_M, "m")
    mass_kg = _number(obj, "mass_kg", path, file, (0.0, None), "kg")
    if mass_kg is not None and mass_kg > MAX_SEGMENT_MASS_KG:
        raise InputError(file, f"{mass_kg:g} kg is more than a segment of the arm weighs (at most "
                               f"{MAX_SEGMENT_MASS_KG:g} kg; the value is in kilograms)", field=f"{path}.mass_kg")
    com_m = _number(obj, "com_from_proximal_m", path, file, (0.0, None), "m")
    inertia = _vector(obj, "inertia_com_kgm2", path, file, positive=True)
    if inertia is not None and not (inertia <= MAX_SEGMENT_INERTIA_KGM2).all():
        raise InputError(file, f"{float(inertia.max()):g} kg·m² is more than a segment of the arm can have (each "
                               f"moment at most {MAX_SEGMENT_INERTIA_KGM2:g} kg·m², about the centre of mass)",
                         field=f"{path}.inertia_com_kgm2")
    if inertia is not None and any(inertia[k] > inertia[(k + 1) % 3] + inertia[(k + 2) % 3] + 1e-12
                                   for k in range(3)):
        raise InputError(file, "not physically possible: each principal moment must be at most the sum of "
                               "the other two (check the order Ixx, Iyy, Izz and the units kg·m²)",
                         field=f"{path}.inertia_com_kgm2")
    sensor = _vector(obj, "sensor_position_m", path, file, positive=False)
    if sensor is not None and (not (np.abs(sensor) <= MAX_SENSOR_DISTANCE_M).all()
                               or float(np.linalg.norm(sensor)) > MAX_SENSOR_DISTANCE_M):
        raise InputError(file, f"the sensor must be within {MAX_SENSOR_DISTANCE_M:g} m of the joint "
                               f"(values are in metres)", field=f"{path}.sensor_position_m")
    values = {"length_m": length_m, "mass_kg": mass_kg, "com_from_proximal_m": com_m,
              "inertia_com_kgm2": inertia, "sensor_position_m": sensor}
    return SegmentGiven(**{k: None if k in estimated else v for k, v in values.items()})


def _check_segment(seg: SegmentParams, given: SegmentGiven, path: str, file: str) -> None:
    """Checks across a segment's values, once the missing ones are estimated."""
    if given.com_from_proximal_m is not None and not given.com_from_proximal_m < seg.length_m:
        how = "" if given.length_m is not None else " (estimated from the height)"
        raise InputError(file, f"the centre of mass must lie between the joints: {given.com_from_proximal_m} m "
                               f"is not less than the segment length {seg.length_m:g} m{how}",
                         field=f"{path}.com_from_proximal_m")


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
        raise InputError(file, f"must be a number ({unit}), not {_shown(v)}", field=field)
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
        raise InputError(file, f"must be a list of {what}, not {_shown(v)}", field=field)
    arr = np.array([float(x) for x in v])
    if not np.isfinite(arr).all():
        raise InputError(file, f"must be a list of {what} (finite)", field=field)
    if positive and not (arr > 0).all():
        raise InputError(file, f"must be a list of {what}, got {_shown(v)}", field=field)
    return arr


def _warn_unknown(obj: dict, known: tuple[str, ...], prefix: str, warnings: list[str],
                  file: str = SESSION_FILE) -> None:
    for key in obj:
        if key not in known:
            hint = get_close_matches(key, known, n=1, cutoff=0.6)
            dym = f' (did you mean "{hint[0]}"?)' if hint else ""
            warnings.append(f'{file}: unknown key "{prefix}{key}" ignored{dym}')


def _shown(v: Any, limit: int = 60) -> str:
    """A JSON value for a message, cut to ``limit`` characters."""
    try:
        text = json.dumps(v, ensure_ascii=False)
    except RecursionError:
        return "a deeply nested list" if isinstance(v, list) else "a deeply nested object"
    return text if len(text) <= limit else text[:limit - 1] + "…"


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
    Units as the keys say: kg, m, kg·m²; vectors as 3-element lists. With a ``body_model`` (an athlete built
    from a table) also ``height_m``, ``sex``, ``body_table`` and ``estimated``: the values that are the
    table's estimates (read back as estimates: they follow a new body mass, height or table).
    """
    def seg(s: SegmentParams) -> dict:
        return {
            "length_m": float(s.length_m),
            "mass_kg": float(s.mass_kg),
            "com_from_proximal_m": float(s.com_from_proximal_m),
            "inertia_com_kgm2": [float(x) for x in np.asarray(s.inertia_com_kgm2).reshape(3)],
            "sensor_position_m": [float(x) for x in np.asarray(s.sensor_position_m).reshape(3)],
        }

    out: dict = {"body_mass_kg": float(athlete.body_mass_kg), "handedness": athlete.handedness}
    model = athlete.body_model
    if model is not None:
        out.update(height_m=float(model.height_m), sex=model.sex, body_table=model.table)
    out.update(upper_arm=seg(athlete.upper_arm), forearm=seg(athlete.forearm))
    if model is not None:
        out["estimated"] = list(model.estimated)
    return out


# ----------------------------------------------------------------------------------------------- writing


def write_bundle(path: str | os.PathLike, recording: ArmRecording | Mapping[str, ImuRecording],
                 athlete: Athlete | None = None,
                 extra_files: dict[str, bytes | str] | None = None, ball_mass_kg: float | None = None) -> None:
    """Write a session bundle: a ``.zip`` when ``path`` ends with ``.zip``, otherwise a folder.

    Args:
        path: the zip file (replaced if present) or folder (created if needed; files of the same names are
            overwritten, others left alone).
        recording: written as ``upper_arm.csv`` and ``forearm.csv`` (see ``format_xio_csv``): an
            ArmRecording (both files with the same rows), or each sensor's own samples as
            ``{"upper_arm": ImuRecording, "forearm": ImuRecording}`` (any rows, e.g. ``SimulatedSession.files``:
            sensors that lost samples independently; :func:`load_bundle` puts them on one clock).
        athlete: written as ``session.json`` (``{"athlete": athlete_to_json(athlete)}``) when given.
        ball_mass_kg: written into ``session.json`` (beside the athlete, or alone) when given, 0 included
            (None: not written; the reader then assumes a baseball, :data:`DEFAULT_BALL_MASS_KG`).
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
        doc = {"athlete": obj, **({"ball_mass_kg": ball_mass_kg} if ball_mass_kg is not None else {})}
        files[SESSION_FILE] = (json.dumps(doc, indent=2) + "\n").encode("utf-8")
    elif ball_mass_kg is not None:  # the reader's default athlete, this ball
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
