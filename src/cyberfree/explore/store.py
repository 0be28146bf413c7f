"""The sweep's store: ``DIR/designs.sqlite``, written only by the driver (docs/explore.md).

Tables: ``designs`` (one row per scored design, the documented columns), ``sets`` (the
sensor sets already stored: a finished task's rows and its marks commit in one
transaction, so a killed sweep loses at most the tasks in flight and never leaves half of
one), and ``run``
(key → JSON value: the sweep's identity, then the front's normalisation and hypervolume).

One process writes a store at a time: a writer holds an OS advisory lock (``flock``) on
``DIR/designs.sqlite.lock``, which names it (pid, host, start); a second writer is refused
in one line naming the first. The kernel drops the lock when its holder dies, so the file
a killed run leaves behind never blocks the next one.
"""

from __future__ import annotations

import datetime
import fcntl
import json
import os
import socket
import sqlite3
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from .space import DesignSpace

__all__ = ["Store", "StoreError", "STORE_FILE", "LOCK_FILE", "DESIGN_COLUMNS", "ROW_FIELDS",
           "store_rows"]

STORE_FILE = "designs.sqlite"
#: the writer's lock, beside the store (kept: removing a lock file races its next holder)
LOCK_FILE = f"{STORE_FILE}.lock"
_TMP_FILE = f".{STORE_FILE}.tmp"

#: the ``designs`` table: column → SQL type (the store's documented contract)
DESIGN_COLUMNS = {
    "id": "INTEGER PRIMARY KEY",
    "sensors": "TEXT NOT NULL",
    "actuators": "TEXT NOT NULL",
    "n_sensors": "INTEGER NOT NULL",
    "n_actuators": "INTEGER NOT NULL",
    "regions": "INTEGER NOT NULL",
    "entropy_nats": "REAL NOT NULL",
    "kl_nats": "REAL NOT NULL",
    "mean_cost": "REAL NOT NULL",
    "mean_cost_se": "REAL NOT NULL",
    "mean_final_distance": "REAL NOT NULL",
    "table_json": "TEXT NOT NULL",
    "on_front": "INTEGER NOT NULL DEFAULT 0",
    "gates": "INTEGER",
    "nor_gates": "INTEGER",  # NOR/NOT gates of the logic (NULL: not built, or an older store)
    "logic_depth": "INTEGER",  # NOR/NOT gates on its longest input → output path
    "hardware": "TEXT",
    "fresh_mean_cost": "REAL",
    "fresh_kl_nats": "REAL",
    "fresh_entropy_nats": "REAL",
    "fresh_mean_final_distance": "REAL",
    "worst_failure": "REAL",  # highest mean cost over single-actuator failures (when asked)
    "optimise_mean_cost": "REAL",  # optimised tables: J on the optimisation starts
    "optimise_kl_nats": "REAL",  # and KL there (NULL for projected tables)
    "memory_bits": "INTEGER NOT NULL DEFAULT 0",  # b of a Mealy design (part of its id)
    "flip_flops": "INTEGER",  # the state register's flip-flops, from yosys (when built)
}
#: the columns a scored design's row fills, in the order the scoring returns them
ROW_FIELDS = ("id", "sensors", "actuators", "n_sensors", "n_actuators", "regions",
              "entropy_nats", "kl_nats", "mean_cost", "mean_cost_se", "mean_final_distance",
              "table_json", "worst_failure", "optimise_mean_cost", "optimise_kl_nats",
              "memory_bits")


#: identity keys a store of an earlier version lacks, and the value it had
IDENTITY_DEFAULTS: dict[str, Any] = {"memory_bits": [0], "tables": "projected"}


class StoreError(ValueError):
    """A directory that is not this sweep's store (or not a store at all)."""


def _lock(directory: Path) -> int:
    """Take the writer's lock of the store in ``directory`` (a descriptor; closing it lets
    go) and record this process in it; :class:`StoreError` naming the holder if taken."""
    fd = os.open(directory / LOCK_FILE, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 256, 0).decode(errors="replace").strip() or "starting"
        os.close(fd)
        raise StoreError(f"--out {directory}: another cyberfree process ({holder}) is "
                         "writing this store; let it finish or stop it, then run the same "
                         "command to resume") from None
    since = datetime.datetime.now().astimezone().isoformat(timespec="seconds")
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"pid {os.getpid()} on {socket.gethostname()}, since {since}\n".encode(), 0)
    return fd


class Store:
    """A sweep's SQLite file. Open with :meth:`open`; one writer (the driver), which holds
    the store's lock until :meth:`close`."""

    def __init__(self, path: Path, conn: sqlite3.Connection, lock: int | None = None):
        self.path = path
        self.conn = conn
        self._lock = lock

    # -- opening ----------------------------------------------------------------------
    @classmethod
    def open(cls, directory: str | Path, identity: Mapping[str, Any] | None = None) -> Store:
        """Open (or create) the store in ``directory``.

        With ``identity``, a new store records it and an existing one must match it
        exactly (else :class:`StoreError` names the first difference, nothing touched).
        Without it the store must exist (reading an earlier sweep). With it this process
        becomes the store's one writer (its lock; :class:`StoreError` naming another writer).
        """
        directory = Path(directory)
        path = directory / STORE_FILE
        if directory.exists() and not directory.is_dir():
            raise StoreError(f"--out {directory}: exists and is not a directory")
        if identity is None:
            if not path.is_file():
                raise StoreError(f"{directory}: no {STORE_FILE} here (not an explore store)")
            return cls._open(path, None, None)
        cls._check_empty(directory)
        directory.mkdir(parents=True, exist_ok=True)
        lock = _lock(directory)
        try:
            if not path.is_file():
                cls._check_empty(directory)  # again, now that no other writer can change it
                return cls._create(path, identity, lock)
            return cls._open(path, identity, lock)
        except BaseException:
            os.close(lock)
            raise

    @staticmethod
    def _check_empty(directory: Path) -> None:
        """A directory that may become a store: none yet, or one holding only its own
        files (a lock, an unfinished creation)."""
        if (directory / STORE_FILE).is_file() or not directory.is_dir():
            return
        if any(p.name not in (LOCK_FILE, _TMP_FILE) for p in directory.iterdir()):
            raise StoreError(f"--out {directory}: holds files but no {STORE_FILE}; "
                             "give an empty or new directory")

    @classmethod
    def _open(cls, path: Path, identity: Mapping[str, Any] | None, lock: int | None
              ) -> Store:
        conn = sqlite3.connect(path, isolation_level=None)
        try:
            stored = dict(conn.execute("SELECT key, value FROM run").fetchall())
            conn.execute("SELECT id FROM designs LIMIT 1").fetchall()
        except sqlite3.DatabaseError:
            conn.close()
            raise StoreError(f"{path}: not a cyberfree explore store") from None
        if identity is not None:
            try:
                cls._check_identity(path, identity, stored)
            except StoreError:
                conn.close()
                raise
        have = {r[1] for r in conn.execute("PRAGMA table_info(designs)")}
        for col, kind in DESIGN_COLUMNS.items():  # a store of an earlier version
            if col not in have:
                conn.execute(f"ALTER TABLE designs ADD COLUMN {col} {kind}")
        return cls(path, conn, lock)

    @classmethod
    def _create(cls, path: Path, identity: Mapping[str, Any], lock: int) -> Store:
        tmp = path.with_name(_TMP_FILE)
        tmp.unlink(missing_ok=True)
        conn = sqlite3.connect(tmp, isolation_level=None)
        cols = ", ".join(f"{k} {v}" for k, v in DESIGN_COLUMNS.items())
        conn.execute("BEGIN")
        conn.execute(f"CREATE TABLE designs ({cols})")
        conn.execute("CREATE TABLE sets (sensor_mask INTEGER PRIMARY KEY, "
                     "designs INTEGER NOT NULL)")
        conn.execute("CREATE TABLE run (key TEXT PRIMARY KEY, value TEXT NOT NULL)")
        conn.executemany("INSERT INTO run VALUES (?, ?)",
                         [(k, json.dumps(v)) for k, v in identity.items()])
        conn.execute("INSERT INTO run VALUES ('identity', ?)", (json.dumps(list(identity)),))
        conn.execute("COMMIT")
        conn.close()
        tmp.replace(path)  # a store appears complete with its identity, or not at all
        return cls(path, sqlite3.connect(path, isolation_level=None), lock)

    @staticmethod
    def _check_identity(path: Path, identity: Mapping[str, Any], stored: Mapping[str, str]
                        ) -> None:
        keys = json.loads(stored.get("identity", "[]"))
        keys = [*keys, *(k for k in identity if k not in keys)]
        # the options a user names first (a memory axis, the table mode), then what follows
        first = [k for k in IDENTITY_DEFAULTS if k in keys]
        for key in [*first, *(k for k in keys if k not in first)]:
            old = json.loads(stored[key]) if key in stored else IDENTITY_DEFAULTS.get(key)
            new = identity.get(key, IDENTITY_DEFAULTS.get(key))
            if old != new:
                raise StoreError(f"{path.parent}: this store holds another sweep ({key}: stored "
                                 f"{json.dumps(old)}, asked {json.dumps(new)}); give another "
                                 "--out or the same options")

    # -- writing ----------------------------------------------------------------------
    def done_sets(self) -> set[int]:
        """Tasks whose designs are all stored: sensor masks, or in a store with a memory
        axis (sensor mask, bit count) keys (:meth:`DesignSpace.task_key`)."""
        return {r[0] for r in self.conn.execute("SELECT sensor_mask FROM sets")}

    def add_sets(self, counts: Mapping[int, int], rows: Sequence[tuple]) -> None:
        """Store finished sensor sets' design rows and their marks (sensor mask → designs),
        in one transaction."""
        marks = ", ".join("?" * len(ROW_FIELDS))
        conn = self.conn
        conn.execute("BEGIN IMMEDIATE")
        try:
            conn.executemany(f"INSERT INTO designs ({', '.join(ROW_FIELDS)}) "
                             f"VALUES ({marks})", rows)
            conn.executemany("INSERT INTO sets VALUES (?, ?)", list(counts.items()))
            conn.execute("COMMIT")
        except BaseException:
            _rollback(conn)
            raise

    def set_run(self, values: Mapping[str, Any]) -> None:
        """Record derived run values (front normalisation, hypervolume, …)."""
        self.conn.executemany("INSERT OR REPLACE INTO run VALUES (?, ?)",
                              [(k, json.dumps(v)) for k, v in values.items()])

    def set_columns(self, column_values: Mapping[str, Iterable[tuple]], *,
                    reset: Sequence[str] = ()) -> None:
        """In one transaction: reset columns to NULL/0, then set ``(value, id)`` pairs."""
        conn = self.conn
        conn.execute("BEGIN IMMEDIATE")
        try:
            for col in reset:
                conn.execute(f"UPDATE designs SET {col} = {'0' if col == 'on_front' else 'NULL'}")
            for col, pairs in column_values.items():
                conn.executemany(f"UPDATE designs SET {col} = ? WHERE id = ?", pairs)
            conn.execute("COMMIT")
        except BaseException:
            _rollback(conn)
            raise

    # -- reading ----------------------------------------------------------------------
    def run_values(self) -> dict[str, Any]:
        return {k: json.loads(v) for k, v in self.conn.execute("SELECT key, value FROM run")}

    def table_record(self) -> dict[str, Any]:
        """How the store's tables were made: ``tables`` (a store without the record holds
        projected ones) and, for optimised tables, the objective, weight and seeds."""
        run = self.run_values()
        keys = ("table_objective", "table_weight", "table_seed", "n_optimise",
                "seeds_optimise", "table_restarts", "table_exact_limit", "memory_bits")
        return {"tables": run.get("tables", IDENTITY_DEFAULTS["tables"]),
                **{k: run[k] for k in keys if k in run}}

    def count(self) -> int:
        return int(self.conn.execute("SELECT COUNT(*) FROM designs").fetchone()[0])

    def columns(self, names: Sequence[str], where: str = "") -> dict[str, np.ndarray]:
        """Columns of every design (ordered by id) as arrays."""
        rows = self.conn.execute(
            f"SELECT {', '.join(names)} FROM designs {where} ORDER BY id").fetchall()
        if not rows:
            return {n: np.zeros(0) for n in names}
        cols = list(zip(*rows, strict=True))
        return {n: np.asarray(c) for n, c in zip(names, cols, strict=True)}

    def design(self, design_id: int) -> dict[str, Any] | None:
        cur = self.conn.execute("SELECT * FROM designs WHERE id = ?", (design_id,))
        row = cur.fetchone()
        if row is None:
            return None
        return dict(zip([d[0] for d in cur.description], row, strict=True))

    def close(self) -> None:
        """Close the file and let go of the writer's lock."""
        self.conn.close()
        if self._lock is not None:
            os.close(self._lock)
            self._lock = None


def _rollback(conn: sqlite3.Connection) -> None:
    """Undo an unfinished transaction (an interrupt may land after its COMMIT, when there is
    none left to undo)."""
    if conn.in_transaction:
        conn.execute("ROLLBACK")


def store_rows(store: Store, space: DesignSpace, keys: Sequence[int], rows: Sequence[tuple]
               ) -> None:
    """Store a finished task: its sensor sets' rows and marks (task keys), in one
    transaction."""
    per_task = space.designs_per_task
    store.add_sets({int(m): per_task for m in keys}, rows)
