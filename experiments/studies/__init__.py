"""The named experiments. Each module gives ``NAME``, ``TITLE``, ``add_arguments``, ``build_specs``,
``protocol`` and ``report`` (and optionally ``waves``/``prune`` to run in dependent waves)."""

from experiments.studies import compare, flight, relay, scale, switch

STUDIES = {"compare": compare, "switch": switch, "relay": relay, "flight": flight, "scale": scale}

__all__ = ["STUDIES"]
