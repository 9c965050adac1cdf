"""Progress of a benchmark run: a live line on a terminal (rich), plain log lines otherwise."""

from __future__ import annotations

import sys
import time

from showme.log import logger


def _duration(seconds: float | None) -> str:
    if seconds is None:
        return "?"
    seconds = int(round(seconds))
    if seconds < 60:
        return f"{seconds}s"
    if seconds < 3600:
        return f"{seconds // 60}m{seconds % 60:02d}s"
    return f"{seconds // 3600}h{(seconds % 3600) // 60:02d}m"


class RunProgress:
    """Counts of done / running / failed cells and an ETA (mean cell time x cells left / workers)."""

    def __init__(self, total: int, reused: int, workers: int, live: bool | None = None):
        self.total, self.reused, self.workers = total, reused, workers
        self.done = self.failed = self.running = 0
        self.cell_seconds: list[float] = []
        self.t0 = time.time()
        self.live = sys.stderr.isatty() if live is None else live
        self._live = None
        if self.live:
            from rich.console import Console
            from rich.live import Live

            self._live = Live(self._text(), console=Console(stderr=True), refresh_per_second=2, transient=False)
            self._live.start()
        logger.info("benchmark: %d cells, %d reused from earlier runs, %d to run on %d worker(s)",
                    total, reused, total - reused, workers)

    def eta(self) -> float | None:
        left = self.total - self.reused - self.done - self.failed
        if not self.cell_seconds:
            return None
        return sum(self.cell_seconds) / len(self.cell_seconds) * left / max(1, self.workers)

    def _text(self) -> str:
        return (f"[showme bench] {self.done + self.reused}/{self.total} done ({self.reused} reused), "
                f"{self.running} running or queued, {self.failed} failed, elapsed {_duration(time.time() - self.t0)}, "
                f"ETA {_duration(self.eta())}")

    def started(self) -> None:
        self.running += 1
        self._refresh()

    def finished(self, cell_id: str, outcome: dict) -> None:
        self.running = max(0, self.running - 1)
        if outcome["status"] == "ok":
            self.done += 1
        else:
            self.failed += 1
        if outcome.get("wall_s") is not None:
            self.cell_seconds.append(outcome["wall_s"])
        m = outcome.get("metrics") or {}
        detail = ""
        if outcome["status"] != "ok":
            detail = f": {outcome.get('error')}"
        elif m.get("fscore_5mm") is not None:
            detail = f": F@5mm {m['fscore_5mm']:.1f}%"
        elif m.get("rot_err_deg") is not None:
            detail = f": rot. error {m['rot_err_deg']:.2f} deg, detection {m.get('detection_rate', 0):.0f}%"
        line = f"{cell_id} {outcome['status']} in {_duration(outcome.get('wall_s'))}{detail}"
        if self._live is not None:
            self._live.console.print(line)
        else:
            logger.info("%s [%s]", line, self._text().removeprefix("[showme bench] "))
        self._refresh()

    def skipped(self, cell_id: str, reason: str) -> None:
        self.failed += 1
        msg = f"{cell_id} failed: {reason}"
        if self._live is not None:
            self._live.console.print(msg)
        else:
            logger.info(msg)
        self._refresh()

    def _refresh(self) -> None:
        if self._live is not None:
            self._live.update(self._text())

    def close(self) -> None:
        if self._live is not None:
            self._live.update(self._text())
            self._live.stop()
        else:
            logger.info(self._text())
