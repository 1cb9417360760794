"""What a stage returns: a typed record (a dataclass of arrays) that also tells the runner what
goes into the run directory.  Stage modules subclass :class:`Record`; see :mod:`pipeline.spine`."""
from __future__ import annotations


class Record:
    """What a stage's record tells the runner (override what applies; all default to nothing).

    * :meth:`metrics` — the top-level ``metrics.json`` keys this stage owns (no two stages share one);
    * :meth:`arrays` — ``{file name: {array name: array}}``, the ``.npz`` files it owns;
    * :meth:`checks` — ``metrics.json["checks"]`` rows ``{name, value, bound, unit, pass}``;
    * :meth:`performance` — machine-dependent rates (``run.json``, not ``metrics.json``);
    * :meth:`seeds` — the seeds it drew from (``run.json``);
    * ``written`` — files the stage wrote itself into the run directory (the exports).
    """

    written: tuple[str, ...] = ()

    def metrics(self) -> dict:
        return {}

    def arrays(self) -> dict:
        return {}

    def checks(self) -> list:
        return []

    def performance(self) -> dict:
        return {}

    def seeds(self) -> dict:
        return {}
