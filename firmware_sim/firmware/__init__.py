"""The firmware: `app` (integer application over the HAL), `link` (framing), `ik` (solver)."""
