"""Condition metrics, features, the calibrated classifier and the analysis pipeline."""
