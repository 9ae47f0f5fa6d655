"""Flying a formation plan: preflight, transfers, streaming in step, the safety watch and the safe end."""
