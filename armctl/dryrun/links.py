"""Opening the link a dry run drives: the in-process simulator, the simulator served in
lock-step behind a real pty / TCP / CAN endpoint, or a real device.

``--transport``      link                                   clock        plant truth
serial (default)     ``sim:`` (the firmware's host UART)     simulated    yes (in process)
pty                  serial:/dev/pts/N   (PtySerialServer)   lock-step    yes
tcp                  serial:socket://127.0.0.1:P (TCP)       lock-step    yes
can                  can:virtual:CH      (VirtualCanServer)  lock-step    yes
slcan                can:slcan:/dev/pts/N (SlcanPtyServer)   lock-step    yes
``--port`` / ``--can``  a real device                        wall clock   no (feedback only)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import urlencode

import numpy as np

from armctl.simserve import DRYRUN_SERVERS

#: "serial" is the in-process ``sim:`` link; the others are the simulator servers' kinds
TRANSPORTS = ("serial", *DRYRUN_SERVERS)
LOCKSTEP_ANSWER_TIMEOUT_S = 10.0  # wall seconds for one answer in lock-step (see open_link)


@dataclass
class SimSettings:
    arm: str = "paper4dof"
    plant: str = "kinematic"
    servo: str = "ideal"
    seed: int = 0
    dry_run: bool = False
    node: int = 1
    image: str | None = None  # the firmware image directory (None: the arm's shipped image)
    arm_hash: str | None = None  # the arm the board drives, checked against the image

    def sitl_kwargs(self) -> dict[str, Any]:
        out = {"arm": self.arm, "plant": self.plant, "servo": self.servo, "seed": self.seed, "dry_run": self.dry_run}
        if self.image is not None:  # only then: the shipped runs' URLs stay as recorded
            out.update(image=str(self.image), arm_hash=self.arm_hash)
        return out


@dataclass
class Link:
    client: Any
    clock: Any
    probe: Any
    transport: str
    url: str
    lockstep: bool
    sitl: Any = None
    _closers: list = field(default_factory=list)

    def close(self) -> None:
        try:
            self.client.close()
        finally:
            for close in reversed(self._closers):
                close()


class SimClock:
    """``sim:``: the client's own simulated clock (``client.sleep``: the transport steps over
    the firmware's quiet milliseconds up to the client's next heartbeat); ``realtime`` paces
    it to the wall clock."""

    def __init__(self, client: Any, realtime: bool = False) -> None:
        self.client = client
        self.realtime = realtime

    def now(self) -> float:
        return self.client.now()

    def advance(self, seconds: float) -> None:
        wall_end = time.monotonic() + seconds
        self.client.sleep(seconds)
        if self.realtime:
            time.sleep(max(0.0, wall_end - time.monotonic()))


class SitlProbe:
    """The plant's true state, read from the Sitl in process (SI units).

    ``rest_rad``: where an UNLOADED servo with the same preset would rest on the same pulses.
    For the kinematic plant that is the plant itself; for the physics plant a shadow
    kinematic plant is fed the same PWM frames, so the budget can split dead band (the
    servo's position loop) from dynamics (load, gravity sag, settling)."""

    def __init__(self, sitl: Any, node: int = 1) -> None:
        self.board = sitl.node(node) if hasattr(sitl, "nodes") else sitl
        plant = self.board.plant
        self.shadow = None
        self._tip_key: tuple[int, int] | None = None
        self._tip = np.zeros(3)
        if getattr(plant, "kind", "") != "kinematic":
            from firmware_sim.plant.kinematic import KinematicPlant

            shadow = KinematicPlant(plant.geometry, plant.preset, seed=0, start_rad=tuple(plant.joint_rad))
            feed = plant.set_pulses

            def set_pulses(now_us: int, pulses_us: tuple[int, ...]) -> None:
                feed(now_us, pulses_us)
                shadow.set_pulses(now_us, pulses_us)

            plant.set_pulses = set_pulses  # this board's instance only: the sim is unchanged
            self.shadow = shadow

    @property
    def plant(self) -> Any:
        return self.board.plant

    def tip_m(self) -> np.ndarray:
        """The tip now; computed once per simulated instant (the plant changes only as
        the world steps time: the runner samples it, then asks again when settling)."""
        key = (self.board.now_us, id(self.plant))
        if key != self._tip_key:
            self._tip_key, self._tip = key, np.asarray(self.plant.tip_m(), dtype=float)
        return self._tip.copy()

    def joints_rad(self) -> np.ndarray:
        return np.asarray(self.plant.joint_rad, dtype=float)

    def rest_rad(self) -> np.ndarray:
        if self.shadow is None:
            return self.joints_rad()
        self.shadow.advance(self.board.now_us)
        return np.asarray(self.shadow.joint_rad, dtype=float)

    def pulses_us(self) -> np.ndarray:
        return np.asarray(self.plant.pulses_us, dtype=float)

    def sag_rad(self) -> np.ndarray | None:
        sag = getattr(self.plant, "sag_rad", None)
        return None if sag is None else np.asarray(sag(), dtype=float)

    def firmware_pulses_us(self) -> np.ndarray:
        """The pulses the firmware computed (in dry-run mode the PWM outputs stay off)."""
        return np.asarray(self.board.firmware.probe.pulses_us, dtype=float)

    def commanded_rad(self) -> np.ndarray:
        return np.radians(np.asarray(self.board.firmware.probe.cmd_mdeg, dtype=float) / 1000.0)

    def cycles(self) -> dict:
        probe = self.board.firmware.probe
        return {"budget_cycles": probe.budget_cycles, "max_cycles_fw": probe.cycles_max,
                "tick_overruns": probe.counters().tick_overruns}


def open_sim_link(transport: str, settings: SimSettings, log: str | None = None, realtime: bool = False) -> Link:
    """The simulator over ``transport`` (one of TRANSPORTS), with plant truth."""
    from hostlink.client import ArmClient

    if transport not in TRANSPORTS:
        raise ValueError(f"unknown transport {transport!r} (expected one of {', '.join(TRANSPORTS)})")
    if transport == "serial":
        query = urlencode({k: (int(v) if isinstance(v, bool) else v) for k, v in settings.sitl_kwargs().items()})
        url = f"sim:?{query}&node={settings.node}"
        client = ArmClient(url, node=settings.node, log=log)
        sitl = client.transport.sitl
        clock = SimClock(client, realtime)
        return Link(client, clock, SitlProbe(sitl, settings.node), "serial", url, False, sitl)
    from armctl.dryrun.lockstep import Lockstep
    from armctl.simserve import make_sim, server_class

    server_cls = server_class(transport)
    sitl = make_sim(nodes=(settings.node,), can=server_cls.can, **settings.sitl_kwargs())
    lock = Lockstep(sitl, server_cls, realtime=realtime, node=settings.node)
    url = lock.server.client_url
    lock.start()
    try:
        # In lock-step the firmware answers every packet before simulated time moves on, so
        # the only reason for a late answer is a starved thread on a loaded machine: wait
        # long in wall time rather than resend (a resend would change the report).
        # For the same reason the segments of one CAN message may reach a starved reader far
        # apart in wall time: hold partial messages as long.
        options = {"segment_timeout_s": LOCKSTEP_ANSWER_TIMEOUT_S} if server_cls.can else {}
        client = ArmClient(url, node=settings.node, heartbeat_s=None, log=log,
                           timeout_s=LOCKSTEP_ANSWER_TIMEOUT_S, retries=1, **options)
    except BaseException:
        lock.stop()
        raise
    return Link(client, lock, SitlProbe(sitl, settings.node), transport, url, True, sitl, [lock.stop])


def open_device_link(url: str, node: int = 1, log: str | None = None, dry: bool = False,
                     key_file: str | None = None) -> Link:
    """A real device (or anything at a URL): wall clock, feedback only."""
    from armctl.dryrun.runner import WallClock
    from hostlink.client import ArmClient

    client = ArmClient(url, node=node, log=log, key_file=key_file)
    if dry:
        client.config_set("dry_run", 1)
    return Link(client, WallClock(), None, url.split(":", 1)[0], url, False)
