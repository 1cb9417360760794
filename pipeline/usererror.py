"""The one error type for user mistakes (bad files, bad values, impossible requests).

The CLI catches it, prints ``str(err)`` as one line and exits with code 2.  Anything else that
escapes is our bug: exit code 1 with a traceback.
"""
from __future__ import annotations


class UserError(Exception):
    """A mistake in the user's input, reported as one line.

    ``where`` names the file (and key / segment / run) and ``what`` says what was expected.
    """

    def __init__(self, what: str, where: str | None = None):
        self.what = what
        self.where = where
        text = f"{where}: {what}" if where else what
        # one line, whatever the user typed into a key or a value (control characters escaped)
        super().__init__("".join(c if c.isprintable() else repr(c)[1:-1] for c in text))
