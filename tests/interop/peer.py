"""An independent DDS peer (Eclipse Cyclone DDS) standing in for a ROS 2 Jazzy node.

Its types are written here by hand from the .msg files, with ROS 2's DDS type names
(`pkg::msg::dds_::Name_`), @final extensibility and plain CDR (XCDR1), exactly as rmw
implementations declare them, so matching and decoding prove wire compatibility.

Scenarios (each prints one JSON line of results and exits 0 only if every check passed):
  respond   answer the Rust node's observations with commands, checking every observation value
  initiate  send observations to the Rust echo node and check every command it returns
  negative  read the Rust node's observations with the right type and QoS, a misspelt type name
            and a mismatched durability: only the first may receive anything
  drive     act as the policy of a lockstep simulator, sending NaN, huge and wrong-id commands
"""

import argparse
import json
import os
import sys
import time
from dataclasses import dataclass

from cyclonedds.core import Policy, Qos
from cyclonedds.domain import DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl import annotations as annotate
from cyclonedds.idl.types import array, float32, int32, uint8, uint32, uint64
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration


@dataclass
@annotate.final
class Time(IdlStruct, typename="builtin_interfaces::msg::dds_::Time_"):
    sec: int32
    nanosec: uint32


@dataclass
@annotate.final
class Header(IdlStruct, typename="std_msgs::msg::dds_::Header_"):
    stamp: Time
    frame_id: str


@dataclass
@annotate.final
class StepId(IdlStruct, typename="lfgp_msgs::msg::dds_::StepId_"):
    env: str
    episode: uint64
    step: uint32


@dataclass
@annotate.final
class Observation(IdlStruct, typename="lfgp_msgs::msg::dds_::Observation_"):
    header: Header
    id: StepId
    state: array[float32, 59]
    truncated: bool


@dataclass
@annotate.final
class ObservationMisspelt(IdlStruct, typename="lfgp_msgs::msg::dds_::Observaton_"):
    header: Header
    id: StepId
    state: array[float32, 59]
    truncated: bool


@dataclass
@annotate.final
class Clock(IdlStruct, typename="rosgraph_msgs::msg::dds_::Clock_"):
    clock: Time


@dataclass
@annotate.final
class Log(IdlStruct, typename="rcl_interfaces::msg::dds_::Log_"):
    stamp: Time
    level: uint8
    name: str
    msg: str
    file: str
    function: str
    line: uint32


@dataclass
@annotate.final
class Command(IdlStruct, typename="lfgp_msgs::msg::dds_::Command_"):
    header: Header
    id: StepId
    action: array[float32, 4]
    task: str
    source: str


def qos(durability=Policy.Durability.Volatile, depth=100):
    # The contract's control-stream profile: reliable, volatile, keep-last 100, XCDR1.
    return Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)),
        durability,
        Policy.History.KeepLast(depth),
        Policy.DataRepresentation(use_cdrv0_representation=True),
    )


def state_value(k, i):
    # Same rule as the Rust side (lfgp bench dds): exact in float32.
    return (k % 256) * 0.25 + i * 0.5 - 14.0


def echo_action(state, scale):
    return [max(-1.0, min(1.0, state[j] * scale)) for j in range(4)]


def valid(samples, kind):
    # A writer leaving shows up as an InvalidSample (unregister/dispose): not data.
    return [s for s in samples if isinstance(s, kind)]


def check_observation(obs, env, problems):
    k = obs.id.step
    if obs.id.env != env:
        problems.append(f"observation {k}: env {obs.id.env!r}, expected {env!r}")
    if obs.header.frame_id != "panda_link0":
        problems.append(f"observation {k}: frame_id {obs.header.frame_id!r}")
    if obs.id.episode != 0:
        problems.append(f"observation {k}: episode {obs.id.episode}")
    wrong = [i for i in range(59) if obs.state[i] != state_value(k, i)]
    if wrong:
        problems.append(f"observation {k}: state entries {wrong[:5]} differ, e.g. {obs.state[wrong[0]]} != {state_value(k, wrong[0])}")
    if obs.header.stamp.sec <= 0:
        problems.append(f"observation {k}: stamp {obs.header.stamp} is not system time")


def respond(args):
    dp = DomainParticipant(args.domain)
    obs_topic = Topic(dp, f"rt{args.ns}/observation", Observation, qos=qos())
    cmd_topic = Topic(dp, f"rt{args.ns}/command", Command, qos=qos())
    reader = DataReader(dp, obs_topic, qos=qos())
    writer = DataWriter(dp, cmd_topic, qos=qos())
    problems, seen, answered = [], set(), 0
    deadline = time.time() + args.seconds
    while time.time() < deadline and len(seen) < args.count:
        for obs in valid(reader.take(N=100), Observation):
            check_observation(obs, args.ns, problems)
            seen.add(obs.id.step)
            cmd = Command(
                header=Header(stamp=obs.header.stamp, frame_id=obs.header.frame_id),
                id=obs.id,
                action=echo_action(obs.state, args.scale),
                task=args.task,
                source="peer:cyclonedds",
            )
            writer.write(cmd)
            answered += 1
        time.sleep(0.0005)
    # Keep answering re-sent observations briefly, so the Rust side can finish its last round trip.
    linger = time.time() + 1.0
    while time.time() < linger:
        for obs in valid(reader.take(N=100), Observation):
            writer.write(Command(header=obs.header, id=obs.id, action=echo_action(obs.state, args.scale), task=args.task, source="peer:cyclonedds"))
        time.sleep(0.001)
    ok = not problems and len(seen) >= args.count
    print(json.dumps({"scenario": "respond", "distinct_observations": len(seen), "answered": answered, "problems": problems[:10], "ok": ok}))
    return 0 if ok else 1


def initiate(args):
    dp = DomainParticipant(args.domain)
    obs_topic = Topic(dp, f"rt{args.ns}/observation", Observation, qos=qos())
    cmd_topic = Topic(dp, f"rt{args.ns}/command", Command, qos=qos())
    writer = DataWriter(dp, obs_topic, qos=qos())
    reader = DataReader(dp, cmd_topic, qos=qos())
    rosout_qos = qos(durability=Policy.Durability.TransientLocal, depth=1000)
    rosout = DataReader(dp, Topic(dp, "rt/rosout", Log, qos=rosout_qos), qos=rosout_qos)
    problems, received, logs = [], {}, []
    deadline = time.time() + args.seconds
    k = 0
    while time.time() < deadline and k < args.count:
        now = time.time()
        state = [state_value(k, i) for i in range(59)]
        obs = Observation(
            header=Header(stamp=Time(sec=int(now), nanosec=int((now % 1) * 1e9)), frame_id="panda_link0"),
            id=StepId(env=args.ns, episode=3, step=k),
            state=state,
            truncated=False,
        )
        writer.write(obs)
        wait_until = time.time() + 0.2
        while time.time() < wait_until:
            for cmd in valid(reader.take(N=100), Command):
                step = cmd.id.step
                if step in received:
                    continue
                received[step] = cmd
                expected = echo_action([state_value(step, i) for i in range(59)], args.scale)
                if list(cmd.action) != expected:
                    problems.append(f"command {step}: action {list(cmd.action)}, expected {expected}")
                if cmd.task != args.task:
                    problems.append(f"command {step}: task {cmd.task!r}, expected {args.task!r}")
                if cmd.source != args.source:
                    problems.append(f"command {step}: source {cmd.source!r}, expected {args.source!r}")
                if cmd.id.env != args.ns or cmd.id.episode != 3:
                    problems.append(f"command {step}: id {cmd.id} does not echo the observation's")
            if k in received:
                break
            time.sleep(0.0005)
        if k in received:
            k += 1
        logs += [f"{m.level} {m.name}: {m.msg}" for m in valid(rosout.take(N=100), Log)]
    end = time.time() + 1.0
    while time.time() < end and not any(args.expect_log in line for line in logs):
        logs += [f"{m.level} {m.name}: {m.msg}" for m in valid(rosout.take(N=100), Log)]
        time.sleep(0.01)
    if args.expect_log and not any(args.expect_log in line for line in logs):
        problems.append(f"no /rosout message contains {args.expect_log!r}; got {logs[:5]}")
    ok = not problems and len(received) >= args.count
    print(json.dumps({"scenario": "initiate", "commands": len(received), "rosout": logs[:5], "problems": problems[:10], "ok": ok}))
    return 0 if ok else 1


def negative(args):
    dp = DomainParticipant(args.domain)
    name = f"rt{args.ns}/observation"
    right = DataReader(dp, Topic(dp, name, Observation, qos=qos()), qos=qos())
    misspelt = DataReader(dp, Topic(dp, name, ObservationMisspelt, qos=qos()), qos=qos())
    # A transient-local reader does not match a volatile writer (requested vs offered durability).
    durable_qos = qos(durability=Policy.Durability.TransientLocal)
    dp2 = DomainParticipant(args.domain)
    durable = DataReader(dp2, Topic(dp2, name, Observation, qos=durable_qos), qos=durable_qos)
    counts = {"right": 0, "misspelt_type": 0, "transient_local_reader": 0}
    problems = []
    deadline = time.time() + args.seconds
    while time.time() < deadline and counts["right"] < args.count:
        for obs in valid(right.take(N=100), Observation):
            check_observation(obs, args.ns, problems)
            counts["right"] += 1
        counts["misspelt_type"] += len(valid(misspelt.take(N=100), ObservationMisspelt))
        counts["transient_local_reader"] += len(valid(durable.take(N=100), Observation))
        time.sleep(0.01)
    # Give the wrong readers as long again to (wrongly) match.
    end = time.time() + 1.5
    while time.time() < end:
        counts["misspelt_type"] += len(valid(misspelt.take(N=100), ObservationMisspelt))
        counts["transient_local_reader"] += len(valid(durable.take(N=100), Observation))
        right.take(N=100)
        time.sleep(0.01)
    ok = counts["right"] >= args.count and counts["misspelt_type"] == 0 and counts["transient_local_reader"] == 0 and not problems
    print(json.dumps({"scenario": "negative", **counts, "problems": problems[:10], "ok": ok}))
    return 0 if ok else 1


def drive(args):
    """Be the policy of a lockstep simulator: answer each observation, some with bad commands.

    Every 5th command is non-finite (must be rejected: zero motion), every 7th is huge (must be
    clipped: at most 1 cm per axis), and every 3rd is preceded by one with a wrong id (ignored).
    """
    dp = DomainParticipant(args.domain)
    reader = DataReader(dp, Topic(dp, f"rt{args.ns}/observation", Observation, qos=qos()), qos=qos())
    writer = DataWriter(dp, Topic(dp, f"rt{args.ns}/command", Command, qos=qos()), qos=qos())
    problems, steps, last, sent_kind = [], 0, None, None
    clock_qos = Qos(Policy.Reliability.BestEffort, Policy.Durability.Volatile, Policy.History.KeepLast(100), Policy.DataRepresentation(use_cdrv0_representation=True))
    clock_reader = DataReader(dp, Topic(dp, "rt/clock", Clock, qos=clock_qos), qos=clock_qos) if args.clock else None
    clock_ns = []
    deadline = time.time() + args.seconds
    inf = float("inf")
    while time.time() < deadline and steps < args.count:
        for obs in valid(reader.take(N=100), Observation):
            if last is not None and (obs.id.episode, obs.id.step) == (last.id.episode, last.id.step):
                continue  # a re-published pending observation
            bad = [i for i in range(59) if obs.state[i] != obs.state[i] or abs(obs.state[i]) == inf]
            if bad:
                problems.append(f"step {obs.id.step}: non-finite entries {bad[:5]}")
            if last is not None and obs.id.step == last.id.step + 1:
                moved = [abs(obs.state[i] - last.state[i]) for i in range(3)]
                if sent_kind == "nan" and max(moved) > 0.003:
                    problems.append(f"step {obs.id.step}: a rejected command moved the tool by {max(moved):.4f} m")
                if sent_kind == "huge" and max(moved) > 0.013:
                    problems.append(f"step {obs.id.step}: a clipped command moved the tool by {max(moved):.4f} m")
                steps += 1
            last = obs
            k = obs.id.step
            if k % 3 == 0:
                wrong = StepId(env=obs.id.env, episode=obs.id.episode, step=k + 5)
                writer.write(Command(header=obs.header, id=wrong, action=[1.0, 1.0, 1.0, 1.0], task="reach", source="peer:wrong-id"))
            if k % 5 == 4:
                action, sent_kind = [float("nan"), inf, -inf, float("nan")], "nan"
            elif k % 7 == 6:
                action, sent_kind = [1e30, -1e30, 1e9, 5.0], "huge"
            else:
                action, sent_kind = [0.5, -0.5, 0.2, -1.0], "normal"
            writer.write(Command(header=obs.header, id=obs.id, action=action, task="reach", source="peer:fuzz"))
        if clock_reader is not None:
            clock_ns += [c.clock.sec * 1_000_000_000 + c.clock.nanosec for c in valid(clock_reader.take(N=100), Clock)]
        time.sleep(0.0005)
    if args.clock:
        # Simulation time advances by one control step (50 ms) per step, never backwards.
        distinct = sorted(set(clock_ns))
        if len(distinct) < args.count // 2:
            problems.append(f"only {len(distinct)} distinct /clock values for {steps} steps")
        elif any(b < a for a, b in zip(clock_ns, clock_ns[1:])):
            problems.append("/clock went backwards")
        elif any((b - a) % 50_000_000 != 0 for a, b in zip(distinct, distinct[1:])):
            problems.append(f"/clock does not advance in 50 ms steps: {distinct[:6]}")
    ok = not problems and steps >= args.count
    print(json.dumps({"scenario": "drive", "steps": steps, "problems": problems[:10], "ok": ok}))
    return 0 if ok else 1


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", choices=["respond", "initiate", "negative", "drive"])
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "0")))
    parser.add_argument("--ns", default="/lfgp", help="the Rust node's namespace")
    parser.add_argument("--count", type=int, default=20, help="round trips or samples needed")
    parser.add_argument("--seconds", type=float, default=20.0, help="give up after this long")
    parser.add_argument("--scale", type=float, default=0.5, help="echo action scale")
    parser.add_argument("--task", default="peer", help="task label in commands")
    parser.add_argument("--source", default="bench:echo", help="expected command source (initiate)")
    parser.add_argument("--clock", action="store_true", help="also check the simulator's /clock (drive)")
    parser.add_argument("--expect-log", default="", help="text some /rosout message must contain (initiate)")
    args = parser.parse_args()
    sys.exit({"respond": respond, "initiate": initiate, "negative": negative, "drive": drive}[args.scenario](args))


if __name__ == "__main__":
    main()
