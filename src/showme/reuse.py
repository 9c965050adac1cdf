"""Reusing what a stage computed before: one rule for every stage and cache.

A result is reused when the settings that produced it are today's settings, compared as canonical
JSON (keys sorted, anything not JSON by its ``str``), and its file is whole (every writer renames
its file into place, :mod:`showme.outputs`). The same canonical JSON gives the digest that names a
cache file after its settings, so two ways of recording the settings agree:

- :func:`settings_digest`: the digest (``run``'s stage keys, the benchmark grid's cells, the cache
  file names below);
- :func:`same_settings`: the comparison, for results that carry their settings (a poses file, a
  mesh's settings record);
- :func:`cache_path` and :func:`cached`: a cache file named after its key, read when it is there and
  readable, else computed and written atomically (hand detections, the RGB-D odometry, learned
  features and matches).
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from showme.log import logger

T = TypeVar("T")


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, default=str)


def settings_digest(obj, length: int | None = None) -> str:
    """Hex SHA-1 of ``obj`` as canonical JSON (keys sorted, anything not JSON by its ``str``),
    cut to ``length`` characters when given. Equal settings give equal digests across runs and
    machines, so a digest in a file name keys a cache."""
    digest = hashlib.sha1(_canonical(obj).encode()).hexdigest()
    return digest if length is None else digest[:length]


def same_settings(a, b) -> bool:
    """Whether two settings records are equal as canonical JSON (what :func:`settings_digest` digests)."""
    return _canonical(a) == _canonical(b)


def cache_path(folder: str | Path, stem: str, key, suffix: str, sep: str = "_", length: int = 12) -> Path:
    """``folder/<stem><sep><digest of key><suffix>``: the cache file of ``key``."""
    return Path(folder) / f"{stem}{sep}{settings_digest(key, length)}{suffix}"


def cached(path: Path | None, compute: Callable[[], T], load: Callable[[Path], T],
           save: Callable[[T, Path], None], what: str = "cache") -> T:
    """``load(path)`` when ``path`` is a readable file, else ``compute()``, then ``save(value, tmp)``
    into a temporary file renamed onto ``path`` (:func:`showme.outputs.atomic_output`). A file that
    does not read (``OSError``, ``ValueError``, ``KeyError``: cut short, or of another version) is
    computed again, with a warning naming ``what``. ``path`` ``None``: no cache, just ``compute()``."""
    from showme.outputs import atomic_output

    if path is not None and Path(path).is_file():
        try:
            return load(Path(path))
        except (OSError, ValueError, KeyError) as e:
            logger.warning("unreadable %s %s (%s); computing it again", what, path, e)
    value = compute()
    if path is not None:
        with atomic_output(path) as tmp:
            save(value, tmp)
    return value
