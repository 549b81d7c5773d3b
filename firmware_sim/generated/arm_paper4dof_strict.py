"""GENERATED from ik_net/arms/paper4dof-strict.toml by ik_net/export_arm.py. DO NOT EDIT.

Arm 'paper4dof-strict': factory-default firmware configuration as integers.
Units: um (lengths), mdeg (angles), mdeg/s, mdeg/s^2, us (servo pulses).
"""

ARM_NAME = 'paper4dof-strict'
ARM_HASH = '15b17f76cc8f58fc'
DOF = 4
THETA_OFFSET_MDEG = (0, 0, 0, 0)
LINK_D_UM = (0, 0, 0, 0)
LINK_A_UM = (0, 90000, 110000, 110000)
ALPHA_MDEG = (90000, 0, 0, 0)
LOWER_MDEG = (0, 0, 0, 0)
UPPER_MDEG = (90000, 60000, 60000, 60000)
HOME_MDEG = (45000, 30000, 30000, 30000)
MAX_SPEED_MDEG_S = (120000, 90000, 90000, 90000)
MAX_ACCEL_MDEG_S2 = (600000, 450000, 450000, 450000)
PULSE_AT_LOWER_US = (1000, 1167, 1833, 1167)
PULSE_AT_UPPER_US = (2000, 1833, 1167, 1833)
