"""The durable job store: SQLite in WAL mode holding jobs, tasks (with leases) and results.

Every state change is one short ``BEGIN IMMEDIATE`` transaction, so several worker processes,
a Ray driver and an HTTP service can share one file. Nothing lives only in memory: a process
killed with -9 loses at most the rollouts it was running, whose leases then expire and are
claimed again. A result is written at most once per task (primary key + state check).

Task states: ``queued`` -> ``leased`` (a worker holds it until ``lease_expires``, wall-clock
seconds since the epoch) -> ``done`` | ``failed`` | ``cancelled``; a failed attempt with
attempts left, or an expired lease, makes the task claimable again.
"""

from __future__ import annotations

import json
import sqlite3
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from twin.batch.errors import JobConflict, JobNotFound, StoreError
from twin.batch.records import ClaimedTask, JobInfo, JobStatus
from twin.batch.spec import JobSpec, TaskSpec, canonical_json

__all__ = ["ClaimedTask", "JobInfo", "JobStatus", "JobStore"]

SCHEMA_VERSION = "1"
_SCHEMA = """
CREATE TABLE IF NOT EXISTS meta(key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE IF NOT EXISTS jobs(
  id TEXT PRIMARY KEY, idempotency_key TEXT UNIQUE, fingerprint TEXT NOT NULL,
  spec TEXT NOT NULL, total INTEGER NOT NULL, created REAL NOT NULL, started REAL,
  finished REAL, cancelled INTEGER NOT NULL DEFAULT 0);
CREATE TABLE IF NOT EXISTS tasks(
  job_id TEXT NOT NULL, task_id TEXT NOT NULL, ord INTEGER NOT NULL, seed INTEGER NOT NULL,
  strategy TEXT NOT NULL, particles INTEGER NOT NULL, params TEXT NOT NULL,
  param_index INTEGER NOT NULL, state TEXT NOT NULL DEFAULT 'queued',
  attempts INTEGER NOT NULL DEFAULT 0, lease_owner TEXT, lease_expires REAL, error TEXT,
  PRIMARY KEY(job_id, task_id));
CREATE INDEX IF NOT EXISTS tasks_by_state ON tasks(state, job_id, ord);
CREATE TABLE IF NOT EXISTS results(
  job_id TEXT NOT NULL, task_id TEXT NOT NULL, row TEXT NOT NULL, attempt INTEGER NOT NULL,
  finished REAL NOT NULL, PRIMARY KEY(job_id, task_id));
CREATE TABLE IF NOT EXISTS owners(job_id TEXT PRIMARY KEY, client TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS owners_by_client ON owners(client);
"""
_OPEN = ("queued", "leased")


class JobStore:
    """SQLite job/task/result tables. One short-lived connection per operation (thread-safe).

    Args:
        path: database file (created with its parent folder if missing).
        busy_timeout_s: how long a writer waits for the lock before failing.
    """

    def __init__(self, path: str | Path, busy_timeout_s: float = 60.0) -> None:
        self.path = Path(path)
        self.busy_timeout_s = busy_timeout_s
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            db = sqlite3.connect(self.path, timeout=busy_timeout_s, isolation_level=None)
            try:
                db.execute("PRAGMA journal_mode=WAL")
                db.executescript(_SCHEMA)  # IF NOT EXISTS: safe when several processes open it
                db.execute(
                    "INSERT OR IGNORE INTO meta VALUES('schema_version', ?)", (SCHEMA_VERSION,)
                )
                (version,) = db.execute(
                    "SELECT value FROM meta WHERE key='schema_version'"
                ).fetchone()
            finally:
                db.close()
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"cannot open job store {self.path}: {exc}") from exc
        if version != SCHEMA_VERSION:
            raise StoreError(f"job store {self.path} has schema {version}, need {SCHEMA_VERSION}")

    @contextmanager
    def _tx(self, write: bool = True) -> Iterator[sqlite3.Connection]:
        db = sqlite3.connect(self.path, timeout=self.busy_timeout_s, isolation_level=None)
        try:
            db.execute("PRAGMA synchronous=NORMAL")
            db.execute("BEGIN IMMEDIATE" if write else "BEGIN")
            try:
                yield db
            except BaseException:
                db.execute("ROLLBACK")
                raise
            db.execute("COMMIT")
        finally:
            db.close()

    # ---- jobs -------------------------------------------------------------------------
    def create_job(self, job_id: str, spec: JobSpec, tasks: list[TaskSpec]) -> tuple[str, bool]:
        """Insert a job and its tasks unless the id or idempotency key exists.

        Returns:
            ``(job_id, created)``: the existing job's id and False when it was already there.

        Raises:
            JobConflict: the id or key belongs to a job with a different specification.
        """
        fp = spec.fingerprint()
        with self._tx() as db:
            for col, val in (("id", spec.job_id), ("idempotency_key", spec.idempotency_key)):
                if val is None:
                    continue
                row = db.execute(f"SELECT id, fingerprint FROM jobs WHERE {col}=?", (val,))
                found = row.fetchone()
                if found is not None:
                    if found[1] != fp:
                        raise JobConflict(
                            f"{col} {val!r} is already used by job {found[0]!r} with a "
                            "different specification"
                        )
                    return found[0], False
            db.execute(
                "INSERT INTO jobs(id, idempotency_key, fingerprint, spec, total, created) "
                "VALUES(?,?,?,?,?,?)",
                (
                    job_id,
                    spec.idempotency_key,
                    fp,
                    canonical_json(spec.to_dict()),
                    len(tasks),
                    time.time(),
                ),
            )
            db.executemany(
                "INSERT INTO tasks(job_id, task_id, ord, seed, strategy, particles, params, "
                "param_index) VALUES(?,?,?,?,?,?,?,?)",
                [
                    (
                        job_id,
                        t.task_id,
                        t.ord,
                        t.seed,
                        t.strategy,
                        t.particles,
                        canonical_json(t.params),
                        t.param_index,
                    )
                    for t in tasks
                ],
            )
        return job_id, True

    def job_row(self, job_id: str) -> dict[str, Any]:
        """The job's stored fields (``spec`` decoded). Raises :class:`JobNotFound`."""
        with self._tx(write=False) as db:
            db.row_factory = sqlite3.Row
            row = db.execute("SELECT * FROM jobs WHERE id=?", (job_id,)).fetchone()
        if row is None:
            raise JobNotFound(f"no evaluation job with id {job_id!r}")
        out = dict(row)
        out["spec"] = json.loads(out["spec"])
        return out

    def job_ids(self) -> list[str]:
        """Every job id, oldest first."""
        with self._tx(write=False) as db:
            return [r[0] for r in db.execute("SELECT id FROM jobs ORDER BY rowid")]

    def counts(self, job_id: str) -> dict[str, int]:
        """Tasks per state, plus ``retried`` (attempts beyond the first, over all tasks)."""
        with self._tx(write=False) as db:
            rows = db.execute(
                "SELECT state, COUNT(*), SUM(MAX(attempts - 1, 0)) FROM tasks WHERE job_id=? "
                "GROUP BY state",
                (job_id,),
            ).fetchall()
        out = {s: 0 for s in ("queued", "leased", "done", "failed", "cancelled")}
        retried = 0
        for state, n, r in rows:
            out[state] = n
            retried += r or 0
        out["retried"] = retried
        return out

    def cancel(self, job_id: str) -> None:
        """Cancel the job's open tasks; finished results stay. Raises :class:`JobNotFound`."""
        now = time.time()
        with self._tx() as db:
            if db.execute("SELECT 1 FROM jobs WHERE id=?", (job_id,)).fetchone() is None:
                raise JobNotFound(f"no evaluation job with id {job_id!r}")
            cur = db.execute(
                "UPDATE tasks SET state='cancelled', lease_owner=NULL WHERE job_id=? AND "
                "state IN ('queued','leased')",
                (job_id,),
            )
            if cur.rowcount:
                db.execute(
                    "UPDATE jobs SET cancelled=1, finished=COALESCE(finished, ?) WHERE id=?",
                    (now, job_id),
                )

    # ---- owners (the service's per-client quota) ---------------------------------------
    def set_owner(self, job_id: str, client: str) -> None:
        """Record which client submitted the job (the first owner stays)."""
        with self._tx() as db:
            db.execute("INSERT OR IGNORE INTO owners VALUES(?, ?)", (job_id, client))

    def open_jobs_of(self, client: str) -> list[str]:
        """The client's jobs that have not finished, oldest first."""
        with self._tx(write=False) as db:
            rows = db.execute(
                "SELECT j.id FROM owners o JOIN jobs j ON j.id=o.job_id WHERE o.client=? AND "
                "j.finished IS NULL ORDER BY j.rowid",
                (client,),
            ).fetchall()
        return [r[0] for r in rows]

    def owns_key(self, client: str, idempotency_key: str) -> bool:
        """Whether one of the client's jobs (finished or not) was created with the key."""
        with self._tx(write=False) as db:
            row = db.execute(
                "SELECT 1 FROM owners o JOIN jobs j ON j.id=o.job_id WHERE o.client=? AND "
                "j.idempotency_key=?",
                (client, idempotency_key),
            ).fetchone()
        return row is not None

    # ---- leases -----------------------------------------------------------------------
    def claim(
        self, owner: str, lease_s: float, max_attempts: int, job_id: str | None = None
    ) -> ClaimedTask | None:
        """Lease the next claimable task (oldest job first), or None when there is none.

        Expired leases whose task has used all ``max_attempts`` become ``failed`` here.
        """
        now = time.time()
        only = "AND t.job_id=?" if job_id is not None else ""
        args: tuple[Any, ...] = (now,) + ((job_id,) if job_id is not None else ())
        with self._tx() as db:
            expired = db.execute(
                "SELECT job_id, task_id, attempts FROM tasks WHERE state='leased' AND "
                "lease_expires < ? AND attempts >= ?",
                (now, max_attempts),
            ).fetchall()
            for jid, tid, att in expired:
                db.execute(
                    "UPDATE tasks SET state='failed', lease_owner=NULL, error=? "
                    "WHERE job_id=? AND task_id=?",
                    (
                        f"worker lost during attempt {att} of {max_attempts} (lease expired: the "
                        "process died or hung)",
                        jid,
                        tid,
                    ),
                )
                self._mark_finished(db, jid, now)
            row = db.execute(
                "SELECT t.job_id, t.task_id, t.ord, t.seed, t.strategy, t.particles, t.params, "
                "t.param_index, t.attempts, j.spec FROM tasks t JOIN jobs j ON j.id = t.job_id "
                "WHERE (t.state='queued' OR (t.state='leased' AND t.lease_expires < ?)) "
                f"{only} ORDER BY j.rowid, t.ord LIMIT 1",
                args,
            ).fetchone()
            if row is None:
                return None
            jid, tid, ord_, seed, strategy, particles, params, pidx, attempts, spec = row
            db.execute(
                "UPDATE tasks SET state='leased', attempts=attempts+1, lease_owner=?, "
                "lease_expires=? WHERE job_id=? AND task_id=?",
                (owner, now + lease_s, jid, tid),
            )
            db.execute("UPDATE jobs SET started=COALESCE(started, ?) WHERE id=?", (now, jid))
        task = TaskSpec(tid, ord_, seed, strategy, particles, json.loads(params), pidx)
        return ClaimedTask(jid, task, attempts + 1, json.loads(spec)["task"])

    def heartbeat(self, owner: str, job_id: str, task_id: str, lease_s: float) -> bool:
        """Extend ``owner``'s lease; False when the lease was lost or the task cancelled."""
        with self._tx() as db:
            cur = db.execute(
                "UPDATE tasks SET lease_expires=? WHERE job_id=? AND task_id=? AND "
                "state='leased' AND lease_owner=?",
                (time.time() + lease_s, job_id, task_id, owner),
            )
            return cur.rowcount == 1

    def complete(self, job_id: str, task_id: str, row: dict[str, Any], attempt: int) -> bool:
        """Store a task's result once. False (nothing written) when it is done or cancelled."""
        text = json.dumps(row, allow_nan=False, sort_keys=True)
        now = time.time()
        with self._tx() as db:
            state = db.execute(
                "SELECT state FROM tasks WHERE job_id=? AND task_id=?", (job_id, task_id)
            ).fetchone()
            if state is None or state[0] in ("done", "cancelled"):
                return False
            db.execute(
                "INSERT INTO results VALUES(?,?,?,?,?)", (job_id, task_id, text, attempt, now)
            )
            db.execute(
                "UPDATE tasks SET state='done', lease_owner=NULL, error=NULL WHERE job_id=? AND "
                "task_id=?",
                (job_id, task_id),
            )
            self._mark_finished(db, job_id, now)
        return True

    def fail(
        self, owner: str, job_id: str, task_id: str, error: str, max_attempts: int
    ) -> str | None:
        """Record a failed attempt: the task is queued again, or ``failed`` after the last one.

        Returns:
            The new state, or None when ``owner`` no longer holds the lease.
        """
        now = time.time()
        with self._tx() as db:
            row = db.execute(
                "SELECT attempts FROM tasks WHERE job_id=? AND task_id=? AND state='leased' "
                "AND lease_owner=?",
                (job_id, task_id, owner),
            ).fetchone()
            if row is None:
                return None
            state = "failed" if row[0] >= max_attempts else "queued"
            db.execute(
                "UPDATE tasks SET state=?, lease_owner=NULL, lease_expires=NULL, error=? "
                "WHERE job_id=? AND task_id=?",
                (state, error[-4000:], job_id, task_id),
            )
            self._mark_finished(db, job_id, now)
        return state

    @staticmethod
    def _mark_finished(db: sqlite3.Connection, job_id: str, now: float) -> None:
        db.execute(
            "UPDATE jobs SET finished=? WHERE id=? AND finished IS NULL AND NOT EXISTS("
            "SELECT 1 FROM tasks WHERE job_id=? AND state IN ('queued','leased'))",
            (now, job_id, job_id),
        )

    # ---- results ----------------------------------------------------------------------
    def result_rows(self, job_id: str) -> list[dict[str, Any]]:
        """Finished rows in task order."""
        with self._tx(write=False) as db:
            rows = db.execute(
                "SELECT r.row FROM results r JOIN tasks t ON t.job_id=r.job_id AND "
                "t.task_id=r.task_id WHERE r.job_id=? ORDER BY t.ord",
                (job_id,),
            ).fetchall()
        return [json.loads(r[0]) for r in rows]

    def failures(self, job_id: str) -> list[dict[str, Any]]:
        """Failed tasks with their last error, in task order."""
        with self._tx(write=False) as db:
            rows = db.execute(
                "SELECT task_id, seed, strategy, particles, params, attempts, error FROM tasks "
                "WHERE job_id=? AND state='failed' ORDER BY ord",
                (job_id,),
            ).fetchall()
        keys = ("task_id", "seed", "strategy", "particles", "params", "attempts", "error")
        out = [dict(zip(keys, r, strict=True)) for r in rows]
        for f in out:
            f["params"] = json.loads(f["params"])
        return out

    def metrics(self) -> dict[str, int]:
        """Counters over the whole store for ``/metrics``."""
        with self._tx(write=False) as db:
            (done,) = db.execute("SELECT COUNT(*) FROM results").fetchone()
            failed, retried, running, queued = db.execute(
                "SELECT COALESCE(SUM(state='failed'),0), COALESCE(SUM(MAX(attempts-1,0)),0), "
                "COALESCE(SUM(state='leased'),0), COALESCE(SUM(state='queued'),0) FROM tasks"
            ).fetchone()
            (jobs,) = db.execute("SELECT COUNT(*) FROM jobs").fetchone()
        return {
            "rollouts_done": done,
            "rollouts_failed": failed,
            "rollouts_retried": retried,
            "rollouts_running": running,
            "rollouts_queued": queued,
            "jobs": jobs,
        }
