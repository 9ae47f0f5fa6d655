"""The fleets in a browser: a small aiohttp server, one more client of the bus (``fm2gcs web``)."""
