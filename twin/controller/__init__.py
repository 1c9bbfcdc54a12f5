"""Stage 6: controllers — from an estimate to coil currents (open-loop programmes, PI)."""
