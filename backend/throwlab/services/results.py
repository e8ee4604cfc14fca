"""Storing a finished analysis: one transaction replaces a session's throws and results.

Called by the job runner inside ``queue.finish`` — the job is marked done in the same transaction, so a
reader sees either the old results or the new ones, never a mix, and a crash leaves the old ones. Raw files
are untouched.
"""

from __future__ import annotations

import json
from typing import Any

from throwlab.jobs.queue import Job
from throwlab.jobs.worker import AnalysisOutput
from throwlab.store.db import utc_now_iso

from .flags import apply_rules

THROW_COLUMNS = ("session_id", "athlete_id", "recorded_at", "idx", "start_s", "end_s", "release_s",
                 "peak_elbow_varus_torque_nm", "peak_shoulder_ir_torque_nm", "peak_ir_velocity_dps",
                 "peak_elbow_extension_dps", "peak_pronation_dps", "peak_elbow_force_n", "peak_forearm_speed_dps",
                 "arm_slot_deg", "quality", "analysis_version")
_INSERT_THROW = (f"INSERT INTO throws ({', '.join(THROW_COLUMNS)}) VALUES ({', '.join('?' * len(THROW_COLUMNS))}) "
                 f"RETURNING *")


def store_analysis(tx: Any, session_id: int, out: AnalysisOutput) -> list[Any]:
    """Replace session ``session_id``'s throws with ``out``'s (inside the caller's write transaction ``tx``);
    re-attach manual flags, evaluate the rules, fill the setup's alignment. Returns the new throw rows."""
    session = tx.execute("SELECT * FROM sessions WHERE id = ?", (session_id,)).fetchone()
    if session is None:  # deleted while analysing: nothing to store
        return []
    manual = tx.execute("SELECT f.id, t.idx, t.start_s FROM flags f JOIN throws t ON t.id = f.throw_id "
                        "WHERE t.session_id = ? AND f.source = 'manual'", (session_id,)).fetchall()
    tx.execute("DELETE FROM flags WHERE session_id = ? AND source = 'rule'", (session_id,))
    tx.execute("DELETE FROM throws WHERE session_id = ?", (session_id,))  # results cascade; manual flags → NULL
    new = []
    for th in out.throws:
        m = th.metrics
        values = {"session_id": session_id, "athlete_id": session["athlete_id"],
                  "recorded_at": session["recorded_at"], "analysis_version": out.version, **m}
        row = tx.execute(_INSERT_THROW, tuple(values[c] for c in THROW_COLUMNS)).fetchone()
        tx.execute("INSERT INTO throw_results (throw_id, encoding, result) VALUES (?, 'json+zlib', ?)",
                   (row["id"], th.result_z))
        new.append(row)
    by_idx = {r["idx"]: r for r in new}
    for f in manual:
        target = by_idx.get(f["idx"])
        if target is not None and abs(target["start_s"] - f["start_s"]) <= 1.0:
            tx.execute("UPDATE flags SET throw_id = ? WHERE id = ?", (target["id"], f["id"]))
    tx.execute("UPDATE sessions SET analysis_json = ?, analysis_version = ?, analysed_at = ? WHERE id = ?",
               (json.dumps(out.session, separators=(",", ":")), out.version, utc_now_iso(), session_id))
    if session["setup_id"] is not None and "alignment" in out.session:
        tx.execute("UPDATE sensor_setups SET alignment_json = ? WHERE id = ? AND alignment_json IS NULL",
                   (json.dumps(out.session["alignment"]), session["setup_id"]))
    apply_rules(tx, session, new)
    return new


def store_job_results(tx: Any, job: Job, out: AnalysisOutput) -> None:
    """The runner's ``store_results`` hook."""
    store_analysis(tx, job.session_id, out)
