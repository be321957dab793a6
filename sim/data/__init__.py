"""Files on disk: the formats the project reads and writes, sequence writing, datasets, executors, provenance."""
