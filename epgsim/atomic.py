"""Atomic file writes: every file epgsim writes goes through here.

A temporary file in the same directory (``.NAME.XXXX.tmp``), fsync, ``os.replace``, then an
fsync of the directory: an interrupted write leaves the old file or none, never a partial one.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
import time
from pathlib import Path

from epgsim.errors import UserError


def check_writable_dir(path: str | os.PathLike) -> Path:
    """``path`` as an output directory, checked BEFORE any work writes into it: it is a
    directory, or can be created (its nearest existing ancestor is a writable directory).
    Nothing is created. `UserError` naming the path otherwise."""
    p = Path(path)
    if p.exists():
        if not p.is_dir():
            raise UserError(f"{p}: exists and is not a directory")
        base = p
    else:
        base = p.parent
        while not base.exists() and base != base.parent:
            base = base.parent
        if not base.is_dir():
            raise UserError(f"{p}: cannot be created: {base} is a file, not a directory")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UserError(f"{p}: cannot write there: {base} is not writable")
    return p


def check_writable_file(path: str | os.PathLike) -> Path:
    """``path`` as an output file, checked before any work: not a directory, and its directory
    is writable or can be created (`check_writable_dir`)."""
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{p}: is a directory, not a file")
    try:
        check_writable_dir(p.parent)
    except UserError as e:
        raise UserError(f"{p}: cannot be written ({e})") from None
    return p


def write_bytes(path: str | os.PathLike, data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically: a temporary file in the same directory
    (``.NAME.XXXX.tmp``), fsync, ``os.replace``, then fsync of the directory (best effort).
    An interrupted write leaves either the old file or none, never a partial one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    try:
        dfd = os.open(path.parent, os.O_RDONLY)
    except OSError:
        return path
    try:
        os.fsync(dfd)
    except OSError:
        pass
    finally:
        os.close(dfd)
    return path


def write_text(path: str | os.PathLike, text: str) -> Path:
    return write_bytes(path, text.encode())


def json_safe(value):
    """``value`` with every NaN and infinity (a metric with no data, an unbounded time to
    collision) as None, recursively through dicts, lists and tuples: standard JSON has neither,
    and parsers other than Python's reject the bare ``NaN`` Python writes."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def write_json(path: str | os.PathLike, payload: dict) -> Path:
    """Standard JSON (NaN and infinities as null, `json_safe`), sorted keys, 2-space indent, a
    final newline: the same payload gives the same bytes, and any JSON parser reads them."""
    return write_text(path, json.dumps(json_safe(payload), indent=2, sort_keys=True, allow_nan=False) + "\n")


#: the marker of an output folder whose command has not finished (`incomplete_until_done`)
INCOMPLETE_NAME = "INCOMPLETE"


@contextlib.contextmanager
def incomplete_until_done(out_dir: str | os.PathLike, what: str):
    """``out_dir/INCOMPLETE`` (saying what is being made) while the body runs; removed when the
    body ends normally. A command interrupted (Ctrl-C, a signal, an error) leaves it, so that
    the folder says it is incomplete."""
    marker = Path(out_dir) / INCOMPLETE_NAME
    write_text(marker, f"{what}\nstarted {time.strftime('%Y-%m-%d %H:%M:%S')}: this folder is incomplete until the "
                       f"command ends (it then removes this file)\n")
    yield
    marker.unlink(missing_ok=True)
