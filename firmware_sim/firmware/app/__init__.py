"""The firmware application: integer only, written against `firmware_sim.hal.interfaces`."""
