"""A rig as sma_msgs/Rig carries it: its source, and the rig keys with their values as
parallel arrays (the keys of ``sma_core.rig.RIG_KEYS``; not all are message field names)."""

from __future__ import annotations

from ..rig import RIG_KEYS, Rig, RigError


def rig_fields(rig: Rig) -> tuple[str, list[str], list[float]]:
    """(source, keys, values) of a rig."""
    return str(rig.source), list(RIG_KEYS), [float(getattr(rig, k)) for k in RIG_KEYS]


def rig_from_fields(source: str, keys, values, default_source: str = "the driver") -> Rig:
    """The Rig of (source, keys, values); RigError naming a bad key or value."""
    keys, values = list(keys), list(values)
    if len(keys) != len(values):
        raise RigError(f"{source}: {len(keys)} keys but {len(values)} values")
    return Rig.from_mapping(dict(zip(keys, map(float, values))), source=source or default_source)
