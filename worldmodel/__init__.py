"""The probabilistic world model: world reasoning, Bayesian filtering, attribute beliefs, EOI reports, belief map."""

from .attributes import AttributeBelief, ConfusionModel, MeanScores, default_colour_model, default_type_model
from .belief import AOIBeliefs, BeliefMap, CoverageMap
from .calibration import CalibrationError, attribute_models, load_calibration
from .kalman import GATE_CHI2_3D_99, PositionFilter
from .knowledge import AOIArea, WorldKnowledge
from .model import WorldModel, WorldModelConfig, WorldObject
from .reasoning import DEFAULT_RULES, RuleResult, apply_rules
from .reports import Report

__all__ = [
    "AOIArea", "AOIBeliefs", "AttributeBelief", "BeliefMap", "CalibrationError", "ConfusionModel", "CoverageMap", "DEFAULT_RULES", "GATE_CHI2_3D_99",
    "MeanScores", "PositionFilter", "Report", "RuleResult", "WorldKnowledge", "WorldModel", "WorldModelConfig",
    "WorldObject", "apply_rules", "attribute_models", "default_colour_model", "default_type_model", "load_calibration",
]
