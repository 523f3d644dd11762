"""Grounded language guidance: grasp facts -> sentences that state only those facts, and sentences -> facts."""

from dexgys.language.compose import GroundedGuidance, PhraseOptions, grounded_guidance
from dexgys.language.facts import APPROACHES, FINGERS, GRASP_TYPES, STATED_KEYS, GraspFacts
from dexgys.language.parse import ParsedGuidance, parse_guidance
from dexgys.language.tasks import tasks_for

__all__ = [
    "APPROACHES",
    "FINGERS",
    "GRASP_TYPES",
    "STATED_KEYS",
    "GraspFacts",
    "GroundedGuidance",
    "ParsedGuidance",
    "PhraseOptions",
    "grounded_guidance",
    "parse_guidance",
    "tasks_for",
]
