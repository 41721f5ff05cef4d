"""snake: planning and trial tool for cable-driven snake robots.

Layers (imports flow one way): ``cli`` -> ``hardware`` -> ``io`` -> ``core``.
"""

__version__ = "0.1.0"
