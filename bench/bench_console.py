"""The console's thin link: what one client receives while the robot clears a box, and how
soon the robot moves after a choice.

The console (``ConsoleServer``, the simulated cell behind it, the clouds cropped to the cell's
boxes and the robot's joint states watched as ``affordgrasp console --sim`` does) serves on a
free loopback port. One websocket client is the operator: at each offer that awaits a decision
it chooses the first green affordance, else the first offered pull, else it stops; the episode
runs until the loop ends it. The script reports the bytes the client received (text and
binary), the episode's duration and the bytes per second, against the issue's target of under
200 kB/s (kB = 1000 B). Beside them, measured in the same run, the reference: the cloud bytes
the console sent before it cropped and compared occupancy (each new look's whole view, sent
whenever its bytes' hash changed), with the same other messages.

Latency is the client's time from sending a ``choose`` to receiving the state message whose
execution phase is ``pre_pose``: the executor's first phase, entered when the execution starts,
in which the arm's first joint targets are planned and streamed towards the pre-pose. It is the
first sign of motion the link carries (the joint targets are not sent; the measured joints
follow in ``robot`` messages, counted apart as "robot"). The grasp's
planning runs inside that phase, so the arm's first joint target comes later by the planning
time; the script measures that too, in the same process and on the same clock (the simulated
robot's ``set_arm_targets`` is watched, nothing in the loop changes): "first command".

The cell runs at the robot's real pace by default (``--speed 1``), as ``affordgrasp console
--sim`` does: the rate is then what the console's link carries at its default settings.
``--speed 0`` runs it as fast as the machine goes, a stress of the link; the rate "at the
robot's pace" (bytes over simulated time) is reported either way.

    .venv/bin/python bench/bench_console.py [--seed 1] [--n-objects 6] [--object-set paper]
        [--voxel 0.01] [--speed 1]
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

TARGET_BPS = 200_000  # the target, bytes per second to one client
TOKEN = "bench-console"


@dataclass
class Reference:
    """The cloud bytes of the console before the crop and the occupancy rule: each new look's
    whole view encoded, sent when its bytes' hash differs from the last sent."""

    voxel: float
    cloud_bytes: int = 0
    clouds: int = 0
    looks: int = 0
    _look: int = -1
    _digest: bytes | None = None

    def see(self, offer: Any) -> None:
        from affordgrasp.console import encode_cloud
        from affordgrasp.console._messages import CloudMessage, dump

        if offer.look == self._look:
            return
        self._look = offer.look
        self.looks += 1
        c = offer.cloud_robot
        data, n = encode_cloud(c.points, c.colors, voxel=self.voxel)
        digest = hashlib.blake2b(data, digest_size=16).digest()
        if digest == self._digest:
            return
        self._digest = digest
        announcement = CloudMessage(look=offer.look, points=n, voxel=self.voxel, bytes=len(data))
        self.cloud_bytes += len(dump(announcement).encode("utf-8")) + len(data)
        self.clouds += 1


@dataclass
class Figures:
    """One run's measurements (bytes are websocket payloads; kB = 1000 B)."""

    text_bytes: int = 0
    binary_bytes: int = 0
    cloud_bytes: int = 0  # the binary clouds and their announcements
    clouds: int = 0
    robot_bytes: int = 0  # the robot's joint states (``RobotMessage``)
    robot_messages: int = 0
    duration_s: float = 0.0
    latencies_s: list[float] = field(default_factory=list)
    first_command_s: list[float] = field(default_factory=list)
    choices: int = 0
    reference: Reference | None = None
    result: Any = None

    @property
    def total_bytes(self) -> int:
        return self.text_bytes + self.binary_bytes

    @property
    def bytes_per_s(self) -> float:
        return self.total_bytes / self.duration_s

    @property
    def bytes_per_robot_s(self) -> float:
        """The bytes over the episode's robot (simulated) time: the rate of a real robot's
        link, which moves in real time, whatever this machine's speed (an operator who
        answers at once; one who thinks makes it lower)."""
        return self.total_bytes / self.result.sim_time_s

    @property
    def reference_bytes(self) -> int:
        """What the same run would have sent with the console's stream of before."""
        assert self.reference is not None
        return self.total_bytes - self.cloud_bytes + self.reference.cloud_bytes

    @property
    def reference_bytes_per_s(self) -> float:
        return self.reference_bytes / self.duration_s

    def latency(self, q: float, *, first_command: bool = False) -> float:
        """The ``q``-th percentile (linear interpolation) of the latencies, s."""
        samples = self.first_command_s if first_command else self.latencies_s
        return float(np.percentile(samples, q))

    def to_dict(self) -> dict[str, Any]:
        assert self.reference is not None
        return {
            "text_bytes": self.text_bytes,
            "binary_bytes": self.binary_bytes,
            "total_bytes": self.total_bytes,
            "cloud_bytes": self.cloud_bytes,
            "clouds": self.clouds,
            "robot_bytes": self.robot_bytes,
            "robot_messages": self.robot_messages,
            "looks": self.reference.looks,
            "duration_s": self.duration_s,
            "bytes_per_s": self.bytes_per_s,
            "robot_time_s": self.result.sim_time_s,
            "bytes_per_robot_s": self.bytes_per_robot_s,
            "passes": self.bytes_per_s < TARGET_BPS,
            "reference_cloud_bytes": self.reference.cloud_bytes,
            "reference_clouds": self.reference.clouds,
            "reference_bytes": self.reference_bytes,
            "reference_bytes_per_s": self.reference_bytes_per_s,
            "choices": self.choices,
            "latencies_s": self.latencies_s,
            "first_command_s": self.first_command_s,
        }


class FirstCommand:
    """The time from a choice to the first joint target an arm is sent after it, watched on
    the simulated robot's ``set_arm_targets`` (put back by ``close``)."""

    def __init__(self) -> None:
        from affordgrasp.sim.sim_robot import SimRobot

        self.samples: list[float] = []
        self._armed: float | None = None
        self._lock = threading.Lock()
        self._cls = SimRobot
        self._original = original = SimRobot.set_arm_targets
        probe = self

        def set_arm_targets(robot: Any, arm: Any, q: Any) -> None:
            probe.seen(time.perf_counter())
            original(robot, arm, q)

        SimRobot.set_arm_targets = set_arm_targets  # type: ignore[method-assign,assignment]

    def arm(self, t: float | None) -> None:
        """Measure from ``t`` (perf_counter, s) to the next command; None: stop measuring."""
        with self._lock:
            self._armed = t

    def seen(self, t: float) -> None:
        with self._lock:
            if self._armed is not None:
                self.samples.append(t - self._armed)
                self._armed = None

    def close(self) -> None:
        self._cls.set_arm_targets = self._original  # type: ignore[method-assign]


def _choice(offer: Any) -> dict[str, Any]:
    """The operator's answer: the first green affordance, else the first pull, else stop."""
    green = [a.id for a in offer.affordances if a.green]
    if green:
        return {"type": "choose", "id": green[0]}
    if offer.pulls:
        return {"type": "choose", "id": offer.pulls[0].id}
    return {"type": "stop"}


def run(
    *,
    seed: int,
    n_objects: int = 6,
    object_set: str = "paper",
    voxel: float = 0.01,
    objects: Sequence[str] = (),
    timeout_s: float = 3600.0,
    speed: float = 0.0,
) -> Figures:
    """One episode behind a real console, one real websocket client as its operator; the cell
    paced to ``speed`` simulated seconds per second (0: as fast as it goes)."""
    from websockets.sync.client import connect

    from affordgrasp.console import ConsoleOperator, ConsoleServer, CropRegion, parse_server
    from affordgrasp.console._messages import (
        CloudMessage,
        OfferMessage,
        RefusedMessage,
        RobotMessage,
        StateMessage,
    )
    from affordgrasp.execution import Phase
    from affordgrasp.experiments import EpisodeConfig, run_episode
    from affordgrasp.loop import Offer, Stop, SwitchMode
    from affordgrasp.sim.pace import Pacer

    first_motion = str(Phase.PRE_POSE)
    reference = Reference(voxel)

    class Measured(ConsoleOperator):
        """The console's operator, each offer also seen by the reference."""

        def decide(self, offer: Offer) -> Any:
            reference.see(offer)
            return super().decide(offer)

        def interrupt(self, offer: Offer) -> SwitchMode | Stop | None:
            reference.see(offer)
            return super().interrupt(offer)

    operator = Measured()
    server = ConsoleServer(operator, port=0, token=TOKEN, voxel=voxel)
    server.start()
    out: list[Any] = []

    def factory(cell: Any, seed: int) -> ConsoleOperator:
        server.crop_to(CropRegion((cell.source_box, cell.target_box)))
        return operator

    def on_robot(robot: Any) -> None:
        operator.watch(robot)
        if speed > 0:
            robot.add_tick_callback(Pacer(speed))

    def episode() -> None:
        try:
            out.append(
                run_episode(
                    seed=seed,
                    mode="semi-autonomous",
                    operator=factory,
                    objects=list(objects),
                    config=EpisodeConfig(n_objects=n_objects, object_set=object_set),
                    on_robot=on_robot,
                )
            )
        except BaseException as e:  # reported by the main thread
            out.append(e)
        finally:
            operator.finished("the benchmark's episode ended")

    figures = Figures(reference=reference)
    probe = FirstCommand()
    try:
        with connect(
            f"ws://127.0.0.1:{server.port}/ws?token={TOKEN}", proxy=None, max_size=None
        ) as ws:
            t0 = time.perf_counter()
            last = t0
            thread = threading.Thread(target=episode, daemon=True, name="episode")
            thread.start()
            sent_at: float | None = None
            expect_cloud = False
            while True:
                if time.perf_counter() - t0 > timeout_s:
                    raise RuntimeError(f"the episode did not end within {timeout_s:.0f} s")
                try:
                    raw = ws.recv(timeout=0.5)
                except TimeoutError:
                    if not thread.is_alive():
                        break  # ended, and nothing more came
                    continue
                last = time.perf_counter()
                if isinstance(raw, bytes):
                    figures.binary_bytes += len(raw)
                    if expect_cloud:
                        figures.cloud_bytes += len(raw)
                        expect_cloud = False
                    continue
                size = len(raw.encode("utf-8"))
                figures.text_bytes += size
                m = parse_server(raw)
                if isinstance(m, CloudMessage):
                    figures.cloud_bytes += size
                    figures.clouds += 1
                    expect_cloud = True
                elif isinstance(m, RobotMessage):
                    figures.robot_bytes += size
                    figures.robot_messages += 1
                elif isinstance(m, OfferMessage) and m.awaiting:
                    answer = _choice(m)
                    now = time.perf_counter()
                    choose = answer["type"] == "choose"
                    probe.arm(now if choose else None)
                    ws.send(json.dumps(answer))
                    if choose:
                        figures.choices += 1
                        sent_at = now
                elif isinstance(m, StateMessage) and sent_at is not None:
                    if m.execution_phase == first_motion:
                        figures.latencies_s.append(time.perf_counter() - sent_at)
                        sent_at = None
                elif isinstance(m, RefusedMessage):
                    sent_at = None  # that choice moved nothing
                    probe.arm(None)
            figures.duration_s = last - t0
            thread.join(timeout=30)
    finally:
        server.stop()
        probe.close()
    figures.first_command_s = probe.samples
    (result,) = out
    if isinstance(result, BaseException):
        raise result
    figures.result = result
    return figures


def report(f: Figures, *, seed: int, n_objects: int, object_set: str, voxel: float) -> str:
    assert f.reference is not None
    r = f.result
    kb = f.bytes_per_s / 1000
    ref_kb = f.reference_bytes_per_s / 1000
    verdict = "passes" if f.bytes_per_s < TARGET_BPS else "FAILS"
    ref_verdict = "passes" if f.reference_bytes_per_s < TARGET_BPS else "fails"
    lines = [
        f"console link: seed {seed}, {n_objects} {object_set} objects, voxel {voxel} m; cleared "
        f"{r.objects_cleared}/{r.objects_total} with {r.grasp_executions} grasp executions in "
        f"{f.duration_s:.1f} s",
        f"received     {f.total_bytes:>12,d} B: text {f.text_bytes:,d} B, binary "
        f"{f.binary_bytes:,d} B ({f.clouds} clouds for {f.reference.looks} looks)",
        f"rate         {kb:10.1f} kB/s to the client: {verdict} the target of "
        f"{TARGET_BPS / 1000:.0f} kB/s",
        f"             {f.bytes_per_robot_s / 1000:10.1f} kB/s at the robot's pace "
        f"({r.sim_time_s:.1f} s of robot time; the wall time's rate depends on this machine)",
        f"robot        {f.robot_bytes:>12,d} B in {f.robot_messages} joint-state messages: "
        f"{f.robot_bytes / f.duration_s / 1000:.1f} kB/s",
        f"reference    {f.reference_bytes:>12,d} B ({f.reference.clouds} whole-view clouds, "
        f"hash-compared): {ref_kb:.1f} kB/s, {ref_verdict} the target; this run sends "
        f"{f.total_bytes / f.reference_bytes:.3f} of it",
    ]
    if f.latencies_s:
        lines.append(
            f"latency      choose -> pre_pose: median {f.latency(50) * 1000:.0f} ms, p95 "
            f"{f.latency(95) * 1000:.0f} ms over {len(f.latencies_s)} of {f.choices} choices"
        )
    if f.first_command_s:
        lines.append(
            f"             choose -> first command: median "
            f"{f.latency(50, first_command=True) * 1000:.0f} ms, p95 "
            f"{f.latency(95, first_command=True) * 1000:.0f} ms over {len(f.first_command_s)}"
        )
    else:
        lines.append(f"latency      no choice reached pre_pose ({f.choices} choices)")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    from affordgrasp.commands.console import speed as pace  # the command's own checks
    from affordgrasp.commands.console import voxel as voxel_edge

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--n-objects", type=int, default=6)
    ap.add_argument("--object-set", choices=("paper", "full"), default="paper")
    ap.add_argument("--voxel", type=voxel_edge, default=0.01, help="m (default 0.01)")
    ap.add_argument(
        "--speed",
        type=pace,
        default=1.0,
        help="simulated s per s (default 1: real time, as `affordgrasp console --sim`; "
        "0: as fast as it goes)",
    )
    ap.add_argument("--json", metavar="OUT.json", help="also write the figures here")
    args = ap.parse_args(argv)
    if args.seed < 0 or args.n_objects < 1:
        ap.error("--seed must be >= 0 and --n-objects >= 1")
    f = run(
        seed=args.seed,
        n_objects=args.n_objects,
        object_set=args.object_set,
        voxel=args.voxel,
        speed=args.speed,
    )
    print(
        report(
            f,
            seed=args.seed,
            n_objects=args.n_objects,
            object_set=args.object_set,
            voxel=args.voxel,
        )
    )
    if args.json:
        with open(args.json, "w") as out:
            json.dump(f.to_dict(), out, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
