"""Figures and run reports: flights, reproductions of the paper, plans, replays, the status view."""
