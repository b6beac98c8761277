"""Package faces that import on first use.

A package's ``__init__`` names its verbs (``__all__``) without importing the modules behind
them, so that ``pfsm --help`` and a light ``import`` do not pay for scipy, pandas or pymunk
(PEP 562 module ``__getattr__``).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from typing import Any

__all__ = ["lazy_exports"]


def lazy_exports(package: str, exports: Mapping[str, str]
                 ) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package`` exporting ``{name: module}``.

    ``module`` is absolute (``"pfsm.chain"``) or relative to the package (``".chain"``).
    """

    def __getattr__(name: str) -> Any:
        target = exports.get(name)
        if target is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(target, package), name)
        importlib.import_module(package).__dict__[name] = value  # later look-ups skip this
        return value

    def __dir__() -> list[str]:
        return sorted(set(exports) | set(importlib.import_module(package).__dict__))

    return __getattr__, __dir__
