"""The simulator: scene description, Mitsuba rendering, sensor model, flight, datasets, CLI."""
