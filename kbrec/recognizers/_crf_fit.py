"""How the CRF's staged training chooses what it learns: grouped validation folds, L-BFGS runs that say when they
stop early, the regularisation of the unary and pairwise parts chosen on held-out scenes, and the temperature that
calibrates the probabilities.

Why staged: pseudo-likelihood conditions each node on its neighbours' *true* labels, which on dense graphs (real
rooms: 4.5 edges per object) say more than anything a test scene offers, so jointly trained pairwise weights grow
until they swamp the unary part (the CRF then lost 20 points to a logistic regression on the same features). Here
the unary part is fitted first, on its own; the pairwise part then learns what context adds to it, with its
strength chosen by the accuracy of real inference on held-out scenes, and "no context" is one of the candidates:
where context does not pay on held-out scenes, the model has none and says so.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize, minimize_scalar
from scipy.special import log_softmax

from kbrec._errors import ConvergenceWarning

__all__ = ["L2_PAIRWISE_GRID", "L2_UNARY_GRID", "STRENGTH_GRID", "Selection", "choose_strength", "fit_temperature",
           "lbfgs", "validation_folds"]

L2_UNARY_GRID = (1e-1, 3e-2, 1e-2, 3e-3, 1e-3)
"""L2 strengths tried for the unary part, strongest first (each run starts from the previous one's weights)."""
L2_PAIRWISE_GRID = (1.0, 0.3, 0.1, 0.03, 0.01)
"""L2 strengths tried for the pairwise part, strongest first."""
STRENGTH_GRID = (0.0, 0.125, 0.25, 0.375, 0.5, 0.75, 1.0, 1.5, 2.0)
"""Strengths tried for a stated co-occurrence bias (``cooccurrence='stated'``): the factor on the ontology's
neighbour affinities. Below 1 because an object's neighbours are not independent witnesses of its class (a bottle
next to five bottles is not five times the evidence)."""
_LARGE = 200        # training sets of at least this many scenes validate on one held-out fifth, smaller ones 3-fold
_MIN_GROUPS = 4     # fewer groups than this cannot be split into training and validation: defaults are used
_GTOL = 1e-4       # the loss is a mean log-loss (about 1): gradients below this change no prediction
_SMALL_FOLDS = 5    # small training sets: each validation model sees 4/5 of them, so the strengths it picks fit all


@dataclass
class Selection:
    """What validation chose, and what it saw: accuracies per candidate on the held-out scenes."""

    l2_unary: float
    l2_pairwise: float | None          # None: no context (the pairwise part is zero)
    temperature: float = 1.0
    folds: int = 0
    unary_accuracy: dict[float, float] = field(default_factory=dict)
    context_accuracy: dict[float, float] = field(default_factory=dict)
    lbfgs_warnings: list[str] = field(default_factory=list)
    strength: float | None = None      # the stated co-occurrence bias's strength (cooccurrence='stated'), else None
    strength_accuracy: dict[float, float] = field(default_factory=dict)
    strength_loss: dict[float, float] = field(default_factory=dict)
    strength_chosen_on: str = ""

    @property
    def context_pays(self) -> bool:
        return self.l2_pairwise is not None

    def to_json(self) -> dict:
        return {"l2_unary": self.l2_unary, "l2_pairwise": self.l2_pairwise, "temperature": self.temperature,
                "folds": self.folds, "unary_accuracy": {repr(k): v for k, v in self.unary_accuracy.items()},
                "context_accuracy": {repr(k): v for k, v in self.context_accuracy.items()},
                "strength": self.strength,
                "strength_accuracy": {repr(k): v for k, v in self.strength_accuracy.items()},
                "strength_loss": {repr(k): v for k, v in self.strength_loss.items()},
                "strength_chosen_on": self.strength_chosen_on}

    def summary(self) -> str:
        if not self.folds:
            return f"no validation (too few scenes or groups): L2 {self.l2_unary:g} unary, context as fixed"
        best_unary = self.unary_accuracy.get(self.l2_unary, float("nan"))
        text = f"validated on {self.folds} held-out fold(s): unary L2 {self.l2_unary:g} ({100 * best_unary:.1f} %)"
        if self.context_accuracy:
            best = max(self.context_accuracy.items(), key=lambda kv: kv[1])
            if self.context_pays:
                text += (f", context L2 {self.l2_pairwise:g} ({100 * self.context_accuracy[self.l2_pairwise]:.1f} %, "
                         f"{100 * (self.context_accuracy[self.l2_pairwise] - best_unary):+.1f} points over no context)")
            else:
                text += (f"; context does not pay on held-out scenes (best {100 * best[1]:.1f} % at L2 {best[0]:g}), so "
                         "the model has none")
        if self.strength is not None:
            text += f"; stated co-occurrence at strength {self.strength:g}" + (
                f" ({self.strength_chosen_on})" if self.strength_chosen_on else "")
        return text + f"; temperature {self.temperature:.2f}"


def validation_folds(node_ptr: NDArray[np.int64], groups: NDArray | None,
                     rng: np.random.Generator) -> list[NDArray[np.bool_]]:
    """Scene masks of the validation folds: groups (e.g. rooms) stay whole; one held-out fifth of the groups for large
    training sets, five folds for small ones, none when there are fewer than ``_MIN_GROUPS`` groups."""
    n_scenes = len(node_ptr) - 1
    keys = np.arange(n_scenes) if groups is None else np.unique(np.asarray(groups).astype(str), return_inverse=True)[1]
    n_groups = int(keys.max()) + 1 if n_scenes else 0
    if n_groups < _MIN_GROUPS:
        return []
    order = rng.permutation(n_groups)
    if n_scenes >= _LARGE:
        held = np.zeros(n_groups, bool)
        held[order[: max(1, n_groups // 5)]] = True
        return [held[keys]]
    n_folds = min(_SMALL_FOLDS, n_groups)
    fold_of = np.empty(n_groups, np.int64)
    fold_of[order] = np.arange(n_groups) % n_folds
    return [fold_of[keys] == f for f in range(n_folds)]


def lbfgs(objective: Callable, x0: NDArray[np.float64], max_iter: int, what: str,
          notes: list[str], bounds: list[tuple[float | None, float | None]] | None = None) -> tuple[NDArray[np.float64], int]:
    """Minimise with L-BFGS-B (``bounds`` per parameter, (0, 0) holding one at 0); a run that stops before
    converging is noted (with the solver's reason), not hidden."""
    res = minimize(objective, x0, jac=True, method="L-BFGS-B", bounds=bounds,
                   options={"maxiter": max_iter, "gtol": _GTOL})
    if res.status != 0:
        notes.append(f"{what}: L-BFGS-B stopped before converging after {res.nit} iterations ({res.message})")
    return res.x, int(res.nit)


def warn_lbfgs(notes: list[str]) -> None:
    """One ConvergenceWarning for the runs that did not converge, with the remedy."""
    if notes:
        warnings.warn(ConvergenceWarning(f"{len(notes)} of the training's L-BFGS runs did not converge, e.g. "
                                         f"{notes[0]}; raise max_iter"), stacklevel=3)


def fit_temperature(log_beliefs: NDArray[np.float64], labels: NDArray[np.int64]) -> float:
    """The temperature T that makes ``softmax(log_beliefs / T)`` best predict ``labels`` (least log-loss) on held-out
    nodes: a single number, so it changes how confident the model is, never which class it prefers."""
    if len(labels) == 0:
        return 1.0

    def loss(log_t: float) -> float:
        return float(-np.mean(log_softmax(log_beliefs / np.exp(log_t), axis=1)[np.arange(len(labels)), labels]))

    res = minimize_scalar(loss, bounds=(np.log(0.05), np.log(20.0)), method="bounded")
    return float(np.exp(res.x))


def choose_strength(evaluate: Callable[[float], tuple[NDArray[np.int64], NDArray[np.float64]]],
                    labels: NDArray[np.int64]) -> tuple[float, float, dict[float, float], dict[float, float]]:
    """The strength of :data:`STRENGTH_GRID` whose held-out predictions are right most often, as the context's
    regularisation is chosen (``evaluate(strength)``: MAP labels and log-marginals of the held-out nodes); among
    equally accurate ones the one whose marginals, calibrated by their own temperature, give ``labels`` the least
    log-loss, then the weaker. The log-loss alone is no guide here: loopy belief propagation over-counts
    neighbours that see each other, so the marginals of any real coupling are over-confident, and one
    temperature cannot undo that scene by scene. Returns the strength, its temperature, and every candidate's
    accuracy and loss."""
    accuracy, losses, temperatures = {}, {}, {}
    rows = np.arange(len(labels))
    for s in STRENGTH_GRID:
        predicted, z = evaluate(s)
        t = fit_temperature(z, labels)
        accuracy[s] = float(np.mean(predicted == labels)) if len(labels) else 0.0
        losses[s] = float(-np.mean(log_softmax(z / t, axis=1)[rows, labels])) if len(labels) else 0.0
        temperatures[s] = t
    best = min(STRENGTH_GRID, key=lambda s: (-round(accuracy[s], 12), round(losses[s], 12), s))
    return best, temperatures[best], accuracy, losses
