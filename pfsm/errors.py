"""The one error hierarchy of the toolkit.

Every error a user can cause derives from :class:`PfsmError`; the command line turns any of
them into a single line on stderr and exit status 2.  Messages say what was given, what is
allowed and where (vector position, column, line).
"""

from __future__ import annotations

__all__ = [
    "PfsmError",
    "InvalidVector",
    "InvalidShape",
    "InvalidScenario",
    "InvalidArena",
    "InvalidParams",
    "InvalidLog",
    "InvalidProperty",
    "InvalidCheckpoint",
    "InvalidSeed",
    "InvalidHorizon",
    "InvalidOutput",
    "NotStochastic",
    "DependencyMissing",
    "SimulationError",
    "SynthesisError",
    "Unsatisfiable",
]


class PfsmError(Exception):
    """Base class of every error the toolkit raises on purpose."""


class InvalidVector(PfsmError, ValueError):
    """An FSM vector that does not fit its shape or the grammar."""


class InvalidShape(PfsmError, ValueError):
    """An FSM shape ``(N_S, N_C, N_BP, N_CP)`` outside what the grammar allows."""


class InvalidScenario(PfsmError, ValueError):
    """A scenario file or value that is missing, malformed or physically impossible."""


class InvalidArena(PfsmError, ValueError):
    """An arena file that does not parse or describes an impossible arena."""


class InvalidParams(PfsmError, ValueError):
    """A microscopic parameter set or calibration file that cannot be used."""


class InvalidLog(PfsmError, ValueError):
    """A log (Khepera IV or pymunk) that does not follow the log schema of ``docs/cli.md``."""


class InvalidProperty(PfsmError, ValueError):
    """A PCTL property that does not parse or names an unknown label or reward."""


class InvalidCheckpoint(PfsmError, ValueError):
    """A checkpoint that is corrupted or belongs to another run."""


class InvalidSeed(PfsmError, ValueError):
    """A seed that is neither a non-negative integer, a numpy Generator nor ``None``."""


class InvalidHorizon(InvalidParams):
    """A horizon that is not a positive number of seconds or covers less than one step."""


class InvalidOutput(PfsmError, ValueError):
    """An output path that cannot be written (a directory, a missing or read-only folder)."""


class NotStochastic(PfsmError, ValueError):
    """A Markov chain whose rows do not sum to one, or that has negative entries."""


class DependencyMissing(PfsmError, RuntimeError):
    """An optional heavy dependency (graphviz ``dot``, stormpy, dask) is not available."""


class SimulationError(PfsmError, RuntimeError):
    """The submicroscopic simulator was asked for something it cannot do."""


class SynthesisError(PfsmError, ValueError):
    """A synthesis request that cannot run (unknown approach, impossible budget, ...)."""


class Unsatisfiable(PfsmError, ValueError):
    """Requirements that no FSM of an exhaustively searched space meets."""
