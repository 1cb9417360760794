"""The seed paper's INS error model, re-derived and verified, and the covariance analysis.

* :mod:`~pipeline.model.error_model` — ``linearize(Kinematics, ModelConfig) -> LinearModel``:
  F(t) and input matrices, 8/9 states, platform/strapdown, WGS84/spherical.
* :mod:`~pipeline.model.nonlinear_error_dynamics` — the exact nonlinear error dynamics the linear
  model is the Jacobian of (complex-step checked in the tests).
* :mod:`~pipeline.model.covariance` — step model, augmentation, exact discretization, propagation.
* :mod:`~pipeline.model.budget` — per-source error budget.
* :mod:`~pipeline.model.stage` — the ``covariance`` and ``budget`` stages (:mod:`pipeline.spine`).
* :mod:`~pipeline.model.config` — the scenario ``[analysis]`` section.

Derivation, conventions and errata against the paper: ``docs/error_model.md``.
"""
