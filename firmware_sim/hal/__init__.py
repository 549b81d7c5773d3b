"""Hardware abstraction: `interfaces` (what the firmware sees) and the simulated board."""
