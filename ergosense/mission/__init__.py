"""Closed-loop missions (SPEC 10): measure, update the belief, replan the remaining horizon."""

from .belief import MapBelief
from .loop import Mission, RoundRecord, past_statistics, run_mission
from .settings import MissionSettings

__all__ = ["MapBelief", "Mission", "MissionSettings", "RoundRecord", "past_statistics",
           "run_mission"]
