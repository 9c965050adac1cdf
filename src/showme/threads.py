"""A call run on a thread of its own while the caller goes on: :class:`BackgroundCall`.

For work that overlaps a one-thread C++ call which releases Python's lock (COLMAP's matching under
pycolmap), so that the second core is not idle. The thread is a daemon: an interrupt of the main
thread ends the process without waiting for it (its outputs are written atomically, see
:mod:`showme.outputs`, so nothing half-written is left).
"""

from __future__ import annotations

import threading
from typing import Any, Callable


class BackgroundCall:
    """``fn(*args)`` started on a daemon thread; :meth:`result` waits for it and returns its value or
    raises what it raised."""

    def __init__(self, fn: Callable[..., Any], *args: Any, name: str = "showme-background"):
        self._value: Any = None
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(fn, args), name=name, daemon=True)
        self._thread.start()

    def _run(self, fn: Callable[..., Any], args: tuple) -> None:
        try:
            self._value = fn(*args)
        except BaseException as e:  # handed to the caller of result()
            self._error = e

    def done(self) -> bool:
        return not self._thread.is_alive()

    def result(self) -> Any:
        self._thread.join()
        if self._error is not None:
            raise self._error
        return self._value
