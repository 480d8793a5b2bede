"""The parameters of the multiple paired models architecture (seed 002 §3-4), with the paper's defaults.

Every value the paper gives is a default here (§4: ``K = 3``, ``σ = 0.25``, ``ep = 1.1``,
``δ_inv = δ_forw = 0.1``, ``δ_rp = 0.3``, noise 0.01, the stopping threshold 0.0045, four modules as in
Fig. 4 and Table 1); what it does not give (hidden sizes, the truncation window, the time step, the
maximum number of epochs) is chosen and documented in ``docs/mpma.md``.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from kinretarget.errors import InvalidInputError

__all__ = ["MpmaParams"]


def _check(name: str, value: object, low: float, high: float = math.inf, *, integer: bool = False) -> None:
    ok = not isinstance(value, bool) and isinstance(value, int if integer else (int, float))
    v = float(value) if ok else math.nan  # type: ignore[arg-type]
    if not (math.isfinite(v) and low <= v <= high):
        kind = "an integer" if integer else "a number"
        raise InvalidInputError(f"MpmaParams.{name} must be {kind} in [{low:g}, {high:g}], got {value!r}")


@dataclass(frozen=True)
class MpmaParams:
    """Settings of the architecture and its training (defaults: seed 002 §4 where the paper gives them).

    Attributes:
        n_modules: modules (inverse model, forward model, responsibility predictor); 4 as in Fig. 4.
        feedback_gain: ``K`` of ``u_fb = K (x'_t - x_{t+1})`` [1/s] (3).
        sigma: standard deviation of the forward models' Gaussian likelihood, in scaled state units (0.25).
        winner_bias: ``ep``: the largest λ is multiplied by it and λ normalised again (1.1).
        rate_inverse, rate_forward: learning rates ``δ_inv``, ``δ_forw`` (0.1).
        rate_predictor: learning rate ``δ_rp`` of the responsibility predictors (0.3).
        data_noise: standard deviation of the Gaussian noise added to the target states each epoch (0.01).
        stop_threshold: training stops when the epoch's mean ``|p_i - λ_i|`` is below this for every module
            (0.0045).
        max_epochs: training ends (unconverged, reported as such) after this many epochs (not in the paper).
        hidden_inverse, hidden_forward, hidden_predictor: hidden units of the Elman networks (not in the paper).
        bptt_steps: the truncation window of backpropagation through time [time steps]; the weights are
            updated at the end of every window (online within an epoch).
        dt: duration of one time step [s]; commands are joint velocities in scaled units per second.
        init_scale: initial weights are uniform in ``±init_scale / sqrt(fan_in)``.
        pretrain_epochs: condition 2 only: epochs the responsibility predictors are trained on the context
            before the system is (§4).
    """

    n_modules: int = 4
    feedback_gain: float = 3.0
    sigma: float = 0.25
    winner_bias: float = 1.1
    rate_inverse: float = 0.1
    rate_forward: float = 0.1
    rate_predictor: float = 0.3
    data_noise: float = 0.01
    stop_threshold: float = 0.0045
    max_epochs: int = 3000
    hidden_inverse: int = 8
    hidden_forward: int = 8
    hidden_predictor: int = 4
    bptt_steps: int = 12
    dt: float = 0.1
    init_scale: float = 1.0
    pretrain_epochs: int = 300

    def __post_init__(self) -> None:
        for name in ("n_modules", "hidden_inverse", "hidden_forward", "hidden_predictor", "bptt_steps"):
            _check(name, getattr(self, name), 1, 256, integer=True)
        _check("max_epochs", self.max_epochs, 1, 10**7, integer=True)
        _check("pretrain_epochs", self.pretrain_epochs, 0, 10**7, integer=True)
        for name in ("rate_inverse", "rate_forward", "rate_predictor", "data_noise", "feedback_gain"):
            _check(name, getattr(self, name), 0.0, 100.0)
        _check("sigma", self.sigma, 1e-6, 100.0)
        _check("winner_bias", self.winner_bias, 1.0, 100.0)
        _check("stop_threshold", self.stop_threshold, 0.0, 1.0)
        _check("dt", self.dt, 1e-4, 10.0)
        _check("init_scale", self.init_scale, 0.0, 100.0)
        if self.feedback_gain * self.dt >= 2.0:
            raise InvalidInputError(
                f"MpmaParams: feedback_gain * dt = {self.feedback_gain * self.dt:g} >= 2 makes the feedback "
                "controller alone oscillate and diverge; lower feedback_gain or dt"
            )

    def as_dict(self) -> dict[str, Any]:
        """The parameters as plain numbers (for model files and reports)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> MpmaParams:
        """Parameters read back from :meth:`as_dict` (unknown keys refused).

        Raises:
            InvalidInputError: a key that is not a parameter, or a bad value.
        """
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(values) - known)
        if unknown:
            raise InvalidInputError(f"unknown MpmaParams fields {unknown}; valid: {sorted(known)}")
        return cls(**values)
