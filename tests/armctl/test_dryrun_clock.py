"""The dry run's in-process clock (armctl.dryrun.links.SimClock: ``client.sleep``, whose
transport steps over the firmware's quiet milliseconds up to the client's next heartbeat)
gives the MCU what stepping every millisecond gives it (tickless off): the same host bytes
at the same ticks, the same telemetry back, the same plant."""

from __future__ import annotations

from typing import Any

from armctl.dryrun.links import SimClock, SimSettings, open_sim_link
from hostlink.client import ArmClient
from hostlink.transports.sim import _Periodic


def _session(dry_run_clock: bool) -> tuple[list[tuple[int, bytes]], list[Any], dict, tuple, int]:
    if dry_run_clock:
        link = open_sim_link("serial", SimSettings())
        client, clock = link.client, link.clock
    else:
        client = ArmClient("sim:", heartbeat_s=0.2)
        client.transport.sitl.world.tickless = False  # the reference: every millisecond stepped
        clock = SimClock(client)
    sitl = client.transport.sitl
    writes: list[tuple[int, bytes]] = []
    write = sitl.uart_host_write

    def logged(data: bytes) -> None:
        writes.append((sitl.now_us, bytes(data)))
        write(data)

    sitl.uart_host_write = logged
    telemetry: list[Any] = []
    client.on_telemetry(telemetry.append)
    client.config_set("telemetry_hz", 25)
    client.arm()
    client.move_joints([0.3, 0.9, 0.6, 1.1], speed=0.5)
    for step_s in (0.02, 0.013, 0.2, 0.5, 0.02, 0.001, 0.35):
        clock.advance(step_s)
        client.status()
    clock.advance(1.5)
    state = (sitl.plant.joint_rad, sitl.firmware.now_ms, sitl.firmware.probe.cycles_max)
    skipped = sitl.world.skipped_ms
    counters = sitl.counters()
    client.close()
    return writes, [(t.time_s, t.cmd_rad, t.meas_rad, t.cycles_per_tick) for t in telemetry], counters, state, \
        skipped


def test_the_dry_run_clock_gives_the_mcu_what_client_sleep_gives_it():
    writes, telemetry, counters, state, skipped = _session(dry_run_clock=True)
    writes_ref, telemetry_ref, counters_ref, state_ref, _ = _session(dry_run_clock=False)
    heartbeats = [t for t, data in writes if len(data) < 24]
    assert len(heartbeats) >= 15 and skipped > 1500  # 3.1 s, mostly quiet
    assert writes == writes_ref
    assert telemetry == telemetry_ref and len(telemetry) > 60
    assert counters == counters_ref and state == state_ref


def test_a_periodic_task_names_the_step_it_runs_on():
    client = ArmClient("sim:", heartbeat_s=0.2)
    beat = next(h for h in client.transport._clock.hooks if isinstance(h, _Periodic))
    sitl = client.transport.sitl
    sitl.world.tickless = False  # 1 ms steps: every step is seen
    predicted, sent = [], []
    while sitl.now_us < 1_000_000:
        predicted.append((sitl.now_us, beat.first_step_us(sitl.now_us)))
        seq = client._hb_seq
        client.sleep(0.001)  # one transport step: its tick hooks run
        if client._hb_seq != seq:
            sent.append(sitl.now_us)
    assert len(sent) == 5 and sent[0] == 1000
    assert all(199_000 <= b - a <= 201_000 for a, b in zip(sent, sent[1:], strict=False))
    for now_us, due_us in predicted:
        assert due_us == next(t for t in sent + [10**12] if t > now_us) or due_us > sent[-1]
    client.close()


def test_an_opaque_tick_hook_sees_every_step():
    client = ArmClient("sim:", heartbeat_s=0.2)
    steps: list[int] = []
    client.transport.add_tick_hook(lambda now_s: steps.append(round(now_s * 1e6)))
    client.sleep(0.5)
    assert steps == list(range(1000, 500_001, 1000))
    client.close()
