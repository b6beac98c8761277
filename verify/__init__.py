"""Verification: structural findings, PCTL through Storm, sensitivities (``docs/verification.md``)."""

from pfsm.lazy import lazy_exports

_EXPORTS = {
    "verify_fsm": ".report",
    "VerificationResult": ".report",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
