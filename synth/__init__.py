"""Design: MDPSO + OCBA synthesis of FSMs on both levels, campaigns (``docs/synthesis.md``)."""

from pfsm.lazy import lazy_exports

_EXPORTS = {
    "run_approach": ".approaches",
    "APPROACHES": ".approaches",
    "run_campaign": ".campaign",
    "CampaignSettings": ".campaign",
}
__all__ = list(_EXPORTS)
__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS)
