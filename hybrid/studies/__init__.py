"""Validation studies: functions that compute the validation figures (README, docs/validation.md) and return numbers."""
