"""The one thin adapter around stormpy (Storm's Python bindings, 2.0).

Everything in the toolkit that talks to Storm goes through this module; ``stormpy`` is imported
lazily, and a missing installation raises :class:`~pfsm.errors.DependencyMissing`.

- :func:`build_from_drn`, :func:`build_from_prism`: a sparse model from a file;
- :func:`build_dtmc`: a sparse DTMC from an in-memory matrix, labels and state rewards;
- :func:`build_from_chain`: the same for a :class:`pfsm.chain.Chain`, with the auxiliary start
  state that :mod:`pfsm.export` writes, so both give identical numbers;
- :func:`check`: a PCTL property, its value at the single initial state (or at all states).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pfsm.errors import DependencyMissing, InvalidProperty, PfsmError

__all__ = [
    "stormpy_module",
    "build_from_drn",
    "build_from_prism",
    "build_dtmc",
    "build_from_chain",
    "parse_property",
    "check",
    "check_all_states",
    "set_quiet",
    "precise_environment",
    "model_names",
    "ensure_labels",
    "check_initial",
]


def stormpy_module() -> Any:
    """Import stormpy, or raise :class:`DependencyMissing` with how to get it."""
    try:
        import stormpy
    except ImportError as exc:
        raise DependencyMissing(
            "stormpy (Storm's Python bindings) is not installed; `pip install stormpy` "
            "(needed for model checking and Storm cross-checks)"
        ) from exc
    return stormpy


def _existing(path: str | Path, what: str) -> str:
    p = Path(path)
    if not p.is_file():
        raise PfsmError(f"{what} file {str(p)!r} does not exist")
    return str(p)


def build_from_drn(path: str | Path) -> Any:
    """A sparse model from Storm's explicit DRN format."""
    sp = stormpy_module()
    try:
        return sp.build_model_from_drn(_existing(path, "DRN"))
    except RuntimeError as exc:
        raise PfsmError(f"Storm could not read the DRN file {str(path)!r}: {exc}") from None


def build_from_prism(path: str | Path) -> Any:
    """A sparse model from a PRISM-language file, with all its labels and reward models."""
    sp = stormpy_module()
    try:
        program = sp.parse_prism_program(_existing(path, "PRISM"))
        return sp.build_model(program)
    except RuntimeError as exc:
        raise PfsmError(f"Storm could not read the PRISM file {str(path)!r}: {exc}") from None


def build_dtmc(P: Any, labels: Mapping[str, Sequence[bool] | np.ndarray], *,
               state_rewards: Mapping[str, Sequence[float] | np.ndarray] | None = None,
               initial: int | Sequence[int] = 0) -> Any:
    """A sparse Storm DTMC from a transition matrix, labels and state rewards, in memory.

    Parameters
    ----------
    P : ``(n, n)`` row-stochastic matrix, dense numpy or ``scipy.sparse``.
    labels : label name -> ``(n,)`` booleans (``init`` is added from ``initial``).
    state_rewards : reward model name -> ``(n,)`` state rewards.
    initial : initial state index (or indices).
    """
    sp = stormpy_module()
    from stormpy import datastructures, models

    try:
        from scipy import sparse

        is_sparse = sparse.issparse(P)
    except ImportError:  # pragma: no cover - scipy is a hard dependency
        is_sparse = False
    if is_sparse:
        coo = P.tocoo()
        n = P.shape[0]
        order = np.lexsort((coo.col, coo.row))
        rows, cols, vals = coo.row[order], coo.col[order], coo.data[order]
        builder = datastructures.SparseMatrixBuilder(rows=n, columns=n, entries=len(vals))
        builder.add_next_values(rows.tolist(), cols.tolist(), vals.tolist(), [])
        matrix = builder.build()
    else:
        P = np.asarray(P, dtype=float)
        n = P.shape[0]
        matrix = datastructures.build_sparse_matrix(P)
    labeling = models.StateLabeling(n)
    init = [initial] if isinstance(initial, (int, np.integer)) else list(initial)
    labeling.add_label("init")
    for i in init:
        labeling.add_label_to_state("init", int(i))
    for name, mask in labels.items():
        labeling.add_label(name)
        for i in np.flatnonzero(np.asarray(mask, dtype=bool)):
            labeling.add_label_to_state(name, int(i))
    rewards = {
        name: models.SparseRewardModel(optional_state_reward_vector=[float(x) for x in vec])
        for name, vec in (state_rewards or {}).items()
    }
    components = models.SparseModelComponents(
        transition_matrix=matrix, state_labeling=labeling, reward_models=rewards
    )
    del sp
    return models.SparseDtmc(components)


def build_from_chain(chain: Any) -> Any:
    """The product chain as a Storm DTMC, with the auxiliary start state of the export (0)."""
    n = chain.n_states
    P = np.zeros((n + 1, n + 1))
    P[0, 1:] = chain.initial
    P[1:, 1:] = chain.P
    labels = {name: np.concatenate([[False], mask]) for name, mask in chain.labels.items()}
    return build_dtmc(P, labels, state_rewards={"cost": np.concatenate([[0.0], chain.reward])},
                      initial=0)


def parse_property(prop: str) -> Any:
    """Parse one PCTL property (PRISM syntax); :class:`InvalidProperty` if it does not parse."""
    sp = stormpy_module()
    try:
        props = sp.parse_properties(prop)
    except RuntimeError as exc:
        raise InvalidProperty(f"property {prop!r} does not parse: {exc}") from None
    if len(props) != 1:
        raise InvalidProperty(f"{prop!r} holds {len(props)} properties; give exactly one")
    return props[0]


def _run(model: Any, prop: str, only_initial: bool, environment: Any = None) -> Any:
    sp = stormpy_module()
    formula = parse_property(prop)
    kwargs = {} if environment is None else {"environment": environment}
    try:
        return sp.model_checking(model, formula, only_initial_states=only_initial, **kwargs)
    except RuntimeError as exc:
        raise InvalidProperty(f"Storm cannot check {prop!r} on this model: {exc}") from None


def check(model: Any, prop: str) -> float:
    """The value of ``prop`` at the model's single initial state.

    Quantitative properties give their number; qualitative ones 1.0 (holds) or 0.0.
    """
    return float(check_initial(model, prop))


def check_all_states(model: Any, prop: str, *, environment: Any = None) -> np.ndarray:
    """``(n,)`` values of a quantitative ``prop`` at every state of the model (with
    ``environment``, e.g. :func:`precise_environment`, Storm solves with those settings)."""
    result = _run(model, prop, False, environment)
    return np.array([float(result.get_value(i)) for i in range(model.nr_states)])


# --------------------------------------------------------------------------- checking for verify
# Quiet logging, a precise environment for unbounded properties, the label and reward names of a
# model, and a check that also reads qualitative results and takes an environment.


def set_quiet() -> None:
    """Silence Storm's own log (it writes ``ERROR (...)`` lines to **stdout**, which would break
    ``--json``); the errors still reach Python as exceptions with the same text."""
    stormpy_module()
    from stormpy import developer

    developer.set_log_level(developer.LogLevel.OFF)


def precise_environment() -> Any:
    """An environment precise enough to compare unbounded properties with exact linear solves.

    Storm's default (:func:`stormpy.environments.default`) is sound value iteration to a
    relative 1e-6, too coarse for ``P=? [ F "done" ]`` or ``T=? [ F "done" ]`` against a linear
    solve.  This is a **direct** solver, Storm's state elimination, exact up to rounding (on
    random product chains within 1e-13 of numpy's solve, where Eigen's and gmm's default
    iterative solvers were off by 1e-7; sound value iteration to a relative 1e-12 did not finish
    in minutes on a 3-slot FSM with an expected completion time of 3,000 steps).
    """
    sp = stormpy_module()
    from stormpy import environments

    env = sp.Environment()
    env.solver().set_linear_equation_solver_type(environments.EquationSolverType.ELIMINATION)
    return env


def model_names(model: Any) -> tuple[frozenset[str], frozenset[str]]:
    """The state labels and the reward model names of a Storm model."""
    labels = frozenset(model.labeling.get_labels())
    rewards = frozenset(model.reward_models)
    return labels, rewards


def ensure_labels(model: Any, names: Sequence[str]) -> None:
    """Declare every label of ``names`` on ``model``, empty where it is missing.

    A DRN file names a label only on the states that carry it, so a label no state has (no
    reachable collision, say) is unknown to a model read back from the file.
    """
    have = set(model.labeling.get_labels())
    for name in names:
        if name not in have:
            model.labeling.add_label(name)


def check_initial(model: Any, prop: str, *, environment: Any = None) -> float | bool:
    """The value of ``prop`` at the model's single initial state.

    Quantitative properties give a float, qualitative ones (``P>=0.9 [ ... ]``) a bool.  With
    ``environment`` (e.g. :func:`precise_environment`) Storm solves with those settings.
    """
    sp = stormpy_module()
    inits = list(model.initial_states)
    if len(inits) != 1:
        raise PfsmError(f"the model has {len(inits)} initial states; check_initial needs one")
    formula = parse_property(prop)
    kwargs = {"only_initial_states": True}
    if environment is not None:
        kwargs["environment"] = environment
    try:
        result = sp.model_checking(model, formula, **kwargs)
    except RuntimeError as exc:
        raise InvalidProperty(f"Storm cannot check {prop!r} on this model: {exc}") from None
    if result.is_quantitative():
        return float(result.get_value(inits[0]))
    return bool(result[inits[0]])
