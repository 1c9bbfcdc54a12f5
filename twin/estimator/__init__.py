"""Stage 5: estimators — what the tube's pose is believed to be (model, sensors, fusion)."""
