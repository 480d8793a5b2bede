"""Small Elman networks, one per module, stacked along a leading module axis and trained by truncated BPTT.

Seed 002 implements every model as a recurrent network trained by backpropagation through time (§3.1,
footnote 2). An :class:`ElmanBank` holds the same network for ``M`` modules. A network maps an input
shared by all modules ``s_t`` (the state, the target, the context), an input of its own ``o_t`` (the
forward model's: its inverse model's command) and its context layer (the previous hidden state
``h_{t-1}``) to

    h_t = tanh(A s_t + B o_t + R h_{t-1} + b),   z_t = V h_t + c,   y_t = z_t (linear) or sigmoid(z_t)

The weights are stored with a leading module axis (``A`` ``(M, H, S)``, ``B`` ``(M, H, O_in)``, ``R``
``(M, H, H)``, ``V`` ``(M, O, H)``); a step runs every module in one matrix product each (the stacked
``A`` as ``(M H, S)``, the others block-diagonal), because at these sizes (a few hundred weights) a numpy
call costs more than its arithmetic.

Training is online: :meth:`ElmanBank.step` keeps each step's inputs and hidden state; :meth:`ElmanBank.learn`
takes the output errors ``∂L/∂z_t`` of all kept steps, back-propagates them through those steps only (the
hidden state before them is a constant: truncated BPTT), takes one gradient step of the window's mean
gradient and forgets the steps. For a sigmoid output trained on a cross-entropy loss, ``∂L/∂z = y - target``.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from kinretarget.errors import InvalidInputError

__all__ = ["PARAMETERS", "ElmanBank", "Output"]

Output = Literal["linear", "sigmoid"]
#: The weight arrays of a bank, by name (``A``, ``B``, ``R``, ``b``, ``V``, ``c``).
PARAMETERS = ("A", "B", "R", "b", "V", "c")


def _block_index(M: int, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """Where the entries of ``(M, rows, cols)`` blocks go in their ``(M rows, M cols)`` block-diagonal matrix."""
    m, r, c = np.meshgrid(np.arange(M), np.arange(rows), np.arange(cols), indexing="ij")
    return (m * rows + r).ravel(), (m * cols + c).ravel()


class ElmanBank:
    """``M`` Elman networks of one shape, stepped and trained together (see the module docstring).

    Attributes:
        A, B, R, b, V, c: the weights (see the module docstring), each with a leading module axis.
        output: ``"linear"`` or ``"sigmoid"``.
    """

    def __init__(
        self,
        n_modules: int,
        n_shared: int,
        n_own: int,
        n_hidden: int,
        n_out: int,
        *,
        output: Output,
        rng: np.random.Generator,
        init_scale: float = 1.0,
    ) -> None:
        if output not in ("linear", "sigmoid"):
            raise InvalidInputError(f"output must be 'linear' or 'sigmoid', got {output!r}")
        if min(n_modules, n_hidden, n_out) < 1 or n_shared < 0 or n_own < 0:
            raise InvalidInputError("an Elman bank needs >= 1 module, hidden unit and output, inputs >= 0")
        self.output: Output = output
        M, H = n_modules, n_hidden
        self.n_modules, self.n_shared, self.n_own, self.n_hidden, self.n_out = M, n_shared, n_own, H, n_out
        s_in = init_scale / np.sqrt(max(1, n_shared + n_own + H))
        self.A = rng.uniform(-s_in, s_in, (M, H, n_shared))
        self.B = rng.uniform(-s_in, s_in, (M, H, n_own))
        self.R = rng.uniform(-s_in, s_in, (M, H, H))
        self.b = np.zeros((M, H))
        s_out = init_scale / np.sqrt(H)
        self.V = rng.uniform(-s_out, s_out, (M, n_out, H))
        self.c = np.zeros((M, n_out))
        self._index = {
            "B": _block_index(M, H, n_own),
            "R": _block_index(M, H, H),
            "V": _block_index(M, n_out, H),
        }
        self._blocks: dict[str, np.ndarray] = {}
        self._rebuild()
        self._h = np.zeros(M * H)
        self._n = 0  # steps kept in the buffers below
        self._grow(16)

    def _grow(self, capacity: int) -> None:
        """Buffers of the kept steps' shared inputs, own inputs, previous and new hidden states."""
        M, H, n = self.n_modules, self.n_hidden, self._n
        old = getattr(self, "_buffers", None)
        self._buffers = (
            np.zeros((capacity, self.n_shared)),
            np.zeros((capacity, M * self.n_own)),
            np.zeros((capacity, M * H)),
            np.zeros((capacity, M * H)),
        )
        if old is not None:
            for new, was in zip(self._buffers, old, strict=True):
                new[:n] = was[:n]

    def _rebuild(self) -> None:
        """The block-diagonal forms the steps multiply by (after the weights change)."""
        M = self.n_modules
        for name, (rows, cols) in self._index.items():
            w = getattr(self, name)
            full = np.zeros((M * w.shape[1], M * w.shape[2]))
            full[rows, cols] = w.ravel()
            self._blocks[name] = full
        self._A2 = self.A.reshape(M * self.n_hidden, self.n_shared)
        self._b1 = self.b.ravel()
        self._c1 = self.c.ravel()

    @property
    def hidden(self) -> np.ndarray:
        """The hidden state ``(M, H)`` after the last step."""
        return self._h.reshape(self.n_modules, self.n_hidden).copy()

    @property
    def kept(self) -> int:
        """Steps kept for :meth:`learn`."""
        return self._n

    def reset_state(self) -> None:
        """Zero the hidden state and forget the kept steps (a new sequence starts)."""
        self._h = np.zeros_like(self._h)
        self._n = 0

    def step(self, shared: np.ndarray, own: np.ndarray | None = None, *, keep: bool = True) -> np.ndarray:
        """One time step of every module: the shared input ``(S,)`` and each module's own ``(M, O_in)`` ->
        outputs ``(M, O)``.

        Args:
            shared: the input every module gets.
            own: each module's own input (None when the bank has none).
            keep: keep the step for :meth:`learn` (off when only running).
        """
        a = self._A2 @ shared + self._b1 + self._blocks["R"] @ self._h
        if own is not None:
            a += self._blocks["B"] @ own.ravel()
        h = np.tanh(a)
        if keep:
            if self._n == self._buffers[0].shape[0]:
                self._grow(2 * self._n)
            S, Own, Hp, Hn = self._buffers
            n = self._n
            S[n], Hp[n], Hn[n] = shared, self._h, h
            if own is not None:
                Own[n] = own.ravel()
            self._n = n + 1
        self._h = h
        z = self._blocks["V"] @ h + self._c1
        y = 1.0 / (1.0 + np.exp(-z)) if self.output == "sigmoid" else z
        return y.reshape(self.n_modules, self.n_out)

    def gradients(self, deltas: np.ndarray) -> dict[str, np.ndarray]:
        """The gradient (summed over the steps) of every weight array, from the output errors ``∂L/∂z``
        ``(T, M, O)`` of the ``T`` kept steps, back-propagated through those steps only."""
        T, M, H = deltas.shape[0], self.n_modules, self.n_hidden
        want = (M, self.n_out)
        if self.kept != T or deltas.shape[1:] != want:
            raise InvalidInputError(f"errors ({deltas.shape}) for {self.kept} kept steps of ({M}, {self.n_out})")
        S, own, Hp_flat, Hs = (b[:T] for b in self._buffers)
        Hp = Hp_flat.reshape(T, M, H)
        from_output = (deltas.reshape(T, M * self.n_out) @ self._blocks["V"]).reshape(T, M * H)
        slope = 1.0 - Hs * Hs
        da = np.empty_like(Hs)
        carry = np.zeros(M * H)
        R_blocks = self._blocks["R"]
        for t in range(T - 1, -1, -1):  # through time, newest first
            da[t] = (from_output[t] + carry) * slope[t]
            carry = da[t] @ R_blocks
        da3 = da.reshape(T, M, H)
        out = {
            "A": np.einsum("tmh,ts->mhs", da3, S),
            "R": np.einsum("tmh,tmk->mhk", da3, Hp),
            "b": da3.sum(axis=0),
            "V": np.einsum("tmo,tmh->moh", deltas, Hs.reshape(T, M, H)),
            "c": deltas.sum(axis=0),
        }
        if self.n_own:
            out["B"] = np.einsum("tmh,tmi->mhi", da3, own.reshape(T, M, self.n_own))
        else:
            out["B"] = np.zeros_like(self.B)
        return out

    def learn(self, deltas: np.ndarray, rate: float) -> None:
        """One gradient step of size ``rate`` along the mean gradient of the ``T`` kept steps (``deltas``
        ``(T, M, O)``: their ``∂L/∂z``), which are then forgotten."""
        g = self.gradients(deltas)
        T = deltas.shape[0]
        self._n = 0
        for name in PARAMETERS:
            getattr(self, name).__isub__((rate / T) * g[name])
        self._rebuild()

    def forget(self) -> None:
        """Drop the kept steps without learning from them."""
        self._n = 0

    def weights(self, prefix: str) -> dict[str, np.ndarray]:
        """The weights as ``{prefix + name: array}`` (for model files)."""
        return {f"{prefix}{name}": getattr(self, name).copy() for name in PARAMETERS}

    def set_weights(self, arrays: dict[str, np.ndarray], prefix: str) -> None:
        """Load weights written by :meth:`weights`.

        Raises:
            InvalidInputError: a member is missing, of another shape, or not finite.
        """
        loaded = {}
        for name in PARAMETERS:
            key = f"{prefix}{name}"
            value = arrays.get(key)
            want = getattr(self, name).shape
            if value is None or value.shape != want or not np.isfinite(value).all():
                got = None if value is None else value.shape
                raise InvalidInputError(f"weights {key!r} must be finite with shape {want}, got {got}")
            loaded[name] = np.array(value, dtype=float)
        for name, value in loaded.items():
            setattr(self, name, value)
        self._rebuild()
