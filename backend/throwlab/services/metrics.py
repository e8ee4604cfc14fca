"""Operational metrics in Prometheus' text exposition format (``GET /api/v1/metrics``, admin only), read from
the database at each scrape, so they survive restarts and need no state in the server process:

- ``throwlab_jobs{status}``: analysis jobs by status (gauge); ``throwlab_job_attempts_total``: runs started;
- ``throwlab_analysis_duration_seconds``: histogram of finished jobs' run time (started → finished);
- ``throwlab_upload_bytes``: histogram of sessions' total file size;
- ``throwlab_live_sessions``: live sessions whose stream is open; ``throwlab_sessions``, ``throwlab_throws``,
  ``throwlab_users``: totals; ``throwlab_info{version}``: 1.

Nothing personal is exported: no names, emails or ids.
"""

from __future__ import annotations

import sqlite3

import throwlab

DURATION_BUCKETS_S = (0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 60.0, 120.0, 300.0)
UPLOAD_BUCKETS_BYTES = (1e5, 1e6, 1e7, 5e7, 1e8, 5e8)
STATUSES = ("queued", "running", "done", "failed")


def _histogram(name: str, help_text: str, values: list[float], buckets: tuple[float, ...]) -> list[str]:
    out = [f"# HELP {name} {help_text}", f"# TYPE {name} histogram"]
    for b in buckets:
        out.append(f'{name}_bucket{{le="{b:g}"}} {sum(v <= b for v in values)}')
    out += [f'{name}_bucket{{le="+Inf"}} {len(values)}', f"{name}_sum {float(sum(values))!r}",
            f"{name}_count {len(values)}"]
    return out


def _gauge(name: str, help_text: str, value: float, kind: str = "gauge") -> list[str]:
    return [f"# HELP {name} {help_text}", f"# TYPE {name} {kind}", f"{name} {value:g}"]


def exposition(db: sqlite3.Connection) -> str:
    """The metrics text (Prometheus exposition format 0.0.4) from a read connection."""
    by_status = dict(db.execute("SELECT status, COUNT(*) FROM jobs GROUP BY status").fetchall())
    lines = ["# HELP throwlab_jobs Analysis jobs by status.", "# TYPE throwlab_jobs gauge"]
    lines += [f'throwlab_jobs{{status="{s}"}} {int(by_status.get(s, 0))}' for s in STATUSES]
    attempts = db.execute("SELECT COALESCE(SUM(attempts), 0) FROM jobs").fetchone()[0]
    lines += _gauge("throwlab_job_attempts_total", "Analysis runs started (a crash-interrupted run counts).",
                    attempts, "counter")
    durations = [float(r[0]) for r in db.execute(
        "SELECT (julianday(finished_at) - julianday(started_at)) * 86400.0 FROM jobs "
        "WHERE status = 'done' AND started_at IS NOT NULL AND finished_at IS NOT NULL") if r[0] is not None]
    lines += _histogram("throwlab_analysis_duration_seconds", "Run time of finished analysis jobs.",
                        [max(d, 0.0) for d in durations], DURATION_BUCKETS_S)
    sizes = [float(r[0]) for r in db.execute("SELECT SUM(size) FROM session_files GROUP BY session_id")]
    lines += _histogram("throwlab_upload_bytes", "Total size of each session's files.", sizes, UPLOAD_BUCKETS_BYTES)
    live = db.execute("SELECT COUNT(*) FROM live_streams WHERE ended_at IS NULL").fetchone()[0]
    lines += _gauge("throwlab_live_sessions", "Live sessions whose stream is open.", live)
    for table, what in (("sessions", "Sessions stored."), ("throws", "Throws stored."), ("users", "User accounts.")):
        lines += _gauge(f"throwlab_{table}", what, db.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0])
    lines += ["# HELP throwlab_info The server's version.", "# TYPE throwlab_info gauge",
              f'throwlab_info{{version="{throwlab.__version__}"}} 1']
    return "\n".join(lines) + "\n"
