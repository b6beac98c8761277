"""The approaches A1, A2, A3 (the paper's, Sec. III-B) and A3x (this project's), as stages.

- **A1** — the whole vector (16 values for the default shape) with PSO-OCBA in the
  submicroscopic model (pymunk), one stage ``full``.
- **A2** — stage ``discrete``: the discrete part ``B D C`` in the submicroscopic model, each
  candidate completed by behaviour (:func:`pfsm.grammar.default_continuous`); stage
  ``continuous``: the continuous part ``A_B A_C`` in the
  submicroscopic model with that discrete part frozen.
- **A3** — stage ``discrete``: the discrete part with PSO-OCBA on the Monte-Carlo microscopic
  model, one run per evaluation (level ``micro-mc``); stage ``continuous`` as in A2.
- **A3x** — stage ``discrete``: every discrete vector ranked exactly on the microscopic model
  (:func:`pfsm.rank.rank_all`, level ``micro-exact``; for shapes too large to enumerate, MDPSO
  without replications on the exact evaluator); stage ``screen``: OCBA over the ``top_k`` best
  distinct structures in pymunk with the default continuous part (the exact ranking is exact for
  the *model*, and the model may order close structures differently from pymunk); stage
  ``continuous`` on the winner, as in A2.
- **A4** -- stage ``calibrate``: the parameter file's response surfaces (:mod:`pfsm.surfaces`),
  reused when it has them, else calibrated from pymunk on a small space-filling design
  (:mod:`calibrate.surfaces`; the episodes are counted apart from the evaluations); stage
  ``discrete``: the exact ranking, as A3x's; stage ``full``: MDPSO without replications over the
  **whole** vector on the exact calibrated model (level ``micro-exact``), its swarm started
  from the ranking's best structures with their defaults (:mod:`synth.fullmodel`), its best
  distinct designs then descended and polished on the model (:mod:`synth.polish`); stage
  ``screen``: OCBA in pymunk over the ``top_k`` best distinct designs it found (whole vectors);
  stage ``continuous`` (``paper`` only): a small PSO-OCBA refinement of the winner's continuous
  part in pymunk, started from it and from the defaults.  At ``quick``'s 100 evaluations the
  refinement changed the screen's winner by noise alone, and the screen chose better with all
  100 (docs/synthesis.md), so ``quick`` screens only.

Presets (:data:`PRESETS`): ``paper`` is Table III (particles by the paper's rule, which gives
Table III's 32 / 16, 8 / 16, 8 for the default shape); ``quick`` is scaled down so a whole A3x
run takes about a minute on two cores and A1 uses more than ten times as many submicroscopic
evaluations as A3x. :func:`resolve_stages` applies a preset and the overrides of a run and checks
that every budget pays for at least one iteration; :mod:`synth.approaches` runs the stages.
"""

from __future__ import annotations

__all__ = [
    "APPROACHES",
    "PRESETS",
    "STAGE_KINDS",
    "RANK_LIMIT",
    "StageSpec",
    "resolve_stages",
    "stage_space",
]

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from pfsm.errors import SynthesisError
from pfsm.grammar import DEFAULT_SHAPE, FsmShape, discrete_bounds, vector_bounds
from synth.mdpso import default_n_particles
from synth.ocba import OcbaSettings
from synth.space import SearchSpace

APPROACHES = ("A1", "A2", "A3", "A3x", "A4")
STAGE_KINDS = ("pso", "rank", "mdpso-exact", "screen", "calibrate", "mdpso-full")
#: Shapes with at most this many discrete vectors are ranked exhaustively in A3x.
RANK_LIMIT = 1_000_000


@dataclass(frozen=True)
class StageSpec:
    """One stage of an approach.

    Attributes
    ----------
    name : str
        ``full``, ``discrete``, ``screen`` or ``continuous``.
    level : str
        ``submicro``, ``micro-mc`` or ``micro-exact``.
    kind : str
        ``pso`` (PSO-OCBA), ``rank`` (exhaustive exact ranking), ``mdpso-exact`` (MDPSO without
        replications on the exact evaluator) or ``screen`` (OCBA over the best structures).
    part : str
        What the stage optimises: ``full``, ``discrete`` or ``continuous``.
    budget : int or None
        Evaluations (None for ``rank``, whose work is fixed).
    particles : int or None
        Swarm size (None: the paper's rule, one per dimension, doubled with discrete ones).
    top_k : int or None
        ``rank``/``mdpso-exact``/``mdpso-full``: structures (designs) handed on; ``screen``:
        candidates.
    design : tuple of int or None
        ``calibrate``: ``(points, episodes)`` of the space-filling design when the parameters
        have no surfaces (episodes per controller and point).
    model_prior : bool
        ``screen``: choose by estimates that lean on each design's exact model cost
        (:mod:`synth.model_prior`) instead of the sample means.
    polish : int
        ``mdpso-full``: evaluations of the polish on the model of each of the ``top_k`` designs
        the swarm hands on (:mod:`synth.polish`; 0: none), reserved from the stage's budget; a
        small budget cuts it (and the descent) so that the two take at most half and the
        swarm keeps its first iteration.
    descent : int
        ``mdpso-full``: evaluations of the descent of each design's discrete positions on the
        model, before its polish (:func:`synth.polish.descend`; 0: none), reserved from the
        stage's budget with the polish's; a small budget cuts both in proportion.
    """

    name: str
    level: str
    kind: str
    part: str
    budget: int | None = None
    particles: int | None = None
    top_k: int | None = None
    design: tuple[int, int] | None = None
    model_prior: bool = False
    polish: int = 0
    descent: int = 0

    def __post_init__(self) -> None:
        if self.kind not in STAGE_KINDS:
            raise SynthesisError(f"stage kind {self.kind!r}; allowed: {', '.join(STAGE_KINDS)}")

    def to_dict(self) -> dict:
        out = dataclasses.asdict(self)
        if out["design"] is None:  # the stages of A1-A3x keep their recorded form
            del out["design"]
        else:
            out["design"] = list(out["design"])
        for key in ("model_prior", "polish", "descent"):  # likewise
            if not out[key]:
                del out[key]
        return out


def _pso(name, level, part, budget, particles=None) -> StageSpec:
    return StageSpec(name, level, "pso", part, budget, particles)


#: Table III (``paper``) and the scaled-down ``quick`` preset. Particles None: the paper's rule.
PRESETS: dict[str, dict[str, tuple[StageSpec, ...]]] = {
    "paper": {
        "A1": (_pso("full", "submicro", "full", 4000),),
        "A2": (_pso("discrete", "submicro", "discrete", 2000),
               _pso("continuous", "submicro", "continuous", 1000)),
        "A3": (_pso("discrete", "micro-mc", "discrete", 40000),
               _pso("continuous", "submicro", "continuous", 1000)),
        "A3x": (StageSpec("discrete", "micro-exact", "rank", "discrete", 40000, None, 8),
                StageSpec("screen", "submicro", "screen", "discrete", 160, None, 8),
                _pso("continuous", "submicro", "continuous", 1000)),
        "A4": (StageSpec("calibrate", "calibration", "calibrate", "full", design=(16, 10)),
               StageSpec("discrete", "micro-exact", "rank", "discrete", 40000, None, 16),
               StageSpec("full", "micro-exact", "mdpso-full", "full", 20800, None, 8,
                         polish=100, descent=100),
               StageSpec("screen", "submicro", "screen", "full", 160, None, 8, model_prior=True),
               _pso("continuous", "submicro", "continuous", 240, 8)),
    },
    "quick": {
        "A1": (_pso("full", "submicro", "full", 2000),),
        "A2": (_pso("discrete", "submicro", "discrete", 640),
               _pso("continuous", "submicro", "continuous", 320)),
        "A3": (_pso("discrete", "micro-mc", "discrete", 8000),
               _pso("continuous", "submicro", "continuous", 144)),
        "A3x": (StageSpec("discrete", "micro-exact", "rank", "discrete", 2000, None, 6),
                StageSpec("screen", "submicro", "screen", "discrete", 40, None, 6),
                _pso("continuous", "submicro", "continuous", 144)),
        "A4": (StageSpec("calibrate", "calibration", "calibrate", "full", design=(8, 6)),
               StageSpec("discrete", "micro-exact", "rank", "discrete", 2000, None, 16),
               StageSpec("full", "micro-exact", "mdpso-full", "full", 3600, None, 6,
                         polish=40, descent=100),
               StageSpec("screen", "submicro", "screen", "full", 100, None, 6,
                         model_prior=True)),
    },
}


def _positive(name: str, v) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < 1:
        raise SynthesisError(f"{name} = {v!r}; allowed: an integer >= 1")
    return int(v)


def stage_space(part: str, shape: FsmShape) -> SearchSpace:
    """The search space of a stage that optimises ``part`` (``full``, ``discrete`` or
    ``continuous``) of vectors of ``shape``."""
    if part == "full":
        lower, upper, integrality = vector_bounds(shape)
    elif part == "discrete":
        lower, upper = discrete_bounds(shape)
        integrality = np.ones(lower.size, dtype=bool)
    else:
        lower, upper = np.zeros(shape.n_continuous), np.ones(shape.n_continuous)
        integrality = np.zeros(lower.size, dtype=bool)
    return SearchSpace.from_bounds((lower, upper), integrality)


def resolve_stages(approach: str, preset: str = "quick", *,
                   budget: int | Mapping[str, int] | None = None,
                   particles: int | Mapping[str, int] | None = None,
                   shape: FsmShape = DEFAULT_SHAPE) -> tuple[StageSpec, ...]:
    """The stages of an approach under a preset and overrides, checked.

    Parameters
    ----------
    approach : one of :data:`APPROACHES`
    preset : one of :data:`PRESETS`
    budget : int or mapping, optional
        An int sets the budget of the approach's **last** stage (its submicroscopic
        optimisation); a mapping ``{stage name: N}`` sets stages by name.
    particles : int or mapping, optional
        An int sets the swarm size of every PSO stage; a mapping sets stages by name.
    shape : FsmShape
        A3x ranks shapes of at most :data:`RANK_LIMIT` discrete vectors, and runs MDPSO on the
        exact evaluator (with the rank stage's budget) for larger ones.

    Raises
    ------
    SynthesisError
        Unknown approach, preset or stage name; a budget too small for one iteration.
    """
    if approach not in APPROACHES:
        raise SynthesisError(f"approach {approach!r} is unknown; allowed: {', '.join(APPROACHES)}")
    if preset not in PRESETS:
        raise SynthesisError(f"preset {preset!r} is unknown; allowed: {', '.join(PRESETS)}")
    stages = list(PRESETS[preset][approach])
    names = [s.name for s in stages]
    if approach in ("A3x", "A4"):
        from pfsm.rank import discrete_key_count

        i = names.index("discrete")
        if discrete_key_count(shape) > RANK_LIMIT:
            stages[i] = dataclasses.replace(stages[i], kind="mdpso-exact")
        else:
            stages[i] = dataclasses.replace(stages[i], budget=None)

    def overrides(value, what):
        if value is None:
            return {}
        if isinstance(value, Mapping):
            unknown = sorted(set(value) - set(names))
            if unknown:
                raise SynthesisError(
                    f"{what} for unknown stage(s) {', '.join(map(str, unknown))} of {approach}; "
                    f"its stages are {', '.join(names)}"
                )
            return {k: _positive(f"{what} of stage {k}", v) for k, v in value.items()}
        v = _positive(what, value)
        if what == "budget":
            return {names[-1]: v}
        return {s.name: v for s in stages if s.kind in ("pso", "mdpso-exact", "mdpso-full")}

    for k, v in overrides(budget, "budget").items():
        i = names.index(k)
        if stages[i].kind == "rank":
            raise SynthesisError(
                f"stage {k} of {approach} ranks every discrete vector exactly; it has no budget"
            )
        if stages[i].kind == "calibrate":
            raise SynthesisError(
                f"stage {k} of {approach} reuses or calibrates the response surfaces; its "
                "size is the design's, not a budget"
            )
        stages[i] = dataclasses.replace(stages[i], budget=v)
    for k, v in overrides(particles, "particles").items():
        i = names.index(k)
        if stages[i].kind not in ("pso", "mdpso-exact", "mdpso-full"):
            raise SynthesisError(f"stage {k} of {approach} has no swarm; particles do not apply")
        stages[i] = dataclasses.replace(stages[i], particles=v)
    # Resolve swarm sizes and check that every budget pays for at least one iteration.
    n0 = OcbaSettings().n0
    for i, s in enumerate(stages):
        if s.kind in ("pso", "mdpso-exact", "mdpso-full"):
            n_p = s.particles or default_n_particles(stage_space(s.part, shape))
            stages[i] = s = dataclasses.replace(s, particles=int(n_p))
            first = n_p * (n0 if s.kind == "pso" else 1)
            if s.budget < first:
                raise SynthesisError(
                    f"budget {s.budget} of stage {s.name} of {approach} allows no iteration; "
                    f"allowed: >= {first} ({'n0 = 2 evaluations of ' if s.kind == 'pso' else ''}"
                    f"{n_p} particles)"
                )
        elif s.kind == "screen":
            if s.budget < n0 * s.top_k:
                raise SynthesisError(
                    f"budget {s.budget} of stage screen of {approach} is too small; allowed: "
                    f">= {n0 * s.top_k} (n0 = 2 evaluations of {s.top_k} structures)"
                )
    return tuple(stages)
