"""The decision of the seed's Sections 3-4: cost terms, candidate set and search, neighbourhoods."""

from ephemeral.decision.candidates import (
    ChannelLayout,
    Selection,
    candidate_set,
    linear_change,
    oracle_change,
    select,
    select_linear,
)
from ephemeral.decision.channels import assign_channels
from ephemeral.decision.costs import CostModel, CostWeights, equilibrium_distance, total_cost
from ephemeral.decision.neighbourhood import metric_neighbourhood, topological_neighbourhood

__all__ = [
    "ChannelLayout",
    "CostModel",
    "CostWeights",
    "Selection",
    "assign_channels",
    "candidate_set",
    "equilibrium_distance",
    "linear_change",
    "metric_neighbourhood",
    "oracle_change",
    "select",
    "select_linear",
    "topological_neighbourhood",
    "total_cost",
]
