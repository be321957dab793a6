"""Optics models between the scene and the sensor: the band-pass filter (angle of incidence)."""
