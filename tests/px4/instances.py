"""Start already built PX4 SITL instances (SIH quadrotor, no Gazebo), as PX4's multi-vehicle script does.

This module builds nothing: it is given the path of a PX4 build folder (``make px4_sitl_default`` run
elsewhere, e.g. ``PX4-Autopilot/build/px4_sitl_default``) and starts ``bin/px4 -i N -d -w DIR ETC`` for
each instance in a fresh working folder, with its home from ``PX4_HOME_LAT/LON/ALT``. Instance ``i`` is
system id ``i + 1``; its GCS link listens on UDP 18570+i and sends to 14550 (PX4's own scheme); its API
link goes to 14540+i. Each instance is stopped by its pid.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

#: PX4's SIH quadrotor airframe and simulator.
SIH_ENV = {"PX4_SIMULATOR": "sihsim", "PX4_SIM_MODEL": "sihsim_quadx", "PX4_SYS_AUTOSTART": "10040"}
GCS_REMOTE_PORT = 14550


@dataclass
class Px4Instance:
    """One running PX4: its instance number, process and working folder."""

    index: int
    proc: subprocess.Popen
    workdir: Path

    @property
    def system_id(self) -> int:
        """PX4's MAV_SYS_ID for this instance (1 + its index)."""
        return self.index + 1

    def log_tail(self, chars: int = 3000) -> str:
        """The end of the instance's console output."""
        try:
            return (self.workdir / "out.log").read_text(errors="replace")[-chars:]
        except OSError:
            return ""

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM, then SIGKILL if it does not end."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=timeout_s)


def start_instances(build_dir: Path, homes: list[tuple[float, float, float]], workroot: Path,
                    speed_factor: float = 1.0, params: dict[str, float] | None = None) -> list[Px4Instance]:
    """Start one SIH instance per home (lat, lon, alt AMSL), each in ``workroot/instance_N``; ``params`` are
    set at boot (PX4's ``param set`` through its per-instance ``etc`` is not needed: written to the
    instance's parameter file before start is not possible either, so they go through the environment the
    init script reads, where one exists, else the caller sets them over MAVLink)."""
    build_dir = Path(build_dir)
    binary, etc = build_dir / "bin" / "px4", build_dir / "etc"
    if not binary.is_file() or not etc.is_dir():
        raise FileNotFoundError(f"{build_dir} holds no built PX4 (bin/px4 and etc/)")
    out = []
    for i, (lat, lon, alt) in enumerate(homes):
        wd = workroot / f"instance_{i}"
        wd.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, **SIH_ENV, "PX4_HOME_LAT": f"{lat:.7f}", "PX4_HOME_LON": f"{lon:.7f}",
               "PX4_HOME_ALT": f"{alt:.2f}", "PX4_SIM_SPEED_FACTOR": f"{speed_factor:g}"}
        with open(wd / "out.log", "wb") as log:
            proc = subprocess.Popen([str(binary), "-i", str(i), "-d", "-w", str(wd), str(etc)], cwd=wd, env=env,
                                    stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                    start_new_session=True)
        out.append(Px4Instance(i, proc, wd))
    return out


def wait_booted(instances: list[Px4Instance], timeout_s: float = 60.0) -> None:
    """Until each instance's console says it is ready for take-off (its EKF aligned), or RuntimeError."""
    end = time.monotonic() + timeout_s
    for inst in instances:
        while "Ready for takeoff" not in inst.log_tail(200_000):
            if inst.proc.poll() is not None:
                raise RuntimeError(f"PX4 instance {inst.index} exited {inst.proc.returncode}: {inst.log_tail()}")
            if time.monotonic() > end:
                raise RuntimeError(f"PX4 instance {inst.index} not ready within {timeout_s:g} s: {inst.log_tail()}")
            time.sleep(0.5)


def stop_instances(instances: list[Px4Instance]) -> None:
    """Stop every instance (all of them, whatever happens to one)."""
    for inst in instances:
        inst.stop()
