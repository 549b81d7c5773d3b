"""The live view: a RunObserver sink that streams the run to Rerun (the ``viz`` extra).

Rerun loads the arm from our URDF itself (``log_file_from_path``) and animates it from the
telemetry's measured joints (``rerun.urdf.UrdfTree``: each joint's transform at its angle).
Our URDF has no meshes, so each link is drawn as a line from its frame's origin to the next
joint, attached to the link's URDF frame: what moves on screen is Rerun's own kinematics.

Entities: the URDF (``/<robot>``, ``/transforms``), ``/arm/links/*``, ``/arm/tip_trail``,
``/mission/targets`` (desired points), ``/mission/current_target``, ``/mission/reached``,
``/series/joint/j*/{measured,commanded}_deg``, ``/series/pulse/j*_us``, ``/series/tip_error_mm``,
``/series/cycles_per_tick``, ``/events`` (faults as they latch and clear, waypoint results)
and, after a simulated run, ``/series/plant/...`` (the plant's true state). Timeline:
``sim_time`` (simulated seconds) or ``wall_time`` (a device or a served simulator).
"""

from __future__ import annotations

import math
import tempfile
from pathlib import Path
from typing import Any
from urllib.parse import quote

from armctl.record.frames import UrdfChain

INSTALL_HINT = "the live view needs Rerun: pip install 'armsim[viz]' (or: pip install rerun-sdk)"
APPLICATION_ID = "armsim"
TRAIL_POINTS = 2000  # the tip trail keeps this many samples (a long monitor stays light)
LINK_RADIUS_M = 0.003
EYE_M = [0.34, -0.30, 0.27]  # the 3D view's camera: in front of the workspace, above it
LOOK_AT_M = [0.12, 0.07, 0.13]


def require_rerun() -> Any:
    """``import rerun``, or a RuntimeError that says how to install it."""
    try:
        import rerun
    except ImportError as exc:
        raise RuntimeError(INSTALL_HINT) from exc
    return rerun


class RerunSink:
    """Streams what a RunObserver sees to any of: a file (``save``), a native viewer
    (``spawn``), the web viewer (``web_port``; 0 picks a free port)."""

    def __init__(self, arm: Any, *, save: str | Path | None = None, spawn: bool = False,
                 web_port: int | None = None, wall_clock: bool = False) -> None:
        rr = require_rerun()
        self.rr = rr
        self.timeline = "wall_time" if wall_clock else "sim_time"
        self.wall_clock = wall_clock
        blueprint = _blueprint(self.timeline)
        self.rec = rr.RecordingStream(APPLICATION_ID)
        self.web_url: str | None = None
        sinks: list[Any] = []
        if save is not None:
            Path(save).parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(str(save)))
        if spawn:
            rr.spawn(connect=False, recording=self.rec)
            sinks.append(rr.GrpcSink())
        if web_port is not None:  # a gRPC server that buffers everything, for browsers that come late
            server_sink = getattr(rr, "RelayServerSink", None) or rr.GrpcServerSink  # renamed in rerun 0.29+
            server = server_sink("127.0.0.1", port=_free_port())
            sinks.append(server)
            self.grpc_url = server.uri
        if sinks:  # one call: set_sinks (and serve_grpc) replace whatever was there
            self.rec.set_sinks(*sinks, default_blueprint=blueprint)
        if web_port is not None:
            web_port = web_port or _free_port()
            rr.serve_web_viewer(web_port=web_port, open_browser=False, connect_to=self.grpc_url)
            self.web_url = f"http://127.0.0.1:{web_port}/?url={quote(self.grpc_url, safe=':/')}"
        self.chain = UrdfChain.from_arm(arm)
        self._tmp = tempfile.TemporaryDirectory(prefix="armsim-urdf-")
        self._log_arm(arm)
        self._trail: list[list[float]] = []
        self._reached: list[list[float]] = []
        self._faults: tuple[str, ...] = ()
        self.closed = False

    # -- set-up ----------------------------------------------------------------------------
    def _log_arm(self, arm: Any) -> None:
        from rerun.urdf import UrdfTree

        from ik_net.urdf import write_urdf

        rr = self.rr
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)  # the arm's base frame: z up
        path = write_urdf(arm, Path(self._tmp.name) / f"{arm.name}.urdf")
        self.rec.log_file_from_path(path, static=True)  # Rerun's own URDF loader
        self.tree = UrdfTree.from_file_path(path)
        self.joints = [j for j in self.tree.joints() if j.joint_type != "fixed"]
        # each link: a segment from its frame's origin to the next joint, in that link's frame
        for joint in self.chain.joints:
            tip = joint.origin[:3, 3]
            if float(tip @ tip) < 1e-12:
                continue
            self.rec.log(f"arm/links/{joint.parent}", rr.LineStrips3D([[[0, 0, 0], tip.tolist()]], radii=LINK_RADIUS_M,
                                                                    colors=[230, 140, 30]),
                         rr.CoordinateFrame(joint.parent), static=True)
        self.rec.log("arm/tool", rr.Points3D([[0, 0, 0]], radii=0.006, colors=[230, 60, 30]),
                     rr.CoordinateFrame("tool"), static=True)
        # targets, reached points and the trail are base-frame coordinates: put them in the
        # URDF's root frame, so they sit where the arm is whatever frame the view shows
        for entity in ("arm/tip_trail", "mission/targets", "mission/current_target", "mission/reached"):
            self.rec.log(entity, rr.CoordinateFrame(self.chain.root_link), static=True)

    # -- sink interface --------------------------------------------------------------------
    def metadata(self, meta: dict[str, str]) -> None:
        self.rec.log("run/metadata", self.rr.TextDocument("\n".join(f"{k}: {v}" for k, v in sorted(meta.items()))),
                     static=True)

    def telemetry(self, t_s: float, row: dict[str, Any]) -> None:
        rr, rec = self.rr, self.rec
        self._set_time(t_s)
        for joint, q_deg in zip(self.joints, row["meas_deg"], strict=True):
            rec.log("transforms", joint.compute_transform(math.radians(q_deg), clamp=False))
        for j, (meas, cmd, pulse) in enumerate(zip(row["meas_deg"], row["cmd_deg"], row["pulses_us"], strict=True), 1):
            rec.log(f"series/joint/j{j}/measured_deg", rr.Scalars(meas))
            rec.log(f"series/joint/j{j}/commanded_deg", rr.Scalars(cmd))
            if pulse:  # 0 = outputs off (disarmed): a gap, not a dive to 0 us
                rec.log(f"series/pulse/j{j}_us", rr.Scalars(pulse))
        rec.log("series/cycles_per_tick", rr.Scalars(row["cycles_per_tick"]))
        if row.get("tip_error_mm") is not None:
            rec.log("series/tip_error_mm", rr.Scalars(row["tip_error_mm"]))
        self._trail = (self._trail + [_m(row["tip_mm"])])[-TRAIL_POINTS:]
        rec.log("arm/tip_trail", rr.LineStrips3D([self._trail], radii=0.0012, colors=[120, 120, 120]))
        faults = tuple(row["faults"])
        if faults != self._faults:
            text = f"faults: {', '.join(faults)} (state {row['state']})" if faults else "faults cleared"
            rec.log("events", rr.TextLog(text, level=rr.TextLogLevel.ERROR if faults else rr.TextLogLevel.INFO))
            self._faults = faults

    def frame(self, t_s: float, direction: str, link: str, wire: Any) -> None:
        pass  # the traffic belongs in the MCAP recording; the view shows the arm

    def packet(self, t_s: float, direction: str, row: dict[str, Any]) -> None:
        pass

    def targets(self, t_s: float, rows: list[dict[str, Any]]) -> None:
        if not rows:
            return
        self.rec.log("mission/targets", self.rr.Points3D([_m(r["target_mm"]) for r in rows], radii=0.004,
                                                         colors=[40, 110, 230], labels=[r["label"] for r in rows]),
                     static=True)

    def action(self, t_s: float, row: dict[str, Any]) -> None:
        self._set_time(t_s)
        if row["target_mm"] is not None:
            self.rec.log("mission/current_target", self.rr.Points3D([_m(row["target_mm"])], radii=0.007,
                                                                    colors=[40, 200, 90], labels=[row["label"]]))

    def waypoint(self, t_s: float, row: dict[str, Any]) -> None:
        rr = self.rr
        self._set_time(t_s)
        reached = row.get("reached_plant_mm") or row.get("reached_feedback_mm")
        if reached is not None:
            self._reached.append(_m(reached))
            self.rec.log("mission/reached", rr.Points3D(self._reached, radii=0.003, colors=[220, 40, 40]))
        err = "-" if row.get("error_mm") is None else f"{row['error_mm']:.4f} mm"
        ok = row["status"] in ("reached", "clamped", "planned")
        self.rec.log("events", rr.TextLog(f"{row['label']}: {row['status']}, error {err}",
                                          level=rr.TextLogLevel.INFO if ok else rr.TextLogLevel.WARN))

    def plant(self, series: dict[str, list]) -> None:
        """The simulated plant's true state, sent as columns once the run is over."""
        rr = self.rr
        times = rr.TimeColumn(self.timeline, duration=series["t_s"])
        err = [float("nan") if e is None else e for e in series.get("tip_error_mm", [])]
        if err:
            rr.send_columns("series/plant/tip_error_mm", indexes=[times], columns=rr.Scalars.columns(scalars=err),
                            recording=self.rec)
        for j in range(len(series["plant_deg"][0]) if series.get("plant_deg") else 0):
            rr.send_columns(f"series/plant/j{j + 1}_deg", indexes=[times],
                            columns=rr.Scalars.columns(scalars=[r[j] for r in series["plant_deg"]]), recording=self.rec)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.rec.flush()
        self._tmp.cleanup()
        if self.web_url is None:
            self.shutdown()

    def shutdown(self) -> None:
        """Stop serving and finish the file (its footer is written when the sinks go)."""
        self.rec.disconnect()

    # -- helpers -----------------------------------------------------------------------------
    def _set_time(self, t_s: float) -> None:
        if self.wall_clock:
            self.rec.set_time(self.timeline, timestamp=t_s)
        else:
            self.rec.set_time(self.timeline, duration=t_s)


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _m(mm: list[float]) -> list[float]:
    return [float(v) / 1000.0 for v in mm]


def _blueprint(timeline: str) -> Any:
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(
                rrb.Spatial3DView(name="arm", origin="/", eye_controls=rrb.EyeControls3D(
                    position=EYE_M, look_target=LOOK_AT_M, eye_up=[0.0, 0.0, 1.0])),
                rrb.TextLogView(name="events", origin="/events"),
                row_shares=[4, 1]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="joints (deg)", origin="/series/joint"),
                rrb.TimeSeriesView(name="pulses (µs)", origin="/series/pulse"),
                rrb.TimeSeriesView(name="tip error (mm)", contents=["/series/tip_error_mm", "/series/plant/tip_error_mm"]),
            ),
            column_shares=[3, 2],
        ),
        rrb.TimePanel(timeline=timeline, state="collapsed"),
        collapse_panels=True,
    )
