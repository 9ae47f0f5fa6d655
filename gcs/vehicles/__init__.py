"""One vehicle's conversation: the UDP link, telemetry, commands, missions, parameters, offboard
streaming and the tlog. Knows nothing of formations or of the planner."""
