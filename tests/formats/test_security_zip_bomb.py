"""Security audit (issue 12, item 1): reading a bundle takes bounded memory, whatever the bundle holds.

The audit's zip bomb: 859 KB expanding to 256 MiB pushed a worker to 3.1 GB (~12 bytes per unpacked byte): the
whole member was unpacked, decoded and split into Python strings before the reader failed at line 3. Now a
zip's directory is checked first (entries, names, declared sizes against ``BundleLimits``), members stream in
pieces counted against the same limits, and the sensor files are parsed while they stream, so reading stops at
the first bad line. Here, in the reader itself:

- the bomb (under the size limits) is refused at line 3 after unpacking ~1 MB of it, in a child process whose
  peak RSS stays near its start-up size (before: 2.7 GB for this file, measured with the same child);
- a member whose declared size is over a limit is refused from the directory alone (its data is never read:
  the test damages it, and the answer is still about its size); a zip whose directory understates a size
  cannot unpack more than it declared; a folder's oversized file is refused from its size;
- a line longer than ``MAX_LINE_BYTES``, more rows than ``max_samples``, too many entries: refused early;
- streaming is exact: any piece size gives the same samples and the same error lines as one piece.
"""

from __future__ import annotations

import io
import struct
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from throwlab.formats import InputError, format_xio_csv, load_bundle
from throwlab.formats.bundle import BundleLimits, load_bundle_files
from throwlab.formats.xio_csv import MAX_LINE_BYTES, read_xio_chunks, read_xio_csv

from ..zip_bombs import HEADER, ROW0, MiB, set_declared_size, write_bomb


@pytest.fixture(scope="module")
def bomb(tmp_path_factory) -> Path:
    """200 MiB of "0" lines after one valid row: under the default limits (256 MiB per file)."""
    return write_bomb(tmp_path_factory.mktemp("bomb") / "bomb.zip", 200)


#: Printed by a child at exit: its own peak RSS. (Its ru_maxrss would not do: Linux carries the parent's
#: peak at the fork over to the child, and this test's parent may be larger than any bomb.)
PRINT_PEAK = """
import atexit
def _peak():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            print("PEAK_KB", line.split()[1])
atexit.register(_peak)
"""


def _peak_of(code: str) -> tuple[str, float]:
    """Run ``code`` in a fresh Python: (its stdout + stderr, its own peak RSS in MiB)."""
    r = subprocess.run([sys.executable, "-c", PRINT_PEAK + code], capture_output=True, text=True, timeout=300)
    out = r.stdout + r.stderr
    return out, int(out.rsplit("PEAK_KB", 1)[1].split()[0]) / 1024


def test_the_zip_bomb_is_refused_at_line_3_in_bounded_memory(bomb):
    """The child's peak RSS: importing the reader alone, then reading the bomb (stops at line 3)."""
    imports = "import throwlab.formats.bundle, numpy\n"
    _, baseline = _peak_of(imports + "print('ok')")
    out, peak = _peak_of(imports + textwrap.dedent(f"""
        from throwlab.formats import InputError, load_bundle
        try:
            load_bundle({str(bomb)!r})
        except InputError as e:
            print("refused:", e)
    """))
    assert "refused: upper_arm.csv, line 3: this row has 1 value but the header has 10 columns" in out, out
    assert peak - baseline < 64, f"reading the bomb took {peak - baseline:.0f} MiB above the {baseline:.0f} MiB " \
                                 f"of the imports (before the fix: ~2600 MiB)"


def test_reading_stops_at_the_first_bad_line(bomb, monkeypatch):
    """What the bomb's member gives up before the refusal: the first piece or two, not its 200 MiB."""
    pulled = []
    original = zipfile.ZipExtFile.read

    def counting_read(self, n=-1):
        data = original(self, n)
        pulled.append(len(data))
        return data

    monkeypatch.setattr(zipfile.ZipExtFile, "read", counting_read)
    with pytest.raises(InputError) as ei:
        load_bundle(bomb)
    assert (ei.value.file, ei.value.line) == ("upper_arm.csv", 3)
    assert sum(pulled) <= 2 * MiB, sum(pulled)


def test_a_member_declared_over_the_limit_is_refused_without_reading_it(tmp_path):
    path = write_bomb(tmp_path / "big.zip", 2)
    set_declared_size(path, "upper_arm.csv", 300 * MiB)   # its data holds 2 MiB: reading it would be "damaged"
    with pytest.raises(InputError) as ei:
        load_bundle(path)
    assert ei.value.file == "upper_arm.csv"
    assert "unpacks to 300.0 MB, more than the limit of 256 MB per file" in ei.value.reason
    limits = BundleLimits(max_member_bytes=1 * MiB)
    with pytest.raises(InputError, match="limit of 1 MB per file"):
        load_bundle(write_bomb(tmp_path / "small.zip", 2), limits)


def test_a_zip_that_understates_a_size_unpacks_no_more_than_it_declares(tmp_path, monkeypatch):
    path = write_bomb(tmp_path / "liar.zip", 50, line=ROW0)   # 50 MiB of valid-looking rows …
    set_declared_size(path, "upper_arm.csv", 4096)            # … declared as 4 kB
    pulled = []
    original = zipfile.ZipExtFile.read
    monkeypatch.setattr(zipfile.ZipExtFile, "read", lambda self, n=-1: pulled.append(n) or original(self, n))
    with pytest.raises(InputError) as ei:
        load_bundle(path)
    assert "damaged" in ei.value.reason          # zipfile stops at the declared size; the CRC then fails
    assert len(pulled) <= 3


def test_the_total_limit_and_the_entry_count_are_checked_before_reading(tmp_path):
    path = write_bomb(tmp_path / "two.zip", 3)
    with pytest.raises(InputError, match="unpacks to 3 MB, more than the limit of 2 MB"):
        load_bundle(path, BundleLimits(max_total_bytes=2 * MiB))
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for i in range(150):
            zf.writestr(f"{i}.txt", b"")
    (tmp_path / "many.zip").write_bytes(buf.getvalue())
    with pytest.raises(InputError, match="the zip holds 150 entries; a bundle holds at most 100 files"):
        load_bundle(tmp_path / "many.zip")


def test_a_zip_whose_end_record_understates_its_entries_is_refused_before_its_directory_is_parsed(
        tmp_path, monkeypatch):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for i in range(20_000):
            zf.writestr(f"{i:x}", b"")
    raw = bytearray(buf.getvalue())
    at = raw.rindex(b"PK\x05\x06")
    struct.pack_into("<HH", raw, at + 8, 3, 3)   # "3 entries" (this disk, in all): the directory holds 20 000
    (tmp_path / "crafted.zip").write_bytes(bytes(raw))
    parsed = []
    monkeypatch.setattr(zipfile.ZipFile, "_RealGetContents", lambda self: parsed.append(1))
    with pytest.raises(InputError, match="the zip's directory takes .* bytes, more than 100 files need"):
        load_bundle(tmp_path / "crafted.zip")
    assert parsed == []


def test_json_files_have_their_own_small_limit(tmp_path, h):
    files = {"upper_arm.csv": HEADER + ROW0, "forearm.csv": HEADER + ROW0,
             "session.json": b'{"athlete": {}, "pad": "' + b"x" * (2 * MiB) + b'"}'}
    with pytest.raises(InputError) as ei:
        load_bundle_files(files, "b")
    assert ei.value.file == "session.json" and "limit of 1 MB per JSON file" in ei.value.reason


def test_a_folder_file_over_the_limit_is_refused_from_its_size(tmp_path):
    folder = tmp_path / "f"
    folder.mkdir()
    (folder / "forearm.csv").write_bytes(HEADER + ROW0)
    with open(folder / "upper_arm.csv", "wb") as f:   # sparse: 300 MiB that occupy nothing
        f.truncate(300 * MiB)
    with pytest.raises(InputError) as ei:
        load_bundle(folder)
    assert ei.value.file == "upper_arm.csv" and "300.0 MB" in ei.value.reason
    with open(folder / "upper_arm.csv", "wb") as f:   # 100 MiB of NUL bytes: no line end within 4 kB
        f.write(HEADER + ROW0)
        f.truncate(100 * MiB)
    with pytest.raises(InputError) as ei:
        load_bundle(folder)
    assert (ei.value.file, ei.value.line) == ("upper_arm.csv", 3)
    assert f"longer than {MAX_LINE_BYTES} bytes" in ei.value.reason


def test_a_line_without_end_is_refused_after_max_line_bytes(tmp_path, monkeypatch):
    pieces = iter([HEADER, ROW0] + [b"1" * 1000] * 10_000)
    taken = []

    def source():
        for p in pieces:
            taken.append(len(p))
            yield p

    with pytest.raises(InputError) as ei:
        read_xio_chunks(source(), "upper_arm.csv")
    assert ei.value.line == 3 and "longer than 4096 bytes" in ei.value.reason
    assert sum(taken) < 10_000


def test_more_samples_than_the_limit_are_refused(h):
    rows = h.csv_rows(500)
    text = h.csv_text(rows)
    assert read_xio_csv(text, name="u.csv", max_samples=500).n_samples == 500
    with pytest.raises(InputError) as ei:
        read_xio_csv(text, name="u.csv", max_samples=499)
    assert ei.value.line == 501 and "more than 499 samples" in ei.value.reason
    files = {"upper_arm.csv": text, "forearm.csv": text}
    with pytest.raises(InputError, match="more than 100 samples"):
        load_bundle_files(files, "b", BundleLimits(max_samples=100))


# --------------------------------------------------------------------------- streaming is exact


def _pieces(data: bytes, sizes: list[int]):
    i, k = 0, 0
    while i < len(data):
        n = sizes[k % len(sizes)]
        yield data[i:i + n]
        i, k = i + n, k + 1


def _result(fn):
    try:
        rec = fn()
        return ("ok", rec.t_s.tolist(), rec.gyr_rps.tolist(), rec.acc_mps2.tolist(),
                None if rec.mag_ut is None else rec.mag_ut.tolist())
    except InputError as e:
        return ("error", e.file, e.line, e.field, e.reason)


variants = st.sampled_from(["ok", "crlf", "cr", "bom", "blank-end", "blank-inside", "bad-cell", "backwards",
                            "short-row", "tiny-step", "huge-gyro", "nan"])


@settings(max_examples=80, deadline=None)
@given(variant=variants, sizes=st.lists(st.integers(1, 700), min_size=1, max_size=4), n=st.integers(1, 40),
       at=st.integers(0, 39))
def test_any_piece_sizes_give_the_same_samples_and_errors(h, variant, sizes, n, at):
    rows = h.csv_rows(n)
    at = min(at, n - 1)
    cells = rows[at].split(",")
    if variant == "bad-cell":
        cells[3] = "x1"
    elif variant == "backwards" and at > 0:
        cells[0] = "-1.0"
    elif variant == "short-row":
        cells = cells[:-1]
    elif variant == "tiny-step" and at > 0:
        cells[0] = repr(float(rows[at - 1].split(",")[0]) + 1e-9)
    elif variant == "huge-gyro":
        cells[2] = "1e300"
    elif variant == "nan":
        cells[5] = "nan"
    rows[at] = ",".join(cells)
    if variant == "blank-inside":
        rows.insert(at, "  ")
    text = h.csv_text(rows)
    if variant == "crlf":
        text = text.replace(b"\n", b"\r\n")
    elif variant == "cr":
        text = text.replace(b"\n", b"\r")
    elif variant == "bom":
        text = b"\xef\xbb\xbf" + text
    elif variant == "blank-end":
        text += b"\n \n\t\n"
    whole = _result(lambda: read_xio_chunks([text], "u.csv"))
    assert _result(lambda: read_xio_chunks(_pieces(text, sizes), "u.csv")) == whole
    assert _result(lambda: read_xio_csv(text, name="u.csv")) == whole
    if variant in ("bad-cell", "short-row", "huge-gyro", "nan") or (variant in ("backwards", "tiny-step")
                                                                   and at > 0):
        assert whole[0] == "error" and whole[2] == at + 2, whole
    elif variant == "blank-inside":
        assert whole[0] == "error" and whole[2] == at + 2 and "empty line" in whole[4], whole
    else:
        assert whole[0] == "ok" and len(whole[1]) == n


def test_a_10_minute_1khz_file_reads_the_same_in_pieces(h):
    """Large enough for many pieces (1 MiB each) and the fast path; the values equal Python's float()."""
    rng = np.random.default_rng(3)
    n = 60_000
    arm = h.make_arm(n, fs_hz=1000.0)
    text = format_xio_csv(arm.upper_arm).encode()
    rec = read_xio_csv(text, name="u.csv")
    ref = np.array([[float(c) for c in line.split(",")] for line in text.decode().splitlines()[1:]])
    np.testing.assert_array_equal(rec.t_s, ref[:, 0])
    np.testing.assert_array_equal(rec.mag_ut, ref[:, 7:10])
    odd = read_xio_chunks(_pieces(text, [int(x) for x in rng.integers(1, 300_000, 5)]), "u.csv")
    np.testing.assert_array_equal(odd.gyr_rps, rec.gyr_rps)
