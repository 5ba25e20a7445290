"""Dynamic models of the acceleration phase: prismatic, baton and rhomboid linkage."""

from .takeoff import DELAYED, IDEALISED, PREMATURE, classify_takeoff

__all__ = ["classify_takeoff", "PREMATURE", "IDEALISED", "DELAYED"]
