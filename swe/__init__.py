"""Analytical shallow-water dam-break solutions: Ritter (dry bed) and Stoker (wet bed)."""
from swe.config import SWESettings
from swe.dambreak import G, DamBreak, intermediate_depth

__all__ = ["DamBreak", "G", "SWESettings", "intermediate_depth"]
