"""Moved: the shield is its own package now, :mod:`ephemeral.shield`.

The old names still resolve here, with a :class:`DeprecationWarning` that names their home
(the rules in :mod:`ephemeral.shield.binary`, :mod:`~ephemeral.shield.graded`,
:mod:`~ephemeral.shield.inferred` and :mod:`~ephemeral.shield.escape`, the parameters in
:mod:`ephemeral.shield.params`).
"""

from __future__ import annotations

from ephemeral._deprecated import moved

__getattr__ = moved(
    __name__,
    {
        "ShieldParams": "ephemeral.shield:ShieldParams",
        "neighbour_classes": "ephemeral.shield:neighbour_classes",
        "shield_escape": "ephemeral.shield:shield_escape",
        "shield_free": "ephemeral.shield:shield_free",
        "shield_graded": "ephemeral.shield:shield_graded",
        "shield_inferred": "ephemeral.shield:shield_inferred",
        "shield_setpoint": "ephemeral.shield:shield_setpoint",
    },
)
