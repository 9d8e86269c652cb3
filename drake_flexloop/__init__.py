"""Two flexible arms holding one rigid payload, after Damaren (IJRR 2000).

The package models the closed-loop planar rig of the paper with Drake:
parameters (:mod:`drake_flexloop.model.params`), beam bases, kinematics, dynamics,
modal analysis, passivity analysis and Drake systems. Submodules are not
imported here, so ``import drake_flexloop`` stays cheap.
"""

__version__ = "0.1.0"
