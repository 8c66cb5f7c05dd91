"""Output folders combviz may write, replace and clean up: never one it did not make, never a
file in it that combviz did not write.

Every folder combviz creates for results (a run, a comparison, a sweep, a can ring, an
optimization, a Monte Carlo, an attribution) holds a small JSON marker, ``.combviz-run``,
written first.  It says whose folder it is: the kind, the session (its resolved path and the
sha256 of its content), the name, and the files combviz wrote there (``files``).  A folder at
the target path is written into only when it carries the marker of the same kind; anything
else there is refused with an InputError before any work starts, and never moved or deleted.

A folder that belongs to another session (its marker names another session file) is refused
unless ``force``: the owner is the session file's resolved path, not its content (editing a
session and running it again is the normal case).  That also refuses two sessions whose names
give the same slug (``"my run"`` and ``"my_run"`` -> ``runs/my_run``).  A study folder's owner
is its study file (a sweep's, an optimization's, a Monte Carlo's; ``role`` "study file"), its
session file (a can ring's, a frequency sweep's) or its two session files in order (an
attribution's, ``role`` "session files", the path and sha256 as lists): :func:`claim_dir`
checks it and records it.  A marker naming no owner (older) is accepted.

A rerun replaces only the files the marker lists; a file or folder a user added is kept.  A
user's entry at a name the run is about to write (``summary.json``...) is refused before any
work, naming it; one met only at the commit (a figure's name) is kept and combviz's file is not
written there (said on stderr and in the marker's ``not_written``).

The files are assembled in a hidden folder inside the output folder
(``.combviz-partial-PID-XXXX``, its own marker written first) and moved into place one by one
(:class:`Stage`); summary.json is removed first and moved in last, so a folder with a
summary.json holds a complete set (or one whose summary lists what is ``missing``).  No
operation follows a symbolic link: a link in the folder is replaced itself (renamed over) or
removed, never written through.

Names read from files (a session's or a study's ``name``) become folder names under the output
root (``runs/``) only as safe slugs: an absolute path or a ``..`` is refused.

Debris of a killed run is a ``.combviz-partial-PID-XXXX`` folder inside the output folder
carrying combviz's marker of the same kind, made on this host by a process that is dead:
:func:`clean_debris` removes those, in the output folder only (never its parent), nothing else.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import shutil
import socket
import sys
import tempfile
import time
from pathlib import Path

from combviz.errors import InputError

MARKER = ".combviz-run"
OUTPUT_ROOT = Path("runs")
RRD_MAGIC = b"RRF2"  # the first bytes of a rerun .rrd stream (combviz.record.replay)

_SLUG_BAD = re.compile(r"[^A-Za-z0-9._+-]+")


# ----------------------------------------------------------------------------- names


def safe_name(name: str, *, file: str | Path | None = None, key: str = "name") -> str:
    """``name`` (from a file) as a folder name under the output root: characters other than
    letters, digits and ``._+-`` become ``_``; an absolute path, ``~`` or a ``..`` part is
    refused (a name must not point outside ``runs/``)."""
    raw = str(name)
    text = raw.strip()
    parts = re.split(r"[\\/]+", text)
    if not text:
        raise InputError("an empty name cannot name an output folder", file=_s(file), key=key,
                         value=raw, expected="a plain name like 'ms9e_baseline'")
    if os.path.isabs(text) or text.startswith(("~", "\\")) or ".." in parts or \
            re.match(r"^[A-Za-z]:", text):
        raise InputError("a name from a file must not be a path (it names a folder inside "
                         f"{OUTPUT_ROOT}/)", file=_s(file), key=key, value=raw,
                         expected="a plain name like 'ms9e_baseline'; give --out to write "
                                  "elsewhere")
    slug = _SLUG_BAD.sub("_", text).strip("._")[:120]
    if not slug:
        raise InputError("this name gives no usable folder name", file=_s(file), key=key,
                         value=raw, expected="a name with letters or digits")
    return slug


def default_dir(*names: str, file: str | Path | None = None, key: str = "name",
                fmt: str = "{}") -> Path:
    """``runs/<fmt filled with the slugs of names>``, e.g. ``default_dir(a, b,
    fmt="compare_{}_vs_{}")``."""
    return OUTPUT_ROOT / fmt.format(*(safe_name(n, file=file, key=key) for n in names))


def _s(file) -> str | None:
    return None if file is None else str(file)


# ----------------------------------------------------------------------------- marker


def _sha256(p: Path) -> str | None:
    """The sha256 of a regular file's content (None for anything else: a FIFO is not read)."""
    import hashlib

    try:
        if not p.is_file() or p.stat().st_size > 1 << 28:
            return None
        return hashlib.sha256(p.read_bytes()).hexdigest()
    except OSError:
        return None


def session_owner(path, name: str = "", *, role: str | None = None) -> dict:
    """The owner a marker records: {"path": the session file's resolved path, "sha256": of its
    content, "name": the session's name}.  ``role`` says what the file is when it is not a
    session (``"study file"``: a sweep's, an optimization's, a Monte Carlo's folder); the
    marker keeps it, the refusal says it."""
    p = Path(path).resolve()
    own = {"path": str(p), "sha256": _sha256(p), "name": str(name)}
    if role:
        own["role"] = role
    return own


def sessions_owner(paths, name: str = "") -> dict:
    """The owner of a folder made from several session files in this order (an attribution's
    A and B): their resolved paths and sha256s as lists."""
    ps = [Path(x).resolve() for x in paths]
    return {"path": [str(p) for p in ps], "sha256": [_sha256(p) for p in ps],
            "name": str(name), "role": "session files"}


def _owner_text(role, path) -> str:
    files = " and ".join(map(str, path)) if isinstance(path, list) else str(path)
    return f"{role or 'session'} {files}"


def marker_data(kind: str, *, owner: dict | None = None, files=None, **extra) -> dict:
    from combviz import __version__

    data = {"combviz": __version__, "kind": kind, "host": socket.gethostname(),
            "pid": os.getpid(), "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                              time.gmtime())}
    if owner is not None:
        data["session"] = {"path": owner.get("path"), "sha256": owner.get("sha256")}
        if owner.get("role"):
            data["session"]["role"] = owner["role"]
        data["name"] = owner.get("name", "")
    if files is not None:
        data["files"] = sorted(files)
    data.update(extra)
    return data


def write_marker(folder: Path, kind: str, **kw) -> None:
    from combviz.fileio import atomic_write_text

    atomic_write_text(Path(folder) / MARKER, json.dumps(marker_data(kind, **kw)) + "\n")


def read_marker(folder: Path) -> dict | None:
    """The marker of ``folder`` (None when it has none, or not a valid one)."""
    p = Path(folder) / MARKER
    try:
        if p.is_symlink() or not p.is_file() or p.stat().st_size > 1 << 20:
            return None
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) and "combviz" in data and "kind" in data else None


# ----------------------------------------------------------------------------- checks


def _os_error(exc: OSError, path: Path, key: str | None, what: str) -> InputError:
    where = exc.filename if exc.filename else path
    return InputError(f"cannot {what} {where}: {exc.strerror or exc}", key=key, value=str(path),
                      expected="a folder you can write")


def _check_parent(path: Path, key: str | None) -> None:
    """The nearest existing ancestor of ``path`` must be a folder combviz can write in."""
    anc = path.parent if str(path.parent) else Path(".")
    while not anc.exists() and anc != anc.parent:
        if anc.is_symlink():  # a dangling link
            break
        anc = anc.parent
    if anc.exists() and not anc.is_dir():
        raise InputError(f"{anc} is a file, not a folder", key=key, value=str(path),
                         expected="an output path whose parent folders are folders")
    if not anc.exists():
        raise InputError(f"{anc} does not exist", key=key, value=str(path),
                         expected="an output path combviz can create")
    if not os.access(anc, os.W_OK | os.X_OK):
        raise InputError(f"permission denied: cannot create anything in {anc}", key=key,
                         value=str(path), expected="an output folder you can write")
    _probe(anc, path, key)


def _probe(folder: Path, path: Path, key: str | None) -> None:
    """Create and at once remove an empty file in ``folder``: the one way to know it can be
    written (permissions say nothing to root, nor about read-only or special file systems)."""
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".combviz-probe-{os.getpid()}-", dir=folder)
    except OSError as exc:
        raise InputError(f"cannot write in {folder}: {exc.strerror or exc}", key=key,
                         value=str(path), expected="an output folder you can write") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(tmp)


def check_dir(path: str | Path, kind: str, *, key: str | None = "--out",
              owner: dict | None = None, force: bool = False, writes=(),
              file: str | Path | None = None) -> Path:
    """Refuse, before any work, an output folder combviz may not write: a file, a link, the
    current folder or one holding it, a folder without combviz's marker of this ``kind``
    (an empty folder is accepted: there is nothing to lose), a folder whose marker names
    another session than ``owner`` (unless ``force``), a folder holding a user's file or
    folder at one of the names ``writes`` (that the run would replace), or a path that cannot
    be created.  Writes nothing; returns the path normalized (write there)."""
    path = Path(os.path.normpath(path)) if str(path) else Path(path)  # runs/../x is x
    if str(path) in ("", ".") or path.name in ("", ".", ".."):
        raise InputError("the output must be a folder of its own, not the current folder or "
                         "a parent of it", key=key, value=str(path),
                         expected="a new folder name, e.g. runs/my_run")
    try:
        cwd = Path.cwd().resolve()
        res = path.resolve()
    except OSError as exc:
        raise _os_error(exc, path, key, "resolve") from None
    if res == cwd or res in cwd.parents:
        raise InputError("the output folder holds the current folder", key=key,
                         value=str(path), expected="a new folder name, e.g. runs/my_run")
    if path.is_symlink():
        raise InputError(f"{path} is a symbolic link", key=key, value=str(path),
                         expected="a folder combviz made, or a new path")
    if path.exists():
        if not path.is_dir():
            raise InputError(f"{path} exists and is not a folder (combviz does not replace "
                             "files it did not write)", key=key, value=str(path),
                             expected="a new path or a combviz output folder")
        mark = read_marker(path)
        if mark is None:
            try:
                empty = not any(path.iterdir())
            except OSError as exc:
                raise _os_error(exc, path, key, "read") from None
            if not empty:
                raise InputError(f"{path} exists and is not a combviz run folder (no {MARKER} "
                                 "marker): combviz never moves or deletes it", key=key,
                                 value=str(path), expected="a new path or a folder combviz "
                                                           "wrote")
        elif mark.get("kind") != kind:
            raise InputError(f"{path} is a combviz {mark.get('kind')} folder, not a {kind} "
                             "folder", key=key, value=str(path),
                             expected=f"a new path or a combviz {kind} folder")
        else:
            _check_owner(path, mark, owner, force, key, file)
            theirs = sorted(n for n in writes if (path / n).exists() or (path / n).is_symlink()
                            if n not in ours(mark, path, kind))
            if theirs:
                raise InputError(f"{path} holds {', '.join(theirs)} that combviz did not write "
                                 "(the marker does not list it): it is not replaced", key=key,
                                 file=_s(file), value=str(path),
                                 expected="move it away, or another --out")
        if not os.access(path, os.W_OK | os.X_OK):
            raise InputError(f"permission denied: cannot write in {path}", key=key,
                             value=str(path), expected="an output folder you can write")
        return path
    _check_parent(path, key)
    return path


def _check_owner(path: Path, mark: dict, owner: dict | None, force: bool,
                 key: str | None, file=None) -> None:
    """A folder whose marker names another session file than ``owner``'s is refused, naming
    its owner (``force``: accepted)."""
    sess = mark.get("session") if isinstance(mark.get("session"), dict) else {}
    theirs = sess.get("path")
    if owner is None or force or not theirs or theirs == owner.get("path"):
        return
    role = sess.get("role")
    if role:  # a study folder: its results would mix with another study's
        mine = owner.get("name")
        raise InputError(
            f"{path} is the output folder of {_owner_text(role, theirs)} (name "
            f"{mark.get('name')!r}), not of {_owner_text(owner.get('role'), owner.get('path'))}"
            + (f" (name {mine!r})" if mine else "")
            + ": two studies whose names give the same folder name, or one folder for two "
            "studies, would mix their results",
            key=key, value=str(path), file=_s(file),
            expected="another name or --out, or --force to write this study there")
    raise InputError(
        f"{path} is the output folder of session {theirs} (name {mark.get('name')!r}), not of "
        f"{owner.get('path')} (name {owner.get('name')!r}): two sessions whose names give the "
        "same folder name, or one folder for two sessions, would overwrite each other",
        key=key, value=str(path), file=_s(file),
        expected="another name or --out, or --force to replace that session's files there")


# the files combviz writes in a folder of each kind, for a marker written before issue 25
# (no "files" list): those present count as combviz's, anything else as the user's
KNOWN = {
    "run": ("summary.json", "contacts.csv", "timeseries.npz", "wear_maps.npz", "recording.rrd",
            "report.md", "report.html", "*.png"),
    "modes": ("modes.md", "modes.csv", "modes.png", "recording.rrd"),
    "compare": ("comparison.md", "comparison.csv", "report.md", "report.html", "*.png"),
}


def ours(mark: dict | None, folder: Path, kind: str) -> set[str]:
    """The names in ``folder`` that combviz wrote: the marker's ``files``; for an older
    marker without the list, the present entries named like the outputs of ``kind``."""
    import fnmatch

    if mark is None:
        return set()
    files = mark.get("files")
    if isinstance(files, list):
        return {str(f) for f in files if isinstance(f, str) and "/" not in f and f not in
                ("", ".", "..", MARKER)}
    pats = KNOWN.get(kind, ("*",))
    try:
        names = [p.name for p in Path(folder).iterdir()]
    except OSError:
        return set()
    return {n for n in names if not n.startswith(".") and any(fnmatch.fnmatch(n, p)
                                                              for p in pats)}


def claim_dir(path: str | Path, kind: str, *, key: str | None = "--out",
              owner: dict | None = None, force: bool = False,
              file: str | Path | None = None) -> Path:
    """Check ``path`` (:func:`check_dir`: a folder of another ``owner`` refused unless
    ``force``), create it and write the marker first: the folder a study writes into as its
    points arrive.  With ``owner`` the marker records it (rewritten when it named none, as an
    older marker, or another owner taken with ``force``, or the owner file's content changed)."""
    path = check_dir(path, kind, key=key, owner=owner, force=force, file=file)
    try:
        path.mkdir(parents=True, exist_ok=True)
        mark = read_marker(path)
        if mark is None:
            write_marker(path, kind, owner=owner)
        elif owner is not None and (mark.get("session") != marker_data(
                kind, owner=owner)["session"] or mark.get("name") != owner.get("name", "")):
            keep = {k: v for k, v in mark.items() if k in ("created_utc",)}
            write_marker(path, kind, owner=owner, **keep)
    except OSError as exc:
        raise _os_error(exc, path, key, "create") from None
    return path


@contextlib.contextmanager
def study_dir(path: str | Path, kind: str, *, key: str | None = "--out",
              owner: dict | None = None, force: bool = False,
              file: str | Path | None = None):
    """:func:`claim_dir` for the body of the block; a folder the block created is removed
    again when the block fails before any result was stored (a refused scheduler, a bad
    point), so a failure leaves nothing behind."""
    path = Path(path)
    existed = path.exists()
    claim_dir(path, kind, key=key, owner=owner, force=force, file=file)
    try:
        yield path
    except BaseException:
        if not existed:
            _remove_if_unused(path)
        raise


def _remove_if_unused(path: Path) -> None:
    names = {MARKER, "results.jsonl", "results.jsonl.lock"}
    try:
        kids = list(path.iterdir())
        if all(k.name in names and k.is_file() for k in kids) and not any(
                k.name == "results.jsonl" and k.stat().st_size for k in kids):
            shutil.rmtree(path)
    except OSError:
        pass


PARTIAL_PREFIX = ".combviz-partial-"


def _remove(p: Path) -> None:
    """Remove ``p`` without following a link: a link (or a file) is unlinked, a folder removed
    with what it holds (shutil.rmtree unlinks the links inside, never their targets)."""
    if p.is_symlink() or not p.is_dir():
        p.unlink(missing_ok=True)
    else:
        shutil.rmtree(p)


def _place(src: Path, dst: Path) -> None:
    """Rename ``src`` to ``dst``: a file or a link at ``dst`` is replaced itself (a rename never
    writes through a link), a folder there (combviz's) removed first."""
    if dst.is_symlink() or (dst.exists() and (src.is_dir() or dst.is_dir())):
        _remove(dst)
    os.replace(src, dst)


class Stage:
    """The files of an output folder, assembled inside it and moved into place.

    ``Stage(out_dir, kind, owner=...)`` creates ``out_dir`` when it is new (its marker, with
    no files, written first) and a hidden ``.combviz-partial-PID-XXXX`` folder inside it (its
    own marker first): write the files into :attr:`tmp`, then :meth:`commit` moves them into
    ``out_dir`` one by one (summary.json last) and rewrites the marker with the files combviz
    wrote there.  The first commit also removes the files an earlier combviz run wrote there
    that this one does not write (they would describe another run); a user's files are kept.
    :meth:`commit` may be called again with more files (an interrupted run writes its summary
    and time series first).  :meth:`close` removes the assembly folder; :meth:`abort` also the
    output folder when this stage created it and put nothing in it."""

    def __init__(self, out_dir: str | Path, kind: str, *, owner: dict | None = None,
                 say=None):
        self.out = Path(out_dir)
        self.kind = kind
        self.owner = owner
        self.say = say or (lambda s: print(s, file=sys.stderr))
        self.created = not (self.out.exists() or self.out.is_symlink())
        self.out.mkdir(parents=True, exist_ok=True)
        mark = read_marker(self.out)
        if mark is None:
            write_marker(self.out, kind, owner=owner, files=[])
        self.earlier = ours(mark, self.out, kind)  # what an earlier combviz run wrote here
        if owner is None and mark is not None and mark.get("session"):
            self.owner = {**mark["session"], "name": mark.get("name", "")}
        self.placed: set[str] = set()
        self.not_written: list[str] = []
        self.committed = False
        try:
            self.tmp = Path(tempfile.mkdtemp(prefix=f"{PARTIAL_PREFIX}{os.getpid()}-",
                                             dir=self.out))
            self.tmp.chmod(0o755)
            write_marker(self.tmp, kind, owner=owner, partial=True)
        except BaseException:
            if hasattr(self, "tmp"):
                shutil.rmtree(self.tmp, ignore_errors=True)
            self._remove_if_created()
            raise

    def _marker(self, files, **extra) -> None:
        write_marker(self.out, self.kind, owner=self.owner, files=files,
                     **{k: v for k, v in extra.items() if v})

    def commit(self, names=None, *, missing=()) -> list[str]:
        """Move ``names`` (default: every file in :attr:`tmp`) into the output folder; the
        marker lists the files combviz wrote there and ``missing`` (outputs not written yet).
        Returns the names put in place."""
        if names is None:
            names = sorted(p.name for p in self.tmp.iterdir()
                           if p.name != MARKER and not p.name.startswith("."))
        put = []
        for n in dict.fromkeys(names):
            if not (self.tmp / n).exists():
                continue
            dst = self.out / n
            if (dst.exists() or dst.is_symlink()) and n not in self.earlier | self.placed:
                self.not_written.append(n)  # a user's file: kept, ours not written
                self.say(f"combviz: kept {dst} (not written by combviz): this run's {n} is "
                         "not written there")
                continue
            put.append(n)
        stale = set() if self.committed else {n for n in self.earlier - set(put)}
        present = {n for n in self.earlier | self.placed if (self.out / n).exists()
                   or (self.out / n).is_symlink()}
        # the marker first lists every file of ours that may be there mid-commit
        self._marker(present | set(put), state="committing", missing=list(missing),
                     not_written=self.not_written)
        if "summary.json" in put:  # no summary.json mid-commit: a reader sees it incomplete
            with contextlib.suppress(FileNotFoundError):
                _remove(self.out / "summary.json")
        for n in sorted(stale):
            with contextlib.suppress(FileNotFoundError):
                _remove(self.out / n)
        for n in sorted(put, key=lambda n: n == "summary.json"):  # summary.json last
            _place(self.tmp / n, self.out / n)
        self.placed |= set(put)
        self.committed = True
        self._marker(self.placed, missing=list(missing), not_written=self.not_written)
        return put

    def close(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)

    def abort(self) -> None:
        """Remove the assembly folder; and the output folder when this stage created it and
        nothing was put in it."""
        self.close()
        if not self.placed:
            self._remove_if_created()

    def _remove_if_created(self) -> None:
        if not self.created:
            return
        try:
            kids = list(self.out.iterdir())
            if all(k.name == MARKER for k in kids):
                shutil.rmtree(self.out)
        except OSError:
            pass


_STAGES: dict[Path, Stage] = {}


def partial_dir(out_dir: Path, kind: str, *, owner: dict | None = None) -> Path:
    """A hidden folder inside ``out_dir`` to assemble its files in (``Stage.tmp``), its
    marker written first; :func:`commit_dir` puts them in place, :func:`abort_partial`
    gives up."""
    st = Stage(out_dir, kind, owner=owner)
    _STAGES[st.tmp] = st
    return st.tmp


def commit_dir(tmp: Path, out_dir: Path, kind: str) -> None:
    """Move the files assembled in ``tmp`` (:func:`partial_dir`) into ``out_dir``, replacing
    those an earlier combviz run wrote there and keeping anything else."""
    st = _STAGES.pop(Path(tmp))
    try:
        st.commit()
    finally:
        st.close()


def abort_partial(tmp: Path) -> None:
    """Give up a :func:`partial_dir`: it is removed (and its output folder if it made it)."""
    st = _STAGES.pop(Path(tmp), None)
    if st is not None:
        st.abort()
    else:
        shutil.rmtree(tmp, ignore_errors=True)


# ----------------------------------------------------------------------------- debris

_DEBRIS = re.compile(r"^\.combviz-partial-(?P<pid>\d+)-[A-Za-z0-9_]+$")


def pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie is dead
        return Path(f"/proc/{pid}/stat").read_text().split(")")[-1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def _size(p: Path) -> int:
    if p.is_file():
        return p.stat().st_size
    return sum(f.stat().st_size for f in p.rglob("*") if f.is_file() and not f.is_symlink())


def stale_debris(folder: Path, kind: str) -> list[Path]:
    """combviz's debris in the output folder ``folder`` itself: ``.combviz-partial-PID-*``
    folders (not links) whose marker is combviz's, of this ``kind``, made on this host by the
    process ``PID`` (the name's), which is dead."""
    folder = Path(folder)
    out: list[Path] = []
    if folder.is_symlink() or read_marker(folder) is None:
        return out  # not an output folder of combviz's: nothing in it is ours to judge
    try:
        entries = list(folder.iterdir()) if folder.is_dir() else []
    except OSError:
        return out
    host = socket.gethostname()
    for p in entries:
        m = _DEBRIS.match(p.name)
        if m is None or p.is_symlink() or not p.is_dir():
            continue
        mark = read_marker(p)
        pid = int(m.group("pid"))
        if mark is None or mark.get("kind") != kind or mark.get("host") != host or \
                mark.get("pid") != pid or not mark.get("partial") or pid_alive(pid):
            continue
        out.append(p)
    return out


def clean_debris(folder: Path, kind: str, *, say=None) -> list[Path]:
    """Remove :func:`stale_debris` of the output folder ``folder`` (never anything in its
    parent); one line on stderr says what was done.  Returns the paths removed."""
    done = []
    notes = []
    for p in stale_debris(folder, kind):
        try:
            mb = _size(p) / 1e6
            shutil.rmtree(p)
            notes.append(f"{p.name} ({mb:.1f} MB)")
            done.append(p)
        except OSError:
            continue
    if notes:
        msg = (f"combviz: cleaned up after an earlier killed run in {folder}: "
               + ", ".join(notes))
        (say or (lambda s: print(s, file=sys.stderr)))(msg)
    return done


# ----------------------------------------------------------------------------- files


def check_file(path: str | Path, *, key: str, ours: str) -> Path:
    """Refuse, before any work, an output file combviz may not write: a folder, or an existing
    file whose first line does not start with ``ours`` (the header combviz writes).  Returns
    the path normalized."""
    path = Path(os.path.normpath(path))
    if path.is_symlink():
        raise InputError(f"{path} is a symbolic link", key=key, value=str(path),
                         expected="a new file or one combviz wrote")
    if path.is_dir():
        raise InputError(f"{path} is a folder", key=key, value=str(path),
                         expected="a file name, e.g. sessions/my_calibrated.toml")
    if path.exists():
        try:
            with open(path, encoding="utf-8", errors="replace") as fh:
                first = fh.readline()
        except OSError as exc:
            raise _os_error(exc, path, key, "read") from None
        if not first.startswith(ours):
            raise InputError(f"{path} exists and was not written by combviz: it is not "
                             "replaced", key=key, value=str(path),
                             expected="a new file, or one combviz wrote")
        if not os.access(path.parent if str(path.parent) else ".", os.W_OK | os.X_OK):
            raise InputError(f"permission denied: cannot replace {path}", key=key,
                             value=str(path), expected="a file you can write")
        return path
    _check_parent(path, key)
    return path
