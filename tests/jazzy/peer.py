"""A real ROS 2 Jazzy node (rclpy on rmw_fastrtps_cpp, Jazzy's default RMW) talking to the suite.

The message types are the ones rosidl generated when colcon built msgs/ and tf2_msgs
(tests/jazzy/setup.sh); the parameter calls are rclpy's own AsyncParameterClient, so every
exchange is what a Jazzy user's node does.

Scenarios (each prints one JSON line of results and exits 0 only if every check passed):
  sim          drive a lockstep sim_node through lfgp_msgs, watch task_status, joint_states,
               /tf, /tf_static, robot_description, markers and /rosout, call reset, and list,
               describe, get and set its parameters (lockstep_repeat_ms takes effect; a read-only
               one is refused with the reason)
  sim-rate     set rate_hz of a realtime sim_node and see its step rate follow
  policy       publish observations to policy_node, check every one is answered, and switch its
               mode and exploration_steps while it runs
  streams      publish one actor's observation and command streams for learner_node to join
"""

import argparse
import json
import math
import sys
import time

import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data

from lfgp_msgs.msg import Command, Observation, StepId, TaskStatus
from lfgp_msgs.srv import ResetEnv
from rcl_interfaces.msg import Log, ParameterType
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

STATE_DIM = 59


def qos(depth, reliable=True, latched=False):
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


CONTROL = qos(100)
LATCHED = qos(1, latched=True)


class Checks:
    def __init__(self):
        self.problems = []
        self.result = {}

    def check(self, ok, what):
        if not ok:
            self.problems.append(what)
        return ok

    def finish(self):
        self.result["problems"] = self.problems
        print(json.dumps(self.result), flush=True)
        return 0 if not self.problems else 1


def spin_until(node, condition, timeout):
    end = time.monotonic() + timeout
    while not condition() and time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)
    return condition()


def spin_for(node, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        rclpy.spin_once(node, timeout_sec=0.02)


def wait_future(node, future, timeout=20.0):
    if not spin_until(node, future.done, timeout):
        raise TimeoutError("no answer within %.0f s" % timeout)
    return future.result()


class Params:
    """rclpy's parameter client on a remote node, waited on synchronously."""

    def __init__(self, node, target):
        self.node = node
        self.client = AsyncParameterClient(node, target)
        if not self.client.wait_for_services(timeout_sec=20.0):
            raise TimeoutError("the parameter services of %s did not appear" % target)

    def list(self):
        return list(wait_future(self.node, self.client.list_parameters()).result.names)

    def describe(self, names):
        return {d.name: d for d in wait_future(self.node, self.client.describe_parameters(names)).descriptors}

    def get(self, names):
        return [parameter_value_to_python(v) for v in wait_future(self.node, self.client.get_parameters(names)).values]

    def set(self, name, value):
        result = wait_future(self.node, self.client.set_parameters([Parameter(name, value=value)])).results[0]
        return result.successful, result.reason


def check_descriptor(c, d, name, type_code, read_only, low=None, high=None, words=None):
    c.check(d.type == type_code, "%s: type %d, expected %d" % (name, d.type, type_code))
    c.check(d.read_only == read_only, "%s: read_only %s" % (name, d.read_only))
    c.check(len(d.description) > 10 and "not implemented" not in d.description, "%s: description %r" % (name, d.description))
    if low is not None:
        ranges = list(d.integer_range) or list(d.floating_point_range)
        c.check(ranges and ranges[0].from_value == low and ranges[0].to_value == high,
                "%s: range %s, expected [%s, %s]" % (name, ranges, low, high))
    if words is not None:
        c.check(words in d.additional_constraints, "%s: constraints %r lack %r" % (name, d.additional_constraints, words))


def scenario_sim(args):
    c = Checks()
    node = Node("jazzy_driver")
    seen = {"task_status": 0, "joint_states": 0, "tf": 0, "tf_static": 0, "robot_description": 0, "markers": 0}
    latest = {}
    rosout = []
    observations = []

    def on_obs(msg):
        observations.append((msg.id.episode, msg.id.step, time.monotonic()))
        latest["obs"] = msg

    def count(key, check=None):
        def callback(msg):
            seen[key] += 1
            if check is not None:
                check(msg)
        return callback

    def on_status(msg):
        latest["status"] = msg

    def on_joints(msg):
        latest["joints"] = msg

    def on_tf(msg):
        latest["tf"] = {t.child_frame_id for t in msg.transforms}

    def on_description(msg):
        latest["description"] = msg.data

    ns = args.ns
    node.create_subscription(Observation, ns + "/observation", on_obs, CONTROL)
    node.create_subscription(TaskStatus, ns + "/task_status", count("task_status", on_status), CONTROL)
    node.create_subscription(JointState, ns + "/joint_states", count("joint_states", on_joints), qos_profile_sensor_data)
    node.create_subscription(TFMessage, "/tf", count("tf", on_tf), qos(100))
    node.create_subscription(TFMessage, "/tf_static", count("tf_static"), LATCHED)
    node.create_subscription(String, ns + "/robot_description", count("robot_description", on_description), LATCHED)
    node.create_subscription(MarkerArray, ns + "/markers", count("markers"), qos(10))
    node.create_subscription(Log, "/rosout", lambda m: rosout.append(m.name), qos(1000, latched=True))
    commands = node.create_publisher(Command, ns + "/command", CONTROL)
    reset = node.create_client(ResetEnv, ns + "/reset")

    if not c.check(spin_until(node, lambda: "obs" in latest, 30.0), "no observation from sim_node in 30 s"):
        return c.finish()
    answered = set()
    steps = 0
    deadline = time.monotonic() + 60.0
    while steps < args.steps and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.05)
        obs = latest["obs"]
        key = (obs.id.episode, obs.id.step)
        if key in answered or obs.truncated:
            continue
        answered.add(key)
        cmd = Command()
        cmd.header.stamp = node.get_clock().now().to_msg()
        cmd.header.frame_id = obs.header.frame_id
        cmd.id = obs.id
        cmd.action = [0.3, 0.0, -0.2, -1.0]
        cmd.task = "reach"
        cmd.source = "jazzy"
        commands.publish(cmd)
        steps += 1
    c.check(steps == args.steps, "drove %d of %d steps in 60 s" % (steps, args.steps))
    spin_until(node, lambda: latest["obs"].id.step >= args.steps, 5.0)
    last = latest["obs"]
    c.result["last_step"] = last.id.step
    c.check(last.id.step == args.steps, "the last observation is step %d, expected %d" % (last.id.step, args.steps))
    c.check(len(last.state) == STATE_DIM and all(math.isfinite(v) for v in last.state), "observation state")
    spin_for(node, 0.5)
    c.result["seen"] = dict(seen)
    for key, n in seen.items():
        c.check(n > 0, "nothing on %s" % key)
    status = latest.get("status")
    c.check(status is not None and len(status.tasks) == len(status.success) == len(status.reward) > 0, "task_status lists")
    joints = latest.get("joints")
    c.check(joints is not None and "panda_joint1" in joints.name and len(joints.position) == len(joints.name), "joint_states")
    c.check({"panda_link1", "panda_hand", "blue_block"} <= latest.get("tf", set()), "/tf frames %s" % latest.get("tf"))
    c.check("<robot" in latest.get("description", ""), "robot_description is no URDF")
    names = set(rosout)
    c.result["rosout_loggers"] = sorted(names)
    c.check(any("sim" in n for n in names), "no /rosout line of sim_node: %s" % sorted(names))

    # The reset service, from an rclpy client.
    if c.check(reset.wait_for_service(timeout_sec=20.0), "reset service not found"):
        request = ResetEnv.Request()
        request.seed = 1234
        request.variant = ""
        response = wait_future(node, reset.call_async(request))
        c.check(response.ok, "reset refused: %s" % response.message)
        c.check(response.observation.id.step == 0 and response.observation.id.episode == last.id.episode + 1,
                "reset observation id %s" % response.observation.id)
        c.check(spin_until(node, lambda: latest["obs"].id.episode == last.id.episode + 1, 10.0), "no observation of the new episode")

    # Parameters, with rclpy's client.
    params = Params(node, args.node)
    listed = params.list()
    c.result["parameters"] = listed
    for name in ("seed", "mode", "rate_hz", "lockstep_repeat_ms", "use_sim_time"):
        c.check(name in listed, "%s not listed" % name)
    d = params.describe(["seed", "mode", "rate_hz", "lockstep_repeat_ms"])
    check_descriptor(c, d["seed"], "seed", ParameterType.PARAMETER_INTEGER, True)
    check_descriptor(c, d["mode"], "mode", ParameterType.PARAMETER_STRING, True, words="one of 'lockstep', 'realtime'")
    check_descriptor(c, d["rate_hz"], "rate_hz", ParameterType.PARAMETER_DOUBLE, False, 0.1, 1000.0)
    check_descriptor(c, d["lockstep_repeat_ms"], "lockstep_repeat_ms", ParameterType.PARAMETER_INTEGER, False, 1, 60000)
    c.check(params.get(["main_task", "lockstep_repeat_ms"]) == ["reach", 100], "get: %s" % params.get(["main_task", "lockstep_repeat_ms"]))
    ok, reason = params.set("seed", 99)
    c.check(not ok and "read-only" in reason, "setting seed: %s %r" % (ok, reason))
    ok, reason = params.set("lockstep_repeat_ms", 0)
    c.check(not ok and "out of range" in reason, "lockstep_repeat_ms 0: %s %r" % (ok, reason))

    # lockstep_repeat_ms takes effect: with no command sent, the pending observation comes again
    # every lockstep_repeat_ms.
    def repeats(seconds):
        spin_for(node, 0.3)
        start = len(observations)
        spin_for(node, seconds)
        return len(observations) - start
    ok, reason = params.set("lockstep_repeat_ms", 1000)
    c.check(ok, "lockstep_repeat_ms 1000 refused: %r" % reason)
    slow = repeats(2.0)
    ok, reason = params.set("lockstep_repeat_ms", 20)
    c.check(ok, "lockstep_repeat_ms 20 refused: %r" % reason)
    fast = repeats(1.0)
    c.result["repeats_per_s"] = {"1000 ms": slow / 2.0, "20 ms": fast / 1.0}
    c.check(slow <= 4, "at 1000 ms the observation came %d times in 2 s" % slow)
    c.check(fast >= 15, "at 20 ms the observation came only %d times in 1 s" % fast)
    c.check(params.get(["lockstep_repeat_ms"]) == [20], "get after set")
    node.destroy_node()
    return c.finish()


def scenario_sim_rate(args):
    c = Checks()
    node = Node("jazzy_rate_watcher")
    stamps = []
    node.create_subscription(Observation, args.ns + "/observation", lambda m: stamps.append(time.monotonic()), CONTROL)
    if not c.check(spin_until(node, lambda: len(stamps) > 3, 30.0), "no observations from the realtime sim_node"):
        return c.finish()
    params = Params(node, args.node)

    def rate(seconds):
        spin_for(node, 0.5)
        start = len(stamps)
        spin_for(node, seconds)
        return (len(stamps) - start) / seconds
    before = rate(2.0)
    ok, reason = params.set("rate_hz", 4.0)
    c.check(ok, "rate_hz 4 refused: %r" % reason)
    after = rate(2.5)
    c.result["steps_per_s"] = {"20 Hz": before, "4 Hz": after}
    c.check(14.0 <= before <= 26.0, "at 20 Hz it stepped %.1f times per second" % before)
    c.check(2.4 <= after <= 6.0, "at 4 Hz it stepped %.1f times per second" % after)
    ok, reason = params.set("mode", "lockstep")
    c.check(not ok and "read-only" in reason, "setting mode: %s %r" % (ok, reason))
    node.destroy_node()
    return c.finish()


def observation(env, episode, step, state):
    obs = Observation()
    obs.header.frame_id = "panda_link0"
    obs.id = StepId(env=env, episode=episode, step=step)
    obs.state = state
    obs.truncated = False
    return obs


def scenario_policy(args):
    c = Checks()
    node = Node("jazzy_observer")
    answers = {}
    foreign = set()
    env = "jazzy_observer"

    def on_command(m):
        if m.id.env != env:
            foreign.add(m.id.env)  # not an answer to this peer: another actor's in the same graph
            return
        answers.setdefault((m.id.episode, m.id.step), [float(v) for v in m.action])

    node.create_subscription(Command, args.ns + "/command", on_command, CONTROL)
    observations = node.create_publisher(Observation, args.ns + "/observation", CONTROL)
    params = Params(node, args.node)
    state = [0.01 * ((7 * i) % 13) for i in range(STATE_DIM)]
    episode = [0]

    def ask(n):
        """n observations of the same state, each a new step; the actions the node answered."""
        episode[0] += 1
        actions = []
        for step in range(n):
            key = (episode[0], step)
            observations.publish(observation(env, episode[0], step, state))
            if not spin_until(node, lambda: key in answers, 10.0):
                c.problems.append("observation %s was not answered" % (key,))
                return actions
            actions.append(answers[key])
        return actions

    spin_for(node, 1.0)
    spread = lambda acts: max(abs(a[i] - acts[0][i]) for a in acts for i in range(4)) if acts else 0.0
    d = params.describe(["mode", "exploration_steps", "seed"])
    check_descriptor(c, d["mode"], "mode", ParameterType.PARAMETER_STRING, False, words="one of 'train', 'eval'")
    check_descriptor(c, d["exploration_steps"], "exploration_steps", ParameterType.PARAMETER_INTEGER, False, 0, 9000000000000000)
    check_descriptor(c, d["seed"], "seed", ParameterType.PARAMETER_INTEGER, True)

    evaluated = ask(args.steps)  # started in eval mode: tanh(mean), the same for the same state
    c.check(len(evaluated) == args.steps, "eval: %d answers" % len(evaluated))
    c.check(spread(evaluated) < 1e-6, "eval actions differ: %s" % evaluated[:3])
    mean = evaluated[0] if evaluated else [0.0] * 4

    ok, reason = params.set("mode", "train")
    c.check(ok, "mode train refused: %r" % reason)
    sampled = ask(args.steps)  # the checkpoint's std is about 0.01: samples lie near tanh(mean)
    c.check(len(sampled) == args.steps, "train: %d answers" % len(sampled))
    far = max(abs(a[i] - mean[i]) for a in sampled for i in range(4)) if sampled else 1.0
    c.check(1e-4 < far < 0.08, "train samples should differ from tanh(mean) by a few hundredths, the furthest by %.5f" % far)

    ok, reason = params.set("exploration_steps", 10 ** 9)
    c.check(ok, "exploration_steps refused: %r" % reason)
    explored = ask(args.steps)  # uniform in [-1, 1]^4
    values = [v for a in explored for v in a]
    far = max(abs(a[i] - mean[i]) for a in explored for i in range(4)) if explored else 0.0
    c.check(far > 0.5 and all(-1.0 <= v <= 1.0 for v in values), "exploration actions should spread over [-1, 1]: furthest %.3f" % far)
    ok, reason = params.set("seed", 5)
    c.check(not ok and "read-only" in reason, "setting seed: %s %r" % (ok, reason))
    ok, reason = params.set("mode", "greedy")
    c.check(not ok and "train" in reason, "mode greedy: %s %r" % (ok, reason))
    c.result["answered"] = len(answers)
    c.result["foreign_envs"] = sorted(foreign)
    c.result["furthest"] = {"train": round(max(abs(a[i] - mean[i]) for a in sampled for i in range(4)), 5) if sampled else None,
                            "explore": round(far, 3)}
    node.destroy_node()
    return c.finish()


def scenario_streams(args):
    c = Checks()
    node = Node("jazzy_actor")
    observations = node.create_publisher(Observation, args.ns + "/observation", CONTROL)
    commands = node.create_publisher(Command, args.ns + "/command", CONTROL)
    env = args.ns  # StepId.env: a simulator's default is its namespace
    if not c.check(spin_until(node, lambda: observations.get_subscription_count() > 0 and commands.get_subscription_count() > 0, 60.0),
                   "learner_node never subscribed to %s" % args.ns):
        return c.finish()
    spin_for(node, 0.5)
    sent = 0
    for episode in range(args.episodes):
        for step in range(args.steps + 1):
            state = [math.sin(0.1 * step + 0.01 * i + episode) for i in range(STATE_DIM)]
            obs = observation(env, episode, step, state)
            obs.truncated = step == args.steps
            observations.publish(obs)
            if step < args.steps:
                cmd = Command()
                cmd.header.frame_id = "panda_link0"
                cmd.id = obs.id
                cmd.action = [0.1, -0.1, 0.05, -1.0 if step % 2 else 1.0]
                cmd.task = "reach"
                cmd.source = "jazzy"
                commands.publish(cmd)
                sent += 1
            if step % 20 == 0:
                spin_for(node, 0.01)
    spin_for(node, 2.0)
    c.result["commands_sent"] = sent
    node.destroy_node()
    return c.finish()


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("scenario", choices=["sim", "sim-rate", "policy", "streams"])
    parser.add_argument("--ns", default="/lfgp")
    parser.add_argument("--node", default="/lfgp/sim", help="fully qualified name of the node whose parameters are used")
    parser.add_argument("--steps", type=int, default=40)
    parser.add_argument("--episodes", type=int, default=2)
    args = parser.parse_args()
    rclpy.init()
    try:
        code = {"sim": scenario_sim, "sim-rate": scenario_sim_rate, "policy": scenario_policy, "streams": scenario_streams}[args.scenario](args)
    finally:
        rclpy.try_shutdown()
    sys.exit(code)


if __name__ == "__main__":
    main()
