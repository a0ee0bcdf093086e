"""The errors a benchmark run reports to its user, each said in words."""

from __future__ import annotations

import errno
from pathlib import Path


class BenchError(ValueError):
    """A problem with the user's request (grounder, output folder, resume), said in words."""


class OutputWriteError(RuntimeError):
    """Writing the run's files failed (a full disk, a read-only folder); what was written is kept."""

    def __init__(self, folder: Path, error: OSError, again: str = "run again with --resume") -> None:
        """``again``: what to do once there is room (a run resumes; a report is rebuilt)."""
        code = errno.errorcode.get(error.errno, "?") if error.errno is not None else "?"
        super().__init__(
            f"cannot write the run's files in {str(folder)!r}: [Errno {error.errno} {code}] {error.strerror or error}; "
            f"what was written is kept: free some space or fix the folder, then {again}"
        )
