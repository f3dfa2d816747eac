"""The package's one exception type."""

from __future__ import annotations

from typing import Optional


class VobenchError(Exception):
    """An error of the vobench package or of the ``vobench`` command it called.

    ``str(e)`` is the message (for a failed command: the CLI's own error message).
    ``exit_code`` is the command's exit status and ``stderr`` its standard error when the error
    comes from running the binary; both are ``None`` otherwise.
    """

    def __init__(
        self,
        message: str,
        *,
        exit_code: Optional[int] = None,
        stderr: Optional[str] = None,
    ) -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.stderr = stderr
