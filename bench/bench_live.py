"""Live sessions through a real server: throw latency and sustained ingest rate (nothing asserted).

    python bench/bench_live.py             # (a) 4 throws at 1 kHz, real rate (~60 s); (b) a 3-min session
    python bench/bench_live.py --quick     # (a) 2 throws (~40 s); (b) a 1-min session
    python bench/bench_live.py --poll-ms 0 # (a) without polling GET /throws (websocket and SSE only)

A real server (uvicorn, SQLite file, default workers) runs on a temporary data folder; the bench is a
websocket client (``/api/v1/live/{id}``, bearer token) sending the protocol bytes of a simulated 1 kHz session
(``simulate_session`` + ``recording_to_lines``: both sensors, seq and magnetometer, ~100 bytes a line).

(a) **Latency**, target ≤ 100 ms. The session is sent at its real rate, in 5 ms chunks (what a serial reader
    hands over). The same chunks go through an in-process ``LineParser`` + ``LiveAnalyzer`` first, checking
    for complete throws at every chunk: the chunk whose ``feed`` returns a throw is where that throw's
    still detection ends (its after-still is long enough). Latency = from sending that chunk to the throw
    being visible, three ways: the websocket's ``throw`` message, the SSE ``event: throw`` of
    ``/live/{id}/events``, and ``GET /throws?session_id=…`` (polled every ``--poll-ms``, default 20 ms, from
    that send until it is listed, so polling does not load the server the rest of the time; the polls share
    the server process with the stream's worker, and ``--poll-ms 0`` leaves them out). Median and worst over
    the throws. Baseline: the in-process ``feed`` call of the chunk that completes the throw with the
    server's settings (the analysis alone). Also printed: how much later an in-process run with the
    server's settings (``LiveSettings()``: a look every ``check_every_s`` of data until the after-still
    shows, then a check at the exact data time it is long enough) reports each throw,
    and the websocket latency from that chunk (the server's worker merges queued frames when it falls
    behind, so its checks need not fall on the in-process run's chunks: it can be negative).
(b) **Ingest rate**, target ≥ 20 × real time. A multi-minute session is sent as fast as the server takes
    it (64 KiB frames; the websocket's flow control paces the sender); timed until every byte is
    acknowledged (``stats.received_bytes``) and until every throw the in-process run finds is stored.
    Samples/s count sample instants of both sensors (one upper-arm and one forearm line). Baselines, same
    bytes, same frames, this process: ``LineParser`` alone (the ratio the target is about) and ``LineParser``
    + ``LiveAnalyzer``.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "backend"))
sys.path.insert(0, str(HERE))

import numpy as np  # noqa: E402

from bench_server import ADMIN, API, Server, login  # noqa: E402

TARGET_LATENCY_S = 0.100
TARGET_REALTIME_X = 20.0
FS_HZ = 1000.0
CHUNK_S = 0.005
FRAME_BYTES = 65536


# --------------------------------------------------------------------------------------------- sessions


def simulated_stream(n_throws: int, seed: int):
    """(recording, athlete, stream bytes, (L,) line end offsets, (L,) line times) of a simulated session."""
    from throwlab.live.protocol import recording_to_lines
    from throwlab.motion.simulate import SimulationSettings, simulate_session

    sim = simulate_session(SimulationSettings(fs_hz=FS_HZ, n_throws=n_throws, seed=seed))
    rec = sim.recording
    lines = list(recording_to_lines(rec.upper_arm, rec.forearm))
    t = np.concatenate([rec.upper_arm.t_s, rec.forearm.t_s])
    t.sort(kind="stable")  # the lines' order: one clock, upper arm first at each instant
    ends = np.cumsum([len(x) for x in lines])
    return rec, sim.athlete, b"".join(lines), ends, t


def real_rate_chunks(data: bytes, ends: np.ndarray, t_s: np.ndarray) -> list[tuple[float, bytes]]:
    """The stream cut every CHUNK_S of device time: (due time s, bytes), a chunk being the lines of one 5 ms
    step, due at the step's end (when a serial reader would have collected it)."""
    k = np.floor(t_s / CHUNK_S + 1e-9).astype(np.int64)
    starts = np.concatenate([[0], np.flatnonzero(np.diff(k)) + 1])
    stops = np.concatenate([starts[1:], [len(k)]])
    at = np.concatenate([[0], ends])  # byte offset where line i starts
    return [(float((k[a] + 1) * CHUNK_S), data[at[a]:at[b]]) for a, b in zip(starts, stops)]


def frames_of(data: bytes, size: int) -> list[bytes]:
    """The stream in frames of at most ``size`` bytes, cut after a newline."""
    out, i = [], 0
    while i < len(data):
        j = data.rfind(b"\n", i, i + size) + 1 if i + size < len(data) else len(data)
        if j <= i:
            j = min(i + size, len(data))
        out.append(data[i:j])
        i = j
    return out


def in_process(chunks: list[bytes], athlete, check_every_s: float | None = None
               ) -> tuple[list[tuple[int, int, float]], float]:
    """LineParser + LiveAnalyzer (default settings, or completion checked every ``check_every_s`` of data)
    over the chunks: ([(throw index, chunk index, feed s)], total s)."""
    from throwlab.live.protocol import LineParser
    from throwlab.live.session import LiveAnalyzer, LiveSettings

    settings = LiveSettings() if check_every_s is None else LiveSettings(check_every_s=check_every_s)
    parser, live = LineParser(), LiveAnalyzer(athlete, settings)
    found = []
    t_total = time.perf_counter()
    for k, c in enumerate(chunks):
        t0 = time.perf_counter()
        new = live.feed(parser.feed(c))
        dt = time.perf_counter() - t0
        found += [(th.index, k, dt) for th in new]
    return found, time.perf_counter() - t_total


def parser_only_s(chunks: list[bytes], repeats: int = 3) -> float:
    from throwlab.live.protocol import LineParser

    best = float("inf")
    for _ in range(repeats):
        parser = LineParser()
        t0 = time.perf_counter()
        for c in chunks:
            parser.feed(c)
        best = min(best, time.perf_counter() - t0)
    return best


# ----------------------------------------------------------------------------------------------- client


class LiveClient:
    """One live session on the server, streamed over its websocket; records when each throw shows up."""

    def __init__(self, url: str, headers: dict, athlete_id: int) -> None:
        self.url, self.headers, self.athlete_id = url, headers, athlete_id
        self.session_id: int | None = None
        self.ws_seen: dict[int, float] = {}
        self.sse_seen: dict[int, float] = {}
        self.poll_seen: dict[int, float] = {}
        self.received_bytes = 0
        self.acked = asyncio.Event()
        self.expect_bytes = -1

    async def create(self, http) -> None:
        r = await http.post(f"{self.url}{API}/live", headers=self.headers, json={"athlete_id": self.athlete_id})
        r.raise_for_status()
        self.session_id = r.json()["session"]["id"]

    async def connect(self):
        from websockets.asyncio.client import connect

        ws = await connect(f"ws{self.url[4:]}{API}/live/{self.session_id}", additional_headers=self.headers,
                           compression=None, max_size=1 << 24)
        hello = json.loads(await ws.recv())
        if hello.get("type") != "hello":
            raise SystemExit(f"the server refused the stream: {hello}")
        return ws

    async def reader(self, ws) -> None:
        async for msg in ws:
            if isinstance(msg, bytes):
                continue
            m = json.loads(msg)
            if m.get("type") == "throw":
                self.ws_seen.setdefault(m["throw"]["index"], time.perf_counter())
            elif m.get("type") == "stats":
                self.received_bytes = max(self.received_bytes, int(m.get("received_bytes", 0)))
                if self.received_bytes >= self.expect_bytes >= 0:
                    self.acked.set()

    async def sse(self, http) -> None:
        async with http.stream("GET", f"{self.url}{API}/live/{self.session_id}/events", headers=self.headers,
                               timeout=None) as r:
            event = None
            async for line in r.aiter_lines():
                if line.startswith("event:"):
                    event = line[6:].strip()
                elif line.startswith("data:") and event == "throw":
                    self.sse_seen.setdefault(json.loads(line[5:])["index"], time.perf_counter())
                elif not line:
                    event = None

    async def poll_for(self, http, index: int, until_s: float, every_s: float = 0.005) -> None:
        """Poll the throws list until it has the throw ``index`` (or ``until_s`` passes)."""
        while time.perf_counter() < until_s and index not in self.poll_seen:
            r = await http.get(f"{self.url}{API}/throws", headers=self.headers,
                               params={"session_id": self.session_id, "limit": 500})
            now = time.perf_counter()
            for th in r.json()["items"]:
                self.poll_seen.setdefault(th["index"], now)
            await asyncio.sleep(every_s)

    async def stored_throws(self, http) -> int:
        r = await http.get(f"{self.url}{API}/throws", headers=self.headers,
                           params={"session_id": self.session_id, "limit": 1})
        return int(r.json()["total"])

    async def server_received(self, http) -> int:
        r = await http.get(f"{self.url}{API}/live/{self.session_id}", headers=self.headers)
        return int(r.json()["stats"]["received_bytes"])


async def latency_run(url: str, headers: dict, athlete_id: int, chunks: list[tuple[float, bytes]],
                      first_chunk: dict[int, int], poll_s: float) -> tuple[LiveClient, list[float]]:
    """Send the chunks at their due times; returns the client and each chunk's send time (perf_counter).
    ``first_chunk``: throw index → the earliest chunk after which it can be complete (polling starts there)."""
    import httpx

    async with httpx.AsyncClient(timeout=60) as http:
        c = LiveClient(url, headers, athlete_id)
        await c.create(http)
        ws = await c.connect()
        reader = asyncio.ensure_future(c.reader(ws))
        sse = asyncio.ensure_future(c.sse(http))
        await asyncio.sleep(0.5)  # the event stream is open before the first byte
        by_chunk = {k: i for i, k in first_chunk.items()}
        sent_at: list[float] = []
        polls = []
        t0 = time.perf_counter()
        for k, (due, data) in enumerate(chunks):
            delay = t0 + due - time.perf_counter()
            if delay > 0:
                await asyncio.sleep(delay)
            sent_at.append(time.perf_counter())
            await ws.send(data)
            if k in by_chunk and poll_s > 0:
                polls.append(asyncio.ensure_future(c.poll_for(http, by_chunk[k], sent_at[-1] + 10.0, poll_s)))
        await asyncio.gather(*polls)
        deadline = time.perf_counter() + 10
        while time.perf_counter() < deadline and (len(c.ws_seen) < len(first_chunk) or
                                                   len(c.sse_seen) < len(first_chunk)):
            await asyncio.sleep(0.05)
        await ws.close()
        for t in (reader, sse):
            t.cancel()
        await asyncio.gather(reader, sse, return_exceptions=True)
        await http.post(f"{url}{API}/live/{c.session_id}/end", headers=headers)
        return c, sent_at


async def ingest_run(url: str, headers: dict, athlete_id: int, frames: list[bytes], n_throws: int) -> dict:
    """Send every frame as fast as the server takes it; time the acknowledgement and the stored throws."""
    import httpx

    async with httpx.AsyncClient(timeout=60) as http:
        c = LiveClient(url, headers, athlete_id)
        await c.create(http)
        ws = await c.connect()
        c.expect_bytes = sum(len(f) for f in frames)
        reader = asyncio.ensure_future(c.reader(ws))
        t0 = time.perf_counter()
        for f in frames:
            await ws.send(f)
        t_sent = time.perf_counter() - t0
        t_acked = t_throws = None
        deadline = time.perf_counter() + 600
        while time.perf_counter() < deadline and (t_acked is None or t_throws is None):
            if t_acked is None and (c.acked.is_set() or await c.server_received(http) >= c.expect_bytes):
                t_acked = time.perf_counter() - t0
            if t_throws is None and await c.stored_throws(http) >= n_throws:
                t_throws = time.perf_counter() - t0
            await asyncio.sleep(0.02)
        await ws.close()
        reader.cancel()
        await asyncio.gather(reader, return_exceptions=True)
        await http.post(f"{url}{API}/live/{c.session_id}/end", headers=headers)
        return {"sent": t_sent, "acked": t_acked, "throws": t_throws, "stored": await c.stored_throws(http)}


# ------------------------------------------------------------------------------------------------- main


def fmt_ms(x: float | None) -> str:
    return "   —   " if x is None else f"{x * 1000:7.1f}"


def main() -> None:
    import httpx

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="shorter sessions (smoke run)")
    ap.add_argument("--throws", type=int, default=None, help="throws in the latency session (default 4)")
    ap.add_argument("--minutes", type=float, default=None, help="length of the ingest session (default 3)")
    ap.add_argument("--poll-ms", type=float, default=20.0,
                    help="GET /throws polling period while a throw is due, ms (default 20; 0: do not poll)")
    args = ap.parse_args()
    n_lat = args.throws or (2 if args.quick else 4)
    minutes = args.minutes or (1.0 if args.quick else 3.0)
    n_ing = max(1, int(round((minutes * 60 - 20) / 9.0)))  # the simulator: ~20 s before, ~9 s per throw

    print(f"throwlab live bench — {os.cpu_count()} CPUs, Python {sys.version.split()[0]}")
    rec_a, athlete_a, data_a, ends_a, t_a = simulated_stream(n_lat, seed=0)
    chunks = real_rate_chunks(data_a, ends_a, t_a)
    assert b"".join(c for _, c in chunks) == data_a
    found_a, total_a = in_process([c for _, c in chunks], athlete_a)
    completes = {i: k for i, k, _ in found_a}
    feed_s = {i: dt for i, _, dt in found_a}
    earliest = {i: k for i, k, _ in in_process([c for _, c in chunks], athlete_a, check_every_s=CHUNK_S)[0]}
    dur_a = float(rec_a.upper_arm.t_s[-1])
    print(f"(a) session: {dur_a:.1f} s at 1 kHz, {len(data_a) / 1e6:.1f} MB, {len(chunks)} chunks of 5 ms; "
          f"in-process live analysis finds {len(found_a)} of {n_lat} throws ({total_a:.1f} s for the session)")

    rec_b, athlete_b, data_b, _, _ = simulated_stream(n_ing, seed=1)
    frames = frames_of(data_b, FRAME_BYTES)
    found_b, total_b = in_process(frames, athlete_b)
    parse_b = parser_only_s(frames)
    dur_b = float(rec_b.upper_arm.t_s[-1])
    n_inst = rec_b.upper_arm.n_samples
    print(f"(b) session: {dur_b:.0f} s at 1 kHz, {n_inst:,d} sample instants, {len(data_b) / 1e6:.1f} MB in "
          f"{len(frames)} frames; in-process: {len(found_b)} throws")

    with tempfile.TemporaryDirectory(prefix="throwlab-bench-live-") as tmp:
        root = Path(tmp)
        os.environ.update(THROWLAB_ADMIN_EMAIL=ADMIN[0], THROWLAB_ADMIN_PASSWORD=ADMIN[1])  # the first admin
        server = Server(root)
        with httpx.Client(timeout=120) as client:
            server.wait(client)
            try:
                headers = login(client, server.url, ADMIN)
                team = client.post(f"{server.url}{API}/teams", headers=headers, json={"name": "Live"}).json()["id"]
                aid = client.post(f"{server.url}{API}/athletes", headers=headers,
                                  json={"team_id": team, "name": "Live bench"}).json()["id"]
                lat, sent_at = asyncio.run(latency_run(server.url, headers, aid, chunks,
                                                       {i: min(k, earliest.get(i, k)) for i, k in completes.items()},
                                                       args.poll_ms / 1000))
                ing = asyncio.run(ingest_run(server.url, headers, aid, frames, len(found_b)))
            finally:
                server.stop()

    print()
    print("(a) latency: end of a throw's still detection → throw visible (1 kHz, real rate, 5 ms chunks)")
    print("    from the chunk after which the throw is complete (in-process LiveAnalyzer checking at every chunk):")
    print(f"    {'throw':>5} {'still over s':>12} {'websocket ms':>13} {'SSE ms':>8} {'GET /throws ms':>15} "
          f"{'feed ms':>8}  {'server settings: +ms  websocket ms':>34}")
    rows: dict[str, list[float]] = {"websocket": [], "SSE": [], "GET /throws": []}
    same: list[float] = []
    for i, k_default in sorted(completes.items()):
        k = earliest.get(i, k_default)
        t = sent_at[k] if k < len(sent_at) else None
        got = [None if t is None or i not in seen else seen[i] - t
               for seen in (lat.ws_seen, lat.sse_seen, lat.poll_seen)]
        for name, v in zip(rows, got):
            if v is not None:
                rows[name].append(v)
        ws_default = lat.ws_seen[i] - sent_at[k_default] if i in lat.ws_seen else None
        if ws_default is not None:
            same.append(ws_default)
        print(f"    {i:>5} {chunks[k][0]:12.3f} {fmt_ms(got[0]):>13} {fmt_ms(got[1]):>8} {fmt_ms(got[2]):>15} "
              f"{fmt_ms(feed_s[i]):>8}  {(k_default - k) * CHUNK_S * 1000:>+21.0f} {fmt_ms(ws_default):>12}")
    extra = sorted(set(lat.ws_seen) - set(completes))
    if extra:
        print(f"    the server also reported throw(s) {extra}, which the in-process run did not")
    base = statistics.median(feed_s.values()) if feed_s else float("nan")
    for name, v in rows.items():
        if not v:
            print(f"    {name:<12} not measured" + (" (--poll-ms 0)" if name == "GET /throws" else ""))
            continue
        med, worst = statistics.median(v), max(v)
        print(f"    {name:<12} median {med * 1000:6.1f} ms, worst {worst * 1000:6.1f} ms ({len(v)} of "
              f"{len(completes)} throws)  target ≤ {TARGET_LATENCY_S * 1000:.0f} ms "
              f"{'OK' if worst <= TARGET_LATENCY_S else 'OVER'}   median ÷ in-process feed {med / base:.1f}")
    if same:
        from throwlab.live.session import LiveSettings

        print(f"    server settings (LiveSettings(): a look every {LiveSettings().check_every_s:g} s of data, then a check "
              f"exactly when the after-still is long enough): the in-process run")
        print(f"    reports each throw '+ms' later; from that chunk the websocket shows it median "
              f"{statistics.median(same) * 1000:.1f} ms, worst {max(same) * 1000:.1f} ms")
        print("    (it can be negative: the server's checks need not fall on the in-process run's chunks)")
    print()
    print(f"(b) sustained ingest: {dur_b:.0f} s session sent as fast as the server takes it")
    if ing["acked"] is None:
        print("    the server did not acknowledge every byte within 10 minutes")
    else:
        rate = n_inst / ing["acked"]
        print(f"    all bytes sent {ing['sent']:.2f} s, acknowledged {ing['acked']:.2f} s → {rate:,.0f} samples/s "
              f"= {dur_b / ing['acked']:.1f} × real time")
    if ing["throws"] is None:
        print(f"    throws stored: {ing['stored']} of {len(found_b)} within 10 minutes")
    else:
        x = dur_b / ing["throws"]
        print(f"    all {len(found_b)} throws stored {ing['throws']:.2f} s → {n_inst / ing['throws']:,.0f} samples/s "
              f"= {x:.1f} × real time   target ≥ {TARGET_REALTIME_X:.0f} × {'OK' if x >= TARGET_REALTIME_X else 'OVER'}")
    print(f"    baseline LineParser in-process: {parse_b:.2f} s → {n_inst / parse_b:,.0f} samples/s "
          f"= {dur_b / parse_b:.0f} × real time")
    if ing["throws"] is not None:
        print(f"    server (throws stored) ÷ LineParser time = {ing['throws'] / parse_b:.1f}")
    print(f"    LineParser + LiveAnalyzer in-process: {total_b:.2f} s = {dur_b / total_b:.1f} × real time"
          + (f"; server ÷ this = {ing['throws'] / total_b:.2f}" if ing["throws"] is not None else ""))


if __name__ == "__main__":
    main()
