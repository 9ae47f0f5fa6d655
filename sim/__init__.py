"""The built-in PX4-like MAVLink simulator: kinematic multicopters behind real UDP endpoints."""
