"""Integer-only inverse kinematics of the firmware (network + FK + refinement).

Public API: ``from firmware_sim.firmware.ik.solver import IkSolver, IkSolution,
TableMismatchError``. Tables come from ``firmware_sim/generated/ik_tables_<arm>.py``
(``armctl export``).
"""
