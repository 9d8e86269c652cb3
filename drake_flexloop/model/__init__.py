"""Model data and physics core: parameters, the compiled rig, link bases,
kinematics, dynamics (numpy reference and compiled kernel), the rigid
task-space model and the modal analysis of eq. (22).

Plain numpy; nothing here builds a Drake system. Imports point only within
this sub-package.
"""
