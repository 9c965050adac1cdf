"""Writing outputs so that they are never half-written, and knowing when one can be reused.

- :func:`atomic_output` gives a temporary path in the target's folder (same suffix, so that writers
  that go by the extension still work); the file is renamed into place only when the writer
  returns, and removed when it raises (an interrupt included). An ``OSError`` while writing (a
  read-only folder, ``--out`` below a regular file, a full disk) is a one-line
  :class:`~showme.errors.ShowmeError` naming the path.
- :func:`write_text` / :func:`write_json` are that for text; :func:`check_writable` finds a folder that
  cannot be written before the work starts.
- :func:`file_record` is a file's size and SHA-256; a settings record that marks a result reusable
  stores it (written after the result itself), and :func:`matches_record` tells whether the file on
  disk is still that one.
"""

from __future__ import annotations

import hashlib
import json
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from showme.errors import ShowmeError
from showme.log import logger

WRITE_FIX = "check that the folder exists, is a folder and is writable (or give another --out)"


@contextmanager
def atomic_output(path: str | Path) -> Iterator[Path]:
    """``with atomic_output(p) as tmp: write(tmp)``: ``p`` appears whole or not at all."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ShowmeError(f"cannot create the output folder ({e.strerror or e})", path.parent, WRITE_FIX) from None
    _remove_stale_partials(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.partial{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    except OSError as e:
        _remove(tmp)
        raise ShowmeError(f"cannot write the output ({e.strerror or e})", path, WRITE_FIX) from None
    except BaseException:
        _remove(tmp)
        raise


def _remove_stale_partials(path: Path) -> None:
    """Remove the temporary files of ``path`` that a killed process left (its pid no longer runs): they
    are never read, only litter."""
    for tmp in path.parent.glob(f".{path.stem}.*.partial{path.suffix}"):
        try:
            pid = int(tmp.name[len(path.stem) + 2:].split(".", 1)[0])
        except ValueError:
            continue
        if pid == os.getpid():
            continue
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            _remove(tmp)
        except (PermissionError, OSError):
            pass


def _remove(p: Path) -> None:
    try:
        p.unlink()
    except OSError:
        pass


def check_writable(folder: str | Path) -> Path:
    """Make ``folder`` (and its parents) and check that a file can be written in it, before any work; a
    one-line :class:`~showme.errors.ShowmeError` naming it otherwise."""
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".write-check.{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise ShowmeError(f"cannot write into the output folder ({e.strerror or e})", folder, WRITE_FIX) from None
    return folder


def write_text(path: str | Path, text: str) -> Path:
    """``text`` into ``path``, atomically."""
    with atomic_output(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | Path, obj, **dump) -> Path:
    """``obj`` as JSON into ``path``, atomically (``dump``: :func:`json.dumps` options)."""
    return write_text(path, json.dumps(obj, **{"indent": 1, **dump}))


def file_record(path: str | Path) -> dict:
    """``{"size": bytes, "sha256": hex}`` of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return {"size": Path(path).stat().st_size, "sha256": h.hexdigest()}


def matches_record(path: str | Path, record: dict | None) -> bool:
    """Whether ``path`` exists and is the file ``record`` (:func:`file_record`) describes; a warning
    says why not when it exists and differs (a file written only in part, or changed since)."""
    path = Path(path)
    if record is None or not path.is_file():
        return False
    if path.stat().st_size == record.get("size") and file_record(path)["sha256"] == record.get("sha256"):
        return True
    logger.warning("%s is not the file its settings record describes (written in part, or changed since); "
                   "computing it again", path)
    return False
