"""A command's output folder: one owner at a time, and results that appear whole.

A command ``claim``s its --out before it writes anything there:

- A lock file (``LOCK``) names the holder: its pid, host, command and start. A second
  command on a held folder is refused in one line that names the holder. A lock whose
  process is gone (same host, no such pid) is taken over, with a note.
- A folder whose ``summary.json`` names another command holds that command's results:
  it is refused unless ``force``.

The command writes its files into a staging folder inside --out (``Claim.stage``).
``publish`` then moves each one into --out: ``summary.json``, a run's claim to be
finished, is removed first and written last, listing every file of the run with its
sha256. Ctrl-C during the publish is held until it ends. So a run stopped before it
publishes leaves the previous run's files as they were; a run killed during its
publish (milliseconds of renames) leaves a folder without ``summary.json``, where
nothing claims to be finished. A sweep's chunks live in --out/chunks, outside the
staging folder, and are kept either way.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import shutil
import signal
import socket
import time

LOCK = ".aerobull.lock"
STAGE = ".aerobull-staging"
SUMMARY = "summary.json"


class FolderInUse(ValueError):
    """The folder is held by another running command, or holds another command's results."""


@dataclasses.dataclass(frozen=True)
class Claim:
    """A held output folder: ``out`` (the user's --out) and ``stage`` (where the run writes)."""

    out: str
    command: str
    stage: str
    notes: tuple = ()
    created: bool = False  # the claim made ``out``: a run that publishes nothing removes it again


def _holder(path: str):
    """The lock's record, or None if it cannot be read (a lock cut short by a kill)."""
    try:
        with open(path) as f:
            rec = json.load(f)
        return rec if isinstance(rec, dict) and isinstance(rec.get("pid"), int) else None
    except (OSError, ValueError):
        return None


def _alive(rec: dict) -> bool:
    """Whether the lock's process may still run (on another host it cannot be told: yes)."""
    if rec.get("host") != socket.gethostname():
        return True
    try:
        os.kill(rec["pid"], 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


def _describe(rec: dict) -> str:
    return f"`aerobull {rec.get('command')}` (pid {rec.get('pid')} on {rec.get('host')}, since {rec.get('since')})"


def _lock(out: str, command: str) -> tuple:
    """Take the folder's lock; the notes to print (a stale lock taken over)."""
    path = os.path.join(out, LOCK)
    me = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
          "since": time.strftime("%Y-%m-%d %H:%M:%S")}
    notes = []
    for _ in range(3):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            rec = _holder(path)
            if rec is not None and _alive(rec):
                where = "" if rec.get("host") == me["host"] else f"; if it is gone, delete {path}"
                raise FolderInUse(f"{out} is in use by {_describe(rec)}: wait for it to end or give another "
                                  f"--out{where}") from None
            notes.append(f"note: {out} was locked by {_describe(rec) if rec else 'a run'} that is gone; "
                         f"taking the folder over")
            with contextlib.suppress(FileNotFoundError):
                os.remove(path)
            continue
        with os.fdopen(fd, "w") as f:
            json.dump(me, f)
        return tuple(notes)
    raise FolderInUse(f"{out}: could not take its lock {path}; another command keeps taking it")


def owner(out: str):
    """The command whose results ``out`` holds (its summary.json's ``command``), or None."""
    try:
        with open(os.path.join(out, SUMMARY)) as f:
            rec = json.load(f)
    except (OSError, ValueError):
        return None
    return rec.get("command") if isinstance(rec, dict) else None


def claim(out: str, command: str, force: bool = False) -> Claim:
    """Create ``out`` if needed and hold it for ``command`` (``FolderInUse``, ``ValueError``
    with one line). Call ``release`` when the command ends, after ``publish`` or not."""
    created = not os.path.exists(out)
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise ValueError(f"cannot write to output folder {out!r}: {e.strerror or e}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write to output folder {out!r}: permission denied")
    other = owner(out)
    if other is not None and other != command and not force:
        raise FolderInUse(f"{out} holds the results of `aerobull {other}`: give another --out, or --force to "
                          f"replace them")
    try:
        notes = _lock(out, command)
    except OSError as e:
        raise ValueError(f"cannot write to output folder {out!r}: {e.strerror or e}") from None
    stage = os.path.join(out, STAGE)
    shutil.rmtree(stage, ignore_errors=True)  # a dead run's: ours now, under the lock
    os.makedirs(stage)
    return Claim(out=out, command=command, stage=stage, notes=notes, created=created)


def release(c: Claim):
    """Drop the staging folder (what was not published) and the lock, if it is still ours."""
    shutil.rmtree(c.stage, ignore_errors=True)
    path = os.path.join(c.out, LOCK)
    rec = _holder(path)
    if rec is not None and rec.get("pid") == os.getpid() and rec.get("host") == socket.gethostname():
        with contextlib.suppress(FileNotFoundError):
            os.remove(path)
    if c.created:  # a refused or failed run leaves no folder it made (only an empty one goes)
        with contextlib.suppress(OSError):
            os.rmdir(c.out)


def sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@contextlib.contextmanager
def _sigint_held():
    """Ctrl-C inside the block is held and raised when it ends (the publish is never cut)."""
    got = []
    try:
        old = signal.signal(signal.SIGINT, lambda *a: got.append(1))
    except ValueError:  # not the main thread: nothing to hold
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)
        if got:
            raise KeyboardInterrupt


def staged_files(c: Claim) -> list:
    """The files the run wrote, relative to the staging folder, sorted (summary.json last)."""
    out = []
    for d, _, files in os.walk(c.stage):
        out += [os.path.relpath(os.path.join(d, f), c.stage) for f in files if not f.endswith(".tmp")]
    return sorted(out, key=lambda r: (r == SUMMARY, r))


def _listed(out: str) -> set:
    """The files the previous run in ``out`` listed in its summary (inside ``out`` only)."""
    try:
        with open(os.path.join(out, SUMMARY)) as f:
            rec = json.load(f)
        names = rec.get("sha256", {}) if isinstance(rec, dict) else {}
    except (OSError, ValueError):
        return set()
    root = os.path.realpath(out)
    return {r for r in names if isinstance(r, str)
            and os.path.realpath(os.path.join(out, r)).startswith(root + os.sep)}


def publish(c: Claim) -> list:
    """Move the run's files into ``out``, summary.json last, with the command and every file's
    sha256 added to it. Returns the files moved."""
    files = staged_files(c)
    spath = os.path.join(c.stage, SUMMARY)
    summary = {}
    if os.path.exists(spath):
        with open(spath) as f:
            summary = json.load(f)
    summary["command"] = c.command
    summary["sha256"] = {r: sha256(os.path.join(c.stage, r)) for r in files if r != SUMMARY}
    tmp = spath + ".tmp"
    with open(tmp, "w") as f:
        json.dump(summary, f, indent=2, sort_keys=True)
        f.write("\n")
    os.replace(tmp, spath)
    files = [r for r in files if r != SUMMARY] + [SUMMARY]
    old = _listed(c.out)
    with _sigint_held():
        with contextlib.suppress(FileNotFoundError):
            os.remove(os.path.join(c.out, SUMMARY))  # from here on, nothing claims to be finished
        for r in old - set(files):  # the previous run's files that this run does not replace
            with contextlib.suppress(FileNotFoundError):
                os.remove(os.path.join(c.out, r))
        for r in files:
            dst = os.path.join(c.out, r)
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            os.replace(os.path.join(c.stage, r), dst)
    return files


def check_whole(out: str) -> dict:
    """The summary of the finished run in ``out``, after checking every file it lists against
    its sha256 (``ValueError`` naming the first that is missing or differs)."""
    try:
        with open(os.path.join(out, SUMMARY)) as f:
            summary = json.load(f)
    except (OSError, ValueError):
        raise ValueError(f"{out} holds no finished run (no readable {SUMMARY})") from None
    for r, digest in summary.get("sha256", {}).items():
        p = os.path.join(out, r)
        if not os.path.exists(p) or sha256(p) != digest:
            raise ValueError(f"{p} is not the file its run wrote (missing or changed)")
    return summary
