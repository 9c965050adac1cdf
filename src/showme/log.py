"""One logger for the package, and a progress helper for long loops."""

from __future__ import annotations

import logging
import sys
from collections.abc import Iterable, Iterator
from typing import TypeVar

T = TypeVar("T")

logger = logging.getLogger("showme")
if not logger.handlers:
    _handler = logging.StreamHandler(sys.stderr)
    _handler.setFormatter(logging.Formatter("[showme %(levelname)s] %(message)s"))
    logger.addHandler(_handler)
    logger.setLevel(logging.INFO)
    logger.propagate = False


def progress(items: Iterable[T], description: str, total: int | None = None) -> Iterator[T]:
    """Iterate ``items`` with a rich progress bar on a terminal, plain log lines otherwise."""
    if total is None:
        try:
            total = len(items)  # type: ignore[arg-type]
        except TypeError:
            total = None
    if sys.stderr.isatty():
        from rich.progress import track

        yield from track(items, description=description, total=total, transient=True)
        return
    # plain log lines: one at the start, then every 10% for long loops only
    step = max(1, (total or 0) // 10) if (total or 0) >= 50 else None
    logger.info("%s (%s items)", description, total if total is not None else "?")
    for i, item in enumerate(items):
        if step and i and i % step == 0:
            logger.info("%s: %d/%d", description, i, total)
        yield item
