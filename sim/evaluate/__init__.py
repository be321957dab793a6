"""Scoring the algorithms on rendered frames: detector replay, matching, the gate, sweeps, the hover experiment, the demo."""
