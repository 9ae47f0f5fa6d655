"""Real ground: elevation models, no-fly zones and geofences, and the files users open elsewhere."""
