"""The probabilistic world model: world reasoning, Bayesian filtering, attribute beliefs, EOI reports, belief map."""

from .attributes import AttributeBelief, ConfusionModel, MeanScores, default_colour_model, default_type_model
from .belief import AOIBeliefs, BeliefMap, CoverageMap
from .kalman import GATE_CHI2_3D_99, PositionFilter
from .knowledge import AOIArea, WorldKnowledge
from .model import WorldModel, WorldModelConfig, WorldObject
from .reasoning import DEFAULT_RULES, RuleResult, apply_rules
from .reports import Report

__all__ = [
    "AOIArea", "AOIBeliefs", "AttributeBelief", "BeliefMap", "ConfusionModel", "CoverageMap", "DEFAULT_RULES", "GATE_CHI2_3D_99",
    "MeanScores", "PositionFilter", "Report", "RuleResult", "WorldKnowledge", "WorldModel", "WorldModelConfig",
    "WorldObject", "apply_rules", "default_colour_model", "default_type_model",
]
