"""What both ends of a MAVLink link share: PX4's facts and quirks, MAVLink framing, geodesy and frames.

The only part of :mod:`gcs` that :mod:`sim` imports. Nothing here opens a socket or knows a formation.
"""
