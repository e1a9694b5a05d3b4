"""kt: knowledge transfer for learning robot kinematics (Makondo & Rosman, 2019)."""

__version__ = "0.1.0"
