"""A study's results on disk: an append-only JSON-lines file, one line per point, keyed by
the point's id.

Each record is one line written with a single ``write`` on a file opened for appending and
flushed to disk before the next, so a crash (or a killed process) leaves at most one torn last
line.  A point id already in the file is never written again: ``--resume`` skips those points
and a result that arrives twice (a task rerun after its worker died after finishing) is kept
once.  One process writes a store at a time (an exclusive lock).

What a rerun does with a results file already there (issue 25):

* without ``--resume`` or ``--fresh``, a file holding results is refused (InputError, exit 2,
  saying how many): nothing is deleted;
* ``--fresh`` moves the file aside first, to ``results.replaced-<UTC>.jsonl`` beside it (named
  on stderr, never deleted by combviz), and starts an empty one: an interrupted ``--fresh``
  loses none of the old results;
* ``--resume`` keeps every valid record, wherever it is in the file.  A line that is not one —
  not UTF-8, not JSON, cut short (a torn last line), or JSON that is not a result record of
  the shape combviz writes — is moved, byte for byte, to ``results.quarantine-<UTC>.jsonl``
  (written atomically before the results file is rewritten without it, also atomically), and
  one stderr line says how many and which.  A well-formed record whose id is no point of this
  study (an earlier version of the study file) stays in the file, unused.
* The results file and its lock are never followed through a symbolic link, nor opened when
  they are not regular files or have other hard links: refused (InputError).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import stat
import sys
import time
from pathlib import Path

from combviz.errors import InputError

FLAGS_HELP = ("--resume (keep them and run only the points not done) or --fresh (start over; "
              "the old file is kept aside as results.replaced-<UTC>.jsonl)")


# a results file larger than this is no study's (100,000 points of a few kB each): refused, not
# read into memory
MAX_RESULTS_BYTES = 2 * 10**9


def _stamp() -> str:
    return time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())


def _side_name(path: Path, what: str) -> Path:
    """A new file name beside ``path``: results.<what>-<UTC>[-k].jsonl."""
    stem = path.name[: -len(".jsonl")] if path.name.endswith(".jsonl") else path.name
    base = f"{stem}.{what}-{_stamp()}"
    for k in range(1000):
        cand = path.with_name(f"{base}{'' if k == 0 else f'-{k}'}.jsonl")
        if not os.path.lexists(cand):
            return cand
    raise InputError(f"too many {what} files beside {path}", file=str(path))


def _refuse_odd(path: Path, st: os.stat_result | None = None) -> None:
    """A results (or lock) file that is a link, not a regular file, or has other hard links is
    not written through: refused."""
    try:
        st = st or os.lstat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise InputError(f"cannot read it ({exc.strerror or exc})", file=str(path)) from None
    if stat.S_ISLNK(st.st_mode):
        raise InputError("is a symbolic link: combviz does not follow it out of the study "
                         "folder", file=str(path),
                         expected="a regular file combviz wrote (remove the link, or use a new "
                                  "--out)")
    if not stat.S_ISREG(st.st_mode):
        raise InputError("is not a regular file", file=str(path),
                         expected="a results file combviz wrote (or a new --out)")
    if st.st_nlink > 1:
        raise InputError(f"has {st.st_nlink - 1} other hard link(s): writing it would change a "
                         "file outside the study folder", file=str(path),
                         expected="a results file of its own (copy it, or use a new --out)")


def _open_nofollow(path: Path, flags: int, mode: int = 0o644) -> int:
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, mode)
    except OSError as exc:
        if os.path.islink(path):
            _refuse_odd(path)
        raise InputError(f"cannot open it ({exc.strerror or exc})", file=str(path)) from None
    try:
        _refuse_odd(path, os.fstat(fd))
        os.set_blocking(fd, True)
    except BaseException:
        os.close(fd)
        raise
    return fd


def count_lines(path: Path) -> int:
    """Lines of a (regular) file, a last one without an end of line included."""
    n = 0
    last = b"\n"
    with open(path, "rb") as fh:
        while chunk := fh.read(1 << 20):
            n += chunk.count(b"\n")
            last = chunk[-1:]
    return n + (last != b"\n")


def check_rerun(path: str | Path, *, resume: bool = False, fresh: bool = False) -> None:
    """Refuse, before any work, a study run that would lose the results at ``path``: a file
    holding results without ``--resume`` or ``--fresh``; both flags at once; a results file
    that is a link or not a regular file.  Writes nothing."""
    path = Path(path)
    if resume and fresh:
        raise InputError("--resume and --fresh exclude each other", key="--fresh",
                         expected="--resume to continue the results, or --fresh to start over")
    _refuse_odd(path)
    _refuse_odd(path.with_name(path.name + ".lock"))
    if resume or fresh or not path.exists():
        return
    try:
        n = count_lines(path) if path.stat().st_size else 0
    except OSError as exc:
        raise InputError(f"cannot read it ({exc.strerror or exc})", file=str(path)) from None
    if n:
        raise InputError(f"holds {n} result line{'' if n == 1 else 's'} of an earlier run of a "
                         "study: a rerun without --resume or --fresh would lose them",
                         file=str(path), key="--out", value=str(path.parent),
                         expected=FLAGS_HELP)


_GROUP_NUMBERS = ("lv_w", "load_n", "slip_velocity_m_s", "rubbing_velocity_m_s",
                  "wear_rate_mm3_per_h", "wear_depth_mm", "max_wear_depth_mm", "limit_mm",
                  "hours_to_limit", "life_h", "worn_through_at_h")
_COMPONENT_NUMBERS = ("hours_to_limit", "life_h", "wear_depth_mm", "limit_mm",
                      "worst_junction_wear_depth_mm", "worst_junction_hours_to_limit",
                      "part_size_mm", "worn_through_at_h", "hours_to_wear_through")


def _num(x) -> bool:
    return x is None or (isinstance(x, int | float) and not isinstance(x, bool))


def _text(x) -> bool:
    return x is None or isinstance(x, str)


def _table(x) -> bool:
    return x is None or isinstance(x, dict)


def _same_kind(x, like) -> bool:
    """``x`` of the kind of ``like`` (a job's own value of that field): a number, a text, a
    flag; None where the job's own may be None."""
    if x is None:
        return like is None or isinstance(like, str)
    if isinstance(like, bool):
        return isinstance(x, bool)
    if isinstance(like, int | float):
        return _num(x)
    if isinstance(like, str) or like is None:
        return isinstance(x, str)
    return True


def _is_record(rec, required: dict) -> bool:
    """The shape and the types combviz writes: {"id": str, "index": int, "params": {str:
    number}, the command's own fields (``required``: name -> a value of the kind it holds),
    "result": {...}} with every figure the tables and reports read a number (or None), every
    label a text: anything else would stop the tables later (exit 3)."""
    if not isinstance(rec, dict):
        return False
    pid, idx, params, res = (rec.get(k) for k in ("id", "index", "params", "result"))
    if not (isinstance(pid, str) and pid and isinstance(idx, int) and not isinstance(idx, bool)
            and isinstance(params, dict) and isinstance(res, dict)):
        return False
    if not all(v is not None and _num(v) for v in params.values()):
        return False
    if not all(k in rec and _same_kind(rec[k], like) for k, like in required.items()):
        return False
    if set(rec) - {"id", "index", "params", "result", *required}:  # a field combviz never writes
        return False
    if not (all(_num(res.get(k)) for k in ("inspection_interval_h", "wall_s", "cpu_s",
                                           "worker_pid"))
            and all(_text(res.get(k)) for k in ("error", "host", "depth_basis"))
            and all(_table(res.get(k)) for k in ("set_by", "steady", "verdict", "intervals"))):
        return False
    sb, st, v = res.get("set_by") or {}, res.get("steady") or {}, res.get("verdict") or {}
    if not (all(_text(sb.get(k)) for k in ("group", "component", "junction"))
            and st.get("steady") in (None, True, False) and _num(st.get("max_change"))
            and _text(v.get("line")) and v.get("valid") in (None, True, False)
            and all(v.get(k) is None or isinstance(v.get(k), list) for k in ("flags",
                                                                             "invalid"))):
        return False
    if not all(isinstance(f, dict) and isinstance(f.get("code"), str) and _text(f.get("where"))
               for f in v.get("flags") or ()):
        return False
    for key, numbers in (("groups", _GROUP_NUMBERS), ("components", _COMPONENT_NUMBERS)):
        tables = res.get(key)
        if tables is None:
            continue
        if not isinstance(tables, dict) or not all(
                isinstance(t, dict) and all(_num(t.get(q)) for q in numbers)
                for t in tables.values()):
            return False
    intervals = res.get("intervals") or {}
    return all(isinstance(t, dict) and _num(t.get("hours")) and _text(t.get("component"))
               for t in intervals.values())


def _parse(line: bytes, required: dict) -> tuple[dict | None, str]:
    try:
        text = line.decode("utf-8")
    except UnicodeDecodeError:
        return None, "not UTF-8"
    try:
        rec = json.loads(text)
    except (ValueError, RecursionError):
        return None, "not JSON"
    if not _is_record(rec, required):
        return None, "not a result record"
    return rec, ""


class ResultStore:
    """``records``: point id -> record ({"id", "index", "params", "result"}), in file order.

    ``resume``: keep the valid records of the file there (bad lines quarantined); ``fresh``:
    move an existing file aside and start empty; neither: a file holding results is refused.
    ``required``: fields every kept record must have besides those, each with a value of the
    kind it holds (a can's ``{"position": 1, "clock": "12:00"}``: a job's ``extra``)."""

    def __init__(self, path: str | Path, *, resume: bool = False, fresh: bool = False,
                 required: dict | None = None, say=None):
        self.path = Path(path)
        self.required = dict(required or {})
        self.say = say or (lambda s: print(s, file=sys.stderr))
        self.records: dict[str, dict] = {}
        self.duplicates = 0
        self.quarantined: Path | None = None
        self.replaced: Path | None = None
        self._fd = -1
        check_rerun(self.path, resume=resume, fresh=fresh)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        lock = self.path.with_name(self.path.name + ".lock")
        self._lock_fd = _open_nofollow(lock, os.O_WRONLY | os.O_CREAT)
        try:
            fcntl.flock(self._lock_fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._lock_fd)
            self._lock_fd = -1
            raise InputError("another study is writing to this results file", file=str(self.path),
                             expected="one study per output folder at a time") from None
        try:
            check_rerun(self.path, resume=resume, fresh=fresh)  # again, under the lock
            if resume:
                self._load()
            elif fresh:
                self._move_aside()
            else:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.path)  # an empty file: nothing to lose
            self._fd = _open_nofollow(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT)
        except BaseException:
            self.close()
            raise

    def _move_aside(self) -> None:
        try:
            st = os.lstat(self.path)
        except FileNotFoundError:
            return
        if st.st_size == 0:
            os.unlink(self.path)
            return
        n = count_lines(self.path)
        side = _side_name(self.path, "replaced")
        try:
            os.link(self.path, side)  # fails, rather than replaces, if the name is taken
            os.unlink(self.path)
        except FileExistsError:
            raise
        except OSError:  # a file system without hard links: the name is new (under the lock)
            os.rename(self.path, side)
        self.replaced = side
        self.say(f"combviz: --fresh: the earlier {n} result line{'' if n == 1 else 's'} of "
                 f"{self.path} are kept in {side}")

    def _load(self) -> None:
        if not os.path.lexists(self.path):
            return
        fd = _open_nofollow(self.path, os.O_RDONLY)
        with os.fdopen(fd, "rb") as fh:
            size = os.fstat(fh.fileno()).st_size
            if size > MAX_RESULTS_BYTES:
                raise InputError(f"is {size / 1e9:.1f} GB: too large for a study's results "
                                 "(not read)", file=str(self.path),
                                 expected=f"a results file of at most "
                                          f"{MAX_RESULTS_BYTES / 1e9:.0f} GB combviz wrote, or "
                                          "--fresh (it is kept aside)")
            data = fh.read()
        pieces = data.split(b"\n")
        torn = pieces[-1] != b""  # no end of line after the last one
        if not torn:
            pieces.pop()
        kept: list[bytes] = []
        bad: list[tuple[int, str]] = []
        bad_bytes: list[bytes] = []
        dirty = torn
        for i, line in enumerate(pieces, 1):
            last = i == len(pieces)
            if not line.strip():
                dirty = True  # an empty line holds nothing: dropped
                continue
            rec, why = _parse(line, self.required)
            if rec is None:
                if last and torn and why == "not JSON":
                    why = "cut short (no end of line)"
                bad.append((i, why))
                bad_bytes.append(line + (b"" if last and torn else b"\n"))
                continue
            kept.append(line + b"\n")
            if rec["id"] in self.records:
                self.duplicates += 1
            else:
                self.records[rec["id"]] = rec
        if bad:
            from combviz.fileio import atomic_write

            side = _side_name(self.path, "quarantine")
            atomic_write(side, lambda tmp: Path(tmp).write_bytes(b"".join(bad_bytes)))
            self.quarantined = side
            kinds: dict[str, list[int]] = {}
            for i, why in bad:
                kinds.setdefault(why, []).append(i)
            what = "; ".join(f"{why}: line{'' if len(ls) == 1 else 's'} "
                             + ", ".join(map(str, ls[:5])) + (" ..." if len(ls) > 5 else "")
                             for why, ls in kinds.items())
            self.say(f"combviz: --resume: {len(bad)} bad line{'' if len(bad) == 1 else 's'} of "
                     f"{self.path} moved to {side} ({what}); {len(self.records)} results kept")
        if bad or dirty:
            from combviz.fileio import atomic_write

            atomic_write(self.path, lambda tmp: Path(tmp).write_bytes(b"".join(kept)))

    def __contains__(self, point_id: str) -> bool:
        return point_id in self.records

    def __len__(self) -> int:
        return len(self.records)

    def add(self, record: dict) -> bool:
        """Append ``record`` unless its id is stored already; True if written."""
        pid = record["id"]
        if pid in self.records:
            self.duplicates += 1
            return False
        line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
        view = memoryview(line)
        while view:
            view = view[os.write(self._fd, view):]
        os.fsync(self._fd)
        self.records[pid] = record
        return True

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        if self._lock_fd >= 0:
            with contextlib.suppress(OSError):
                fcntl.flock(self._lock_fd, fcntl.LOCK_UN)
            os.close(self._lock_fd)
            self._lock_fd = -1

    def __enter__(self) -> ResultStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_records(path: str | Path) -> list[dict]:
    """Every record line of a results file, duplicates included (for checks and tests)."""
    out = []
    for line in Path(path).read_text(encoding="utf-8").splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return out
