"""Training to the stopping rule, the two conditions of seed 002 §4, and Table 1.

:func:`train` runs epochs (the demonstration's targets with fresh Gaussian noise each) until the stopping
rule holds (the epoch's mean ``|p_i - λ_i|`` below the threshold for every module) or ``max_epochs``
have run: either way it returns a :class:`Training` saying which. :func:`run_condition` makes seeded runs
of one condition (``"self"``: self-organised; ``"context"``: the responsibility predictors trained on the
context first) and :func:`table_1` sets their figures beside the paper's.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Literal, get_args

import numpy as np

from kinretarget.mpma.architecture import Epoch, Mpma
from kinretarget.mpma.params import MpmaParams
from kinretarget.mpma.plant import Plant
from kinretarget.mpma.ymca import Dance
from kinretarget.options import choice

__all__ = [
    "CONDITIONS",
    "PAPER_TABLE_1",
    "Condition",
    "RunResult",
    "Training",
    "run_condition",
    "table_1",
    "train",
]

#: ``"self"``: the modules self-organise (condition 1); ``"context"``: the responsibility predictors are
#: trained on the context signal before the whole system is (condition 2).
Condition = Literal["self", "context"]
CONDITIONS: tuple[Condition, ...] = get_args(Condition)

#: 002 Table 1: min/max/avg epochs, pe, u_fb/u; transitions 0..3 and unique modules 1..4 (counts of 20 runs).
PAPER_TABLE_1: dict[Condition, dict[str, tuple[float, ...]]] = {
    "self": {
        "epochs": (667, 1864, 1121),
        "pe": (10.4, 19.0, 12.6),
        "fb_ratio": (0.05, 0.11, 0.07),
        "transitions": (7, 12, 0, 1),
        "unique": (7, 13, 0, 0),
    },
    "context": {
        "epochs": (491, 1857, 1013),
        "pe": (9.8, 21.6, 14.7),
        "fb_ratio": (0.05, 0.12, 0.08),
        "transitions": (1, 5, 7, 7),
        "unique": (1, 12, 1, 6),
    },
}

#: ``on_epoch(epoch_index, epoch)``: called after every training epoch (a progress bar, a log).
EpochObserver = Callable[[int, Epoch], None]


@dataclass(frozen=True)
class Training:
    """How a training ended.

    Attributes:
        epochs: epochs run.
        converged: whether the stopping rule held (else ``max_epochs`` ended it).
        last: the last epoch.
        mismatch: the largest module's mean ``|p - λ|`` of every epoch ``(epochs,)``.
        pe: the performance error of every epoch ``(epochs,)``.
        pretrain_error: condition 2: the predictors' mean ``|p - target|`` after pre-training (else None).
    """

    epochs: int
    converged: bool
    last: Epoch
    mismatch: np.ndarray
    pe: np.ndarray
    pretrain_error: float | None = None

    def report(self, threshold: float) -> str:
        """One line: converged or not, after how many epochs, and the figures of the last epoch."""
        head = (
            f"stopping rule met after {self.epochs} epochs"
            if self.converged
            else f"NOT converged: max_epochs={self.epochs} reached with mean |p - λ| = {self.mismatch[-1]:.4f} "
            f"(> {threshold:g}); raise max_epochs or check the data"
        )
        e = self.last
        return (
            f"{head}; last epoch: pe {self.pe[-1]:.2f}, u_fb/u {e.feedback_ratio:.3f}, "
            f"{e.transitions} transitions, {e.unique_modules} modules in control"
        )


def train(
    mpma: Mpma,
    plant: Plant,
    dance: Dance,
    rng: np.random.Generator,
    *,
    condition: Condition = "self",
    on_epoch: EpochObserver | None = None,
) -> Training:
    """Train ``mpma`` on ``dance`` through ``plant`` until the stopping rule or ``params.max_epochs``.

    Raises:
        UnknownNameError: an unknown condition (the message lists them).
        InvalidInputError: the dance does not fit the architecture's joints or context.
    """
    condition = choice("condition", condition, CONDITIONS)
    p = mpma.params
    pretrain = mpma.pretrain_predictors(dance.context, p.pretrain_epochs) if condition == "context" else None
    clean = dance.states
    mismatch, pe = [], []
    epoch: Epoch | None = None
    for k in range(p.max_epochs):
        targets = clean[1:] + rng.normal(0.0, p.data_noise, clean[1:].shape)
        epoch = mpma.run(plant, targets, dance.context, clean[0])
        mismatch.append(float(epoch.mismatch.max()))
        pe.append(epoch.performance_error(clean))
        if on_epoch is not None:
            on_epoch(k, epoch)
        if mismatch[-1] < p.stop_threshold:
            break
    assert epoch is not None  # max_epochs >= 1 by MpmaParams
    return Training(len(pe), mismatch[-1] < p.stop_threshold, epoch, np.array(mismatch), np.array(pe), pretrain)


@dataclass(frozen=True)
class RunResult:
    """One seeded run's row of Table 1.

    Attributes:
        seed: the run's seed.
        epochs: epochs to stop (or ``max_epochs``).
        converged: whether the stopping rule held.
        pe: performance error at the last epoch.
        fb_ratio: ``u_fb / u`` at the last epoch.
        transitions: changes of the module in control at the last epoch.
        unique: modules in control at the last epoch.
        last: the last epoch (its λ, states, commands).
    """

    seed: int
    epochs: int
    converged: bool
    pe: float
    fb_ratio: float
    transitions: int
    unique: int
    last: Epoch

    @classmethod
    def of(cls, seed: int, training: Training) -> RunResult:
        """The row of a finished training."""
        e = training.last
        return cls(
            seed,
            training.epochs,
            training.converged,
            float(training.pe[-1]),
            e.feedback_ratio,
            e.transitions,
            e.unique_modules,
            e,
        )


def run_condition(
    condition: Condition,
    dance: Dance,
    plant_factory: Callable[[], Plant],
    *,
    runs: int = 20,
    seed: int = 0,
    params: MpmaParams | None = None,
) -> list[RunResult]:
    """``runs`` trainings of one condition, run ``k`` seeded by ``seed + k`` (weights and noise).

    Args:
        condition: ``"self"`` or ``"context"``.
        dance: the demonstration.
        plant_factory: makes the plant of a run (closed after it).
        runs: how many.
        seed: the first run's seed.
        params: the settings (default :class:`MpmaParams`).
    """
    condition = choice("condition", condition, CONDITIONS)
    params = MpmaParams() if params is None else params
    out = []
    for k in range(runs):
        rng = np.random.default_rng(seed + k)
        mpma = Mpma(params, len(dance.scale.names), dance.context.shape[1], rng)
        plant = plant_factory()
        try:
            out.append(RunResult.of(seed + k, train(mpma, plant, dance, rng, condition=condition)))
        finally:
            plant.close()
    return out


def _counts(values: Sequence[int], first: int, n: int) -> tuple[int, ...]:
    return tuple(sum(1 for v in values if v == first + i) for i in range(n))


def table_1(results: dict[Condition, list[RunResult]]) -> str:
    """Our Table 1 beside the paper's: min/max/avg of epochs, pe, u_fb/u; counts of 0-3 transitions (more:
    ``>3``) and of 1-4 unique modules, one row per condition and source."""
    header = (
        f"{'condition':10s} {'source':6s} {'runs':>4s}  {'epochs min/max/avg':>20s}  {'pe min/max/avg':>18s}  "
        f"{'u_fb/u min/max/avg':>18s}  {'transitions 0 1 2 3 >3':>23s}  {'unique 1 2 3 4':>15s}  converged"
    )
    lines = [header, "-" * len(header)]
    for condition, rows in results.items():
        paper = PAPER_TABLE_1[condition]
        e, pe, fb = paper["epochs"], paper["pe"], paper["fb_ratio"]
        lines.append(
            f"{condition:10s} {'paper':6s} {20:4d}  {f'{e[0]:.0f}/{e[1]:.0f}/{e[2]:.0f}':>20s}  "
            f"{f'{pe[0]}/{pe[1]}/{pe[2]}':>18s}  {f'{fb[0]}/{fb[1]}/{fb[2]}':>18s}  "
            f"{' '.join(f'{c:2.0f}' for c in paper['transitions']):>20s}  -  "
            f"{' '.join(f'{c:2.0f}' for c in paper['unique']):>15s}  -"
        )
        if not rows:
            continue
        ep = np.array([r.epochs for r in rows])
        pes = np.array([r.pe for r in rows])
        fbs = np.array([r.fb_ratio for r in rows])
        tr = [min(r.transitions, 4) for r in rows]
        un = [r.unique for r in rows]
        lines.append(
            f"{condition:10s} {'ours':6s} {len(rows):4d}  {f'{ep.min()}/{ep.max()}/{ep.mean():.0f}':>20s}  "
            f"{f'{pes.min():.1f}/{pes.max():.1f}/{pes.mean():.1f}':>18s}  "
            f"{f'{fbs.min():.2f}/{fbs.max():.2f}/{fbs.mean():.2f}':>18s}  "
            f"{' '.join(f'{c:2d}' for c in _counts(tr, 0, 5)):>23s}  "
            f"{' '.join(f'{c:2d}' for c in _counts(un, 1, 4)):>15s}  {sum(r.converged for r in rows)}/{len(rows)}"
        )
    return "\n".join(lines)
