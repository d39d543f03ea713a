"""One error type for bad input: it always names the file, the record and the problem."""

from __future__ import annotations


class AOTFormatError(ValueError):
    """Raised when an AOT file or record breaks the format.

    The message reads ``<file>: <record>: <problem>`` so that a user can go straight to the offending line.
    """

    def __init__(self, problem: str, *, file: str | None = None, record: str | None = None):
        self.problem = problem
        self.file = file
        self.record = record
        parts = [p for p in (file, record, problem) if p]
        super().__init__(": ".join(parts))
