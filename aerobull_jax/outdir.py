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
import fcntl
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
    fd: int = -1  # the lock's file descriptor (the kernel's lock lives as long as it is open)
    created: bool = False  # the claim made ``out``: a run that publishes nothing removes it again


def _holder(fd: int):
    """The lock's record (what its holder wrote), or None if there is none yet or it is unreadable."""
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        rec = json.loads(os.read(fd, 4096).decode() or "null")
    except (OSError, ValueError, UnicodeDecodeError):
        return None
    return rec if isinstance(rec, dict) else None


def _describe(rec) -> str:
    if not rec:
        return "another aerobull command (starting)"
    return f"`aerobull {rec.get('command')}` (pid {rec.get('pid')} on {rec.get('host')}, since {rec.get('since')})"


def _lock(out: str, command: str) -> tuple:
    """Take the folder's lock: (its file descriptor, the notes to print).

    The lock is the kernel's (``flock`` on ``LOCK``), so it ends with its process, however that
    ends: no pid can be reused to fake a live holder, and no two runs can both take a lock that
    a dead run left. The file names the holder, for the message a second command prints.
    """
    path = os.path.join(out, LOCK)
    if os.path.isdir(path) and not os.path.islink(path):
        raise FolderInUse(f"{path} is a folder, not a lock file: remove it")
    for _ in range(5):
        try:
            fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise ValueError(f"cannot write to output folder {out!r}: its lock {LOCK}: {e.strerror or e}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            rec = _holder(fd)
            os.close(fd)
            raise FolderInUse(f"{out} is in use by {_describe(rec)}: wait for it to end or give another --out "
                              f"(its lock: {path})") from None
        # the file may have been removed by the holder that just released it: lock the one on disk
        try:
            same = os.stat(path).st_ino == os.fstat(fd).st_ino
        except FileNotFoundError:
            same = False
        if not same:
            os.close(fd)
            continue
        old = _holder(fd)
        notes = () if not old else (f"note: {out} was left locked by {_describe(old)}, which ended without "
                                    f"releasing it; taking the folder over",)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "command": command,
              "since": time.strftime("%Y-%m-%d %H:%M:%S")}
        os.ftruncate(fd, 0)
        os.lseek(fd, 0, os.SEEK_SET)
        os.write(fd, json.dumps(me).encode())
        return fd, notes
    raise FolderInUse(f"{out}: could not take its lock {path}; other commands keep taking it")


def _summary(out: str):
    """``out``'s summary.json as a dict, or None (missing, unreadable, not JSON, not an object)."""
    try:
        with open(os.path.join(out, SUMMARY)) as f:
            rec = json.load(f)
    except (OSError, ValueError):
        return None
    return rec if isinstance(rec, dict) else None


def owner(out: str):
    """The command whose results ``out`` holds (its summary.json's ``command``), or None."""
    return (_summary(out) or {}).get("command")


def _check_owner(folder: str, command: str, force: bool, what: str = ""):
    """``folder`` must not hold another command's results, unless ``force``."""
    other = owner(folder)
    if other is not None and other != command and not force:
        raise FolderInUse(f"{folder} holds the results of `aerobull {other}`{what}: give another --out, or --force "
                          f"to replace them")


def _check_nested(out: str, command: str, force: bool, nested: tuple):
    """The subfolders a command publishes into (``reproduce``'s task1, task2, ...) must not be
    held by a running command, nor hold another command's results unless ``force``."""
    for sub in nested:
        d = os.path.join(out, sub)
        if not os.path.isdir(d):
            continue
        _check_owner(d, command, force, f", which `aerobull {command}` would replace")
        lock = os.path.join(d, LOCK)
        if os.path.isfile(lock):
            fd = os.open(lock, os.O_RDWR)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                rec = _holder(fd)
                raise FolderInUse(f"{d} is in use by {_describe(rec)}: wait for it to end or give another "
                                  f"--out") from None
            finally:
                os.close(fd)


def claim(out: str, command: str, force: bool = False, nested: tuple = ()) -> Claim:
    """Create ``out`` if needed and hold it for ``command`` (``FolderInUse``, ``ValueError``
    with one line). Call ``release`` when the command ends, after ``publish`` or not."""
    created = not os.path.exists(out)
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise ValueError(f"cannot write to output folder {out!r}: {e.strerror or e}") from None
    if not os.access(out, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write to output folder {out!r}: permission denied")
    _check_owner(out, command, force)
    spath = os.path.join(out, SUMMARY)
    if os.path.lexists(spath) and not os.path.isfile(spath):
        raise FolderInUse(f"{spath} is not a file: remove it or give another --out")
    _check_nested(out, command, force, nested)
    fd, notes = _lock(out, command)
    stage = os.path.join(out, STAGE)
    try:  # a dead run's staging (a folder, or a file or link in its place): ours now, under the lock
        if os.path.islink(stage) or os.path.isfile(stage):
            os.remove(stage)
        shutil.rmtree(stage, ignore_errors=True)
        os.makedirs(stage)
    except OSError as e:
        os.close(fd)
        raise ValueError(f"cannot write to output folder {out!r}: its staging folder: {e.strerror or e}") from None
    return Claim(out=out, command=command, stage=stage, notes=notes, fd=fd, created=created)


def release(c: Claim):
    """Drop the staging folder (what was not published) and the lock, if it is still ours."""
    shutil.rmtree(c.stage, ignore_errors=True)
    if c.fd >= 0:
        with contextlib.suppress(OSError):  # removed while still held: a waiting run re-checks the inode
            os.remove(os.path.join(c.out, LOCK))
        with contextlib.suppress(OSError):
            os.close(c.fd)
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
    """The files the previous run in ``out`` published (its summary's ``sha256``, written by
    ``publish``: a summary without ``command`` is not ours, and lists nothing we may remove):
    plain relative paths to regular files inside ``out``, never the lock or the staging folder."""
    rec = _summary(out)
    if rec is None or not isinstance(rec.get("command"), str) or not isinstance(rec.get("sha256"), dict):
        return set()
    root = os.path.realpath(out)
    keep = set()
    for r in rec["sha256"]:
        if not isinstance(r, str) or not r or os.path.isabs(r) or os.path.normpath(r) != r or r.startswith(".."):
            continue
        if r == SUMMARY or r == LOCK or r.split(os.sep)[0] == STAGE:
            continue
        full = os.path.join(out, r)
        if os.path.realpath(full).startswith(root + os.sep) and os.path.isfile(full) and not os.path.islink(full):
            keep.add(r)
    return keep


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
    summary = _summary(out)
    if summary is None:
        raise ValueError(f"{out} holds no finished run (no readable {SUMMARY})")
    listed = summary.get("sha256")
    if not isinstance(listed, dict) or not isinstance(summary.get("command"), str):
        raise ValueError(f"{os.path.join(out, SUMMARY)} was not written by a finished aerobull run (no command "
                         f"and checksums)")
    root = os.path.realpath(out)
    for r, digest in listed.items():
        p = os.path.join(out, str(r))
        inside = os.path.realpath(p).startswith(root + os.sep)
        if not inside or not os.path.isfile(p) or sha256(p) != digest:
            raise ValueError(f"{p} is not the file its run wrote (missing, changed or outside {out})")
    return summary
