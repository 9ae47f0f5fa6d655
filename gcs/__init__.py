"""fm2gcs ground station.

Parts, and the direction of their imports (an arrow reads "imports"):
``cli -> report, flight, files -> vehicles -> protocol``; ``flight -> planner``; ``sim -> protocol``.
"""
