"""Files in and out: QGroundControl ``.plan``, plan outputs, grids and heightmaps, shape specifications."""
