"""fm2gcs ground station: geodesy, PX4 protocol facts, vehicle links, missions, offboard, logs, CLI."""
