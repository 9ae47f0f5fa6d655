"""The ground-station service (``fm2gcs serve``): the fleet on an MQTT bus, requests in, answers out."""
