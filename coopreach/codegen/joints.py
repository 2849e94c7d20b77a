"""The Pinocchio joint types the generated dynamics handle (no CasADi: cheap to import)."""

from __future__ import annotations

REVOLUTE = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0),
            "JointModelRZ": (0.0, 0.0, 1.0)}
"""Revolute joints about a coordinate axis, with their axis."""
PRISMATIC = {"JointModelPX": (1.0, 0.0, 0.0), "JointModelPY": (0.0, 1.0, 0.0),
             "JointModelPZ": (0.0, 0.0, 1.0)}
"""Prismatic joints along a coordinate axis, with their axis."""
UNALIGNED = {"JointModelRevoluteUnaligned": "revolute",
             "JointModelPrismaticUnaligned": "prismatic"}
"""Joints about or along any unit axis (read from the joint), with their kind."""
SUPPORTED = (*REVOLUTE, *PRISMATIC, *UNALIGNED)
"""Pinocchio joint types the generated dynamics handle."""
