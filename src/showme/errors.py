"""The one exception type users see: a one-line message naming the file and the fix."""

from __future__ import annotations

from pathlib import Path


class ShowmeError(Exception):
    """An error caused by the user's input, with the file it is about and how to fix it.

    ``str(err)`` is a single line: ``<path>: <problem>; <fix>``.
    """

    def __init__(self, problem: str, path: str | Path | None = None, fix: str | None = None, exit_code: int = 2):
        self.exit_code = exit_code  # the command's exit status (2 unless a command documents others)
        self.problem = " ".join(str(problem).split())
        self.path = None if path is None else Path(path)
        self.fix = None if fix is None else " ".join(str(fix).split())
        super().__init__(self.one_line())

    def one_line(self) -> str:
        text = self.problem
        if self.path is not None:
            text = f"{self.path}: {text}"
        if self.fix:
            text = f"{text}; fix: {self.fix}"
        return text
