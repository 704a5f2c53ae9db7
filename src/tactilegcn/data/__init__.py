"""Data: the dataset's download and schema, the sensor's geometry, graph caches, session drift."""
