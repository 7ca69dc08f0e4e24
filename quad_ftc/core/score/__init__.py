"""The scorecard of a flight log: every metric's one definition, fault events, the outcome.

Imports config, model and sim below it.
"""
