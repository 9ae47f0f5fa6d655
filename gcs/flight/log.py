"""What a flight flew: samples of every vehicle, planned against flown, and its events."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

@dataclass
class FlightLog:
    """What was flown: per vehicle, samples (plan time s, ENU m) of the flown and planned positions."""

    names: list[str]
    t_s: list[float] = field(default_factory=list)
    flown_enu_m: list[np.ndarray] = field(default_factory=list)      # each (n_vehicles, 3)
    planned_enu_m: list[np.ndarray] = field(default_factory=list)
    in_formation: list[bool] = field(default_factory=list)
    events: list[str] = field(default_factory=list)
    aborted: str | None = None
    landed_disarmed: list[bool] = field(default_factory=list)
    end_states: list[str] = field(default_factory=list)   # per vehicle, how it ended ("landed and disarmed", ...)
    homes_z_m: np.ndarray | None = None                   # (n,) grid ENU height of each home
    cancelled_by: str | None = None                       # who cancelled it: "Ctrl-C", "SIGTERM", an abort request
    replans: list = field(default_factory=list)           # gcs.flight.events.ReplanRecord, in order
    time_scale: float | None = None                       # the vehicles' seconds per wall second, measured

    def record(self, t_s: float, flown_enu_m: np.ndarray, planned_enu_m: np.ndarray, in_formation: bool) -> None:
        """One sample of every vehicle (each ``(n_vehicles, 3)``)."""
        self.t_s.append(t_s)
        self.flown_enu_m.append(flown_enu_m)
        self.planned_enu_m.append(planned_enu_m)
        self.in_formation.append(bool(in_formation))

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(t (N,), flown (N, n, 3), planned (N, n, 3), in_formation (N,))."""
        if not self.t_s:
            z = np.zeros((0, len(self.names), 3))
            return np.zeros(0), z, z, np.zeros(0, bool)
        return (np.array(self.t_s), np.stack(self.flown_enu_m), np.stack(self.planned_enu_m),
                np.array(self.in_formation))
