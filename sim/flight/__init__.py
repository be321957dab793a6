"""Flight simulation: the landing flown against the true plane, contact of the feet with it."""
