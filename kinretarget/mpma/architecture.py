"""The multiple paired models architecture (seed 002 §3, Fig. 1), one epoch at a time.

``M`` modules, each an inverse model (``x_t, x'_t -> u_i``), a forward model (``x_t, u_i -> x̂_i``: the
inverse model's own command, the MOSAIC "observation" pairing §3.3 chose) and a responsibility predictor
(context ``y_t -> p_i``), all Elman networks (:class:`~kinretarget.mpma.networks.ElmanBank`, one bank per
kind for all modules). At time step ``t``, with the plant in state ``x_t`` and the target ``x'_t``:

1. the likelihood of each forward model's prediction of ``x_t`` (made at ``t - 1``) under Gaussian
   noise σ, ``l_i = exp(-|x_t - x̂_i|² / 2σ²)``, times the prior ``p_i``, normalised, the winner's share
   multiplied by ``ep`` and normalised again: ``λ_t`` (:func:`responsibilities`);
2. feedback-error learning: ``u_t = Σ λ_i u_i + u_fb`` where ``u_fb = K (x'_{t-1} - x_t)`` is the
   feedback controller's answer to the last step's miss (the paper's ``K (x'_t - x_{t+1})``, applied at
   the next step, where it is known);
3. learning, gated by ``λ_t``: the forward models of step ``t - 1`` learn ``λ_i (x_t - x̂_i)``, the inverse
   models ``λ_i u_fb`` (their error signal), the predictors ``λ_t`` itself (squared error through their
   sigmoid: ``∂L/∂z = (p - λ) p (1 - p)``), every ``bptt_steps`` steps by truncated BPTT.

Before the first step there is no prediction (``l = 1``) and no miss (``u_fb = 0``); after the last, the
last miss and the last prior close the epoch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kinretarget.errors import InvalidInputError
from kinretarget.mpma.networks import ElmanBank
from kinretarget.mpma.params import MpmaParams
from kinretarget.mpma.plant import Plant

__all__ = ["Epoch", "Mpma", "responsibilities"]


def responsibilities(prior: np.ndarray, squared_error: np.ndarray, sigma: float, winner_bias: float) -> np.ndarray:
    """``λ`` ``(M,)``: the priors ``p`` ``(M,)`` times the Gaussian likelihoods of the forward models'
    squared prediction errors ``(M,)``, normalised, the largest multiplied by ``winner_bias`` and
    normalised again (002 §4). The likelihoods are scaled by the best one's (which cancels in the
    normalisation) and the priors kept above 1e-12, so that bad predictions never give 0/0."""
    e = squared_error * (-0.5 / (sigma * sigma))
    w = np.maximum(prior, 1e-12) * np.exp(e - np.maximum.reduce(e))
    w[w.argmax()] *= winner_bias  # the ufuncs' own methods: numpy's wrappers cost more than the sums here
    out: np.ndarray = w / np.add.reduce(w)
    return out


@dataclass(frozen=True)
class Epoch:
    """What one pass through the demonstration did.

    Attributes:
        lam: responsibilities ``λ`` ``(T, M)`` that gated each step's command.
        prior: the predictors' ``p`` ``(T, M)``.
        states: the plant's states ``(T + 1, J)`` (scaled).
        targets: the targets ``(T, J)`` the models were given (with the epoch's noise when training).
        command: the total command ``u`` ``(T, J)`` [scaled units/s].
        feedback: its feedback part ``u_fb`` ``(T, J)``.
    """

    lam: np.ndarray
    prior: np.ndarray
    states: np.ndarray
    targets: np.ndarray
    command: np.ndarray
    feedback: np.ndarray

    @property
    def mismatch(self) -> np.ndarray:
        """Mean ``|p_i - λ_i|`` over the epoch ``(M,)`` (the stopping rule's measure)."""
        return np.asarray(np.abs(self.prior - self.lam).mean(axis=0))

    def performance_error(self, clean: np.ndarray) -> float:
        """``pe``: the accumulated ``|desired - actual|`` over time steps and joints (scaled units), against
        the demonstration's noiseless states ``(T + 1, J)`` (Table 1's caption)."""
        return float(np.abs(clean[1:] - self.states[1:]).sum())

    @property
    def feedback_ratio(self) -> float:
        """``Σ|u_fb| / Σ|u|`` over the epoch (Table 1's ``u_feedback / u_t``)."""
        total = float(np.abs(self.command).sum())
        return float(np.abs(self.feedback).sum()) / total if total > 0.0 else 0.0

    @property
    def controller(self) -> np.ndarray:
        """The module in control (largest ``λ``) at each step ``(T,)``."""
        return np.asarray(np.argmax(self.lam, axis=1))

    @property
    def transitions(self) -> int:
        """Changes of the module in control during the epoch."""
        return int(np.count_nonzero(np.diff(self.controller)))

    @property
    def unique_modules(self) -> int:
        """Modules that were in control at some step."""
        return int(np.unique(self.controller).size)


class Mpma:
    """The modules and the rules that join them (see the module docstring).

    Attributes:
        params: the settings.
        inverse, forward, predictor: the three banks of networks.
    """

    def __init__(self, params: MpmaParams, n_joints: int, n_context: int, rng: np.random.Generator) -> None:
        if n_joints < 1 or n_context < 1:
            raise InvalidInputError(f"need n_joints >= 1 and n_context >= 1, got {n_joints}, {n_context}")
        self.params = params
        self.n_joints, self.n_context = int(n_joints), int(n_context)
        M, J, s = params.n_modules, self.n_joints, params.init_scale
        self.inverse = ElmanBank(M, 2 * J, 0, params.hidden_inverse, J, output="linear", rng=rng, init_scale=s)
        self.forward = ElmanBank(M, J, J, params.hidden_forward, J, output="linear", rng=rng, init_scale=s)
        C = self.n_context
        self.predictor = ElmanBank(M, C, 0, params.hidden_predictor, 1, output="sigmoid", rng=rng, init_scale=s)

    def _check(self, targets: np.ndarray, context: np.ndarray, x0: np.ndarray) -> None:
        J, C = self.n_joints, self.n_context
        T = targets.shape[0] if targets.ndim == 2 else -1
        if targets.ndim != 2 or targets.shape[1] != J or T < 1 or not np.isfinite(targets).all():
            raise InvalidInputError(f"targets must be finite (T, {J}), got shape {targets.shape}")
        if context.shape != (T, C) or not np.isfinite(context).all():
            raise InvalidInputError(
                f"the context signal must be finite with one row of {C} per time step, ({T}, {C}); got shape "
                f"{context.shape}"
            )
        if x0.shape != (J,) or not np.isfinite(x0).all():
            raise InvalidInputError(f"the start state must be {J} finite numbers, got shape {x0.shape}")

    def run(
        self, plant: Plant, targets: np.ndarray, context: np.ndarray, x0: np.ndarray, *, learn: bool = True
    ) -> Epoch:
        """One epoch: the plant started at ``x0`` ``(J,)`` follows ``targets`` ``(T, J)`` under ``context``
        ``(T, C)``; the networks learn when ``learn``.

        Raises:
            InvalidInputError: shapes that do not fit the architecture, or values that are not finite.
        """
        self._check(targets, context, x0)
        p = self.params
        M, J, T, W = p.n_modules, self.n_joints, targets.shape[0], p.bptt_steps
        for bank in (self.inverse, self.forward, self.predictor):
            bank.reset_state()
        # every step's values, so that a window's errors are made in one call when it learns
        lam, prior_log = np.empty((T + 1, M)), np.empty((T, M))
        states, command, feedback = np.empty((T + 1, J)), np.empty((T, J)), np.zeros((T + 1, J))
        predicted = np.empty((T, M, J))
        x = plant.reset(x0)
        states[0] = x
        prior = np.full(M, 1.0 / M)
        sq = np.zeros(M)
        models_from = predictor_from = 0  # the first step of each open window
        for t in range(T + 1):
            if t < T:
                prior = self.predictor.step(context[t], keep=learn)[:, 0]
                prior_log[t] = prior
            if t > 0:
                miss = x - predicted[t - 1]
                sq = np.add.reduce(miss * miss, axis=1)
            lam[t] = responsibilities(prior, sq, p.sigma, p.winner_bias)
            if learn and t > 0 and (t % W == 0 or t == T):  # the models of steps models_from..t-1 learn
                a, gate = models_from, lam[models_from + 1 : t + 1, :, None]
                self.forward.learn(-gate * (states[a + 1 : t + 1, None, :] - predicted[a:t]), p.rate_forward)
                self.inverse.learn(-gate * feedback[a + 1 : t + 1, None, :], p.rate_inverse)
                models_from = t
            if t == T:
                break
            if learn and ((t + 1) % W == 0 or t == T - 1):  # the predictors of steps predictor_from..t learn
                y = prior_log[predictor_from : t + 1]
                self.predictor.learn(((y - lam[predictor_from : t + 1]) * y * (1.0 - y))[:, :, None], p.rate_predictor)
                predictor_from = t + 1
            target = targets[t]
            u_i = self.inverse.step(np.concatenate((x, target)), keep=learn)
            command[t] = lam[t] @ u_i + feedback[t]
            predicted[t] = self.forward.step(x, u_i, keep=learn)
            x = plant.step(command[t])
            states[t + 1] = x
            feedback[t + 1] = p.feedback_gain * (target - x)
        return Epoch(lam[:T], prior_log, states, targets.copy(), command, feedback[:T])

    def pretrain_predictors(self, context: np.ndarray, epochs: int) -> float:
        """Condition 2 (002 §4): train the predictors alone to give module ``k`` the ``k``-th context
        column (modulo ``M``) for ``epochs`` passes; returns the last pass's mean ``|p - target|``.

        Raises:
            InvalidInputError: a context of another width than the architecture's, or not finite.
        """
        if context.ndim != 2 or context.shape[1] != self.n_context or not np.isfinite(context).all():
            raise InvalidInputError(f"the context signal must be finite (T, {self.n_context}), got {context.shape}")
        M, W = self.params.n_modules, self.params.bptt_steps
        owner = np.argmax(context, axis=1) % M
        wanted = np.zeros((context.shape[0], M))
        wanted[np.arange(context.shape[0]), owner] = 1.0
        error = 1.0
        for _ in range(epochs):
            self.predictor.reset_state()
            outputs = np.empty_like(wanted)
            for start in range(0, context.shape[0], W):
                chunk = range(start, min(start + W, context.shape[0]))
                for t in chunk:
                    outputs[t] = self.predictor.step(context[t])[:, 0]
                y, want = outputs[chunk.start : chunk.stop], wanted[chunk.start : chunk.stop]
                deltas = ((y - want) * y * (1.0 - y))[:, :, None]  # squared error, as in training
                self.predictor.learn(deltas, self.params.rate_predictor)
            error = float(np.abs(outputs - wanted).mean())
        return error
