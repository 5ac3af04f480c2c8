"""The bad-input table, ROS side: node parameters, Reconfigure requests, the replay node.

What is tested and why
----------------------
* A start-up value for a parameter a node does not have (``--ros-args -p
  nope:=1``): rclpy keeps it and ignores it, so a misspelt parameter would
  leave the node on its default without a word. The node's ``main`` must exit
  with status 2 and one line naming the node, the parameter and the value.
* A live ``set_parameters`` of an undeclared name, through the node's
  parameter service as ``ros2 param set`` sends it: refused with a reason that
  names it (rclpy's own reason lists no name); bad values of declared ones
  name the parameter and the value.
* Reconfigure requests with fields out of range: ``success`` false and a
  message naming the field and the value, with the same bounds as a mission
  file and the command line (one validator).
* The replay node: bags that are not bags are one line and status 2; a
  half-cut bag is played up to its last complete chunk with a warning.

In-process rclpy, each test on its own context (the node ``main`` calls use the
default one, as a process would); DDS stays on loopback in the run's domain.
"""

import importlib
import math
import os
import signal

import pytest
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_helpers import optimizer_in_thread
from test_bad_inputs import status_bag

from auv_reconfig.core.tasks import Task
from auv_reconfig.nodes import replay
from auv_reconfig.nodes.controller import ControllerNode
from auv_reconfig.ros import conversions as cv
from auv_reconfig_interfaces.msg import PropulsionConfig, TaskSpec
from auv_reconfig_interfaces.srv import Reconfigure

pytestmark = pytest.mark.ros


@pytest.fixture
def own_signals():
    """Give pytest its SIGINT/SIGTERM handlers back: a node's main installs its own."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    yield
    for s, handler in saved.items():
        signal.signal(s, handler)


# -- parameters --------------------------------------------------------------------------
@pytest.mark.parametrize(("node", "ros_args", "words"), [
    ("controller", ["-p", "nope:=1"], ["nope:=1", "/auv/controller", "kp"]),
    ("controller", ["-p", "kp_typo:=[1.0, 2.0]"], ["kp_typo:=[1.0, 2.0]"]),
    ("allocator", ["-p", "nope:=true"], ["nope:=True", "/auv/allocator"]),
])
def test_undeclared_start_up_parameter_is_one_line(node, ros_args, words, own_signals, capsys):
    """Exit 2 before any work, one line: ``<node>: <name>:=<value>: not a parameter ...``."""
    main = importlib.import_module(f"auv_reconfig.nodes.{node}").main
    status = main([node, "--ros-args", "-r", "__ns:=/auv", *ros_args])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1, err
    assert err[0].startswith(f"{node}: ") and "not a parameter of node" in err[0], err[0]
    for word in words:
        assert word in err[0], err[0]


@pytest.fixture
def special(tmp_path):
    """{name: path} of file parameters that are not regular files or are too large."""
    fifo = tmp_path / "fifo.yaml"
    os.mkfifo(fifo)
    big = tmp_path / "big.yaml"
    big.write_bytes(b"#" * (4 * 2**20) + b"\n")
    return {"zero": "/dev/zero", "fifo": str(fifo), "big": str(big), "dir": str(tmp_path)}


@pytest.mark.parametrize(("node", "param", "file", "words"), [
    ("controller", "vehicle_file", "zero", ["/dev/zero: file:", "a character device"]),
    ("allocator", "vehicle_file", "fifo", ["{fifo}: file:", "a FIFO"]),
    ("simulator", "vehicle_file", "big", ["{big}: file:", "4 MiB"]),
    ("supervisor", "mission_file", "zero", ["/dev/zero: file:", "a character device"]),
    ("supervisor", "mission_file", "dir", ["{dir}: file:", "a directory"]),
    ("optimizer", "vehicle_file", "fifo", ["{fifo}: file:", "a FIFO"]),
    ("recorder", "mission_file", "zero", ["mission_file: /dev/zero:", "a character device"]),
])
def test_file_parameter_that_is_not_a_regular_file_is_one_line(node, param, file, words,
                                                                special, own_signals, capsys,
                                                                tmp_path):
    """Exit 2 at start-up, one line ``<node>: ...`` naming the file; nothing read from it."""
    main = importlib.import_module(f"auv_reconfig.nodes.{node}").main
    extra = ["-p", f"output:={tmp_path / 'bag'}"] if node == "recorder" else []
    status = main([node, "--ros-args", "-r", "__ns:=/auv", "-p", f"{param}:={special[file]}",
                   *extra])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2, err
    assert len(err) == 1 and err[0].startswith(f"{node}: "), err
    for word in words:
        assert word.format(**special) in err[0], err[0]
    assert not (tmp_path / "bag").exists()


@pytest.fixture
def controller():
    """(controller node, client node, executor spinning both) on a context of its own."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = ControllerNode(context=ctx, namespace="auv")
    client = rclpy.create_node("param_client", context=ctx)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    ex.add_node(client)
    yield node, client, ex
    ex.shutdown()
    client.destroy_node()
    node.destroy_node()
    rclpy.try_shutdown(context=ctx)


@pytest.mark.parametrize(("name", "value", "words"), [
    ("nope", 1, ["'nope'", "controller", "kp"]),
    ("kp", [1e12] * 6, ["kp:", "<= 100.0", "1000000000000.0"]),
    ("kd", [1.0] * 5, ["kd:", "needs 6"]),
    ("tracking_point", [50.0, 0.0, 0.0], ["tracking_point:", "<= 10.0", "50.0"]),
    ("blend_time", math.nan, ["blend_time", "nan"]),
    ("vehicle_file", "other.yaml", ["vehicle_file", "read-only"]),
])
def test_live_set_is_refused_with_a_reason(name, value, words, controller):
    """``ros2 param set /auv/controller <name> <value>``: refused, the reason names it."""
    node, client_node, ex = controller
    client = client_node.create_client(SetParameters, "/auv/controller/set_parameters")
    assert client.wait_for_service(timeout_sec=10.0)
    future = client.call_async(SetParameters.Request(
        parameters=[Parameter(name, value=value).to_parameter_msg()]))
    ex.spin_until_future_complete(future, timeout_sec=10.0)
    assert future.done(), "no answer"
    (result,) = future.result().results
    assert not result.successful
    for word in words:
        assert word in result.reason, result.reason
    assert list(node.get_parameter("kp").value) == [0.4, 0.4, 0.4, 1.0, 1.0, 0.4]


# -- Reconfigure requests ---------------------------------------------------------------
TASK = Task(name="hold_short", kind="station_keeping", dt=0.05, duration=10.0,
            start=(0.0, 0.0, 5.0), goal=(0.5, 0.0, 5.0), speed=0.3, current=(0.1, 0.0, 0.0))


@pytest.fixture(scope="module")
def optimizer():
    """(optimizer node, client, client executor); the optimizer spins in a thread."""
    with optimizer_in_thread("bad_request_client", threads=2) as (node, client_node, cex):
        client = client_node.create_client(Reconfigure, "/optimizer/reconfigure")
        assert client.wait_for_service(timeout_sec=10.0)
        yield node, client, cex


def _set(*pairs):
    """An edit of a request: set each dotted attribute ``path`` to ``value`` (pairs)."""
    def edit(req):
        for path, value in zip(pairs[::2], pairs[1::2], strict=True):
            *head, last = path.split(".")
            obj = req
            for part in head:
                obj = getattr(obj, part)
            setattr(obj, last, value)
    return edit


@pytest.mark.parametrize(("edit", "words"), [
    pytest.param(_set("task.speed", 50.0), ["task.speed:", "<= 5.0", "50.0"], id="speed 50"),
    pytest.param(_set("task.goal.x", 1e12), ["task.goal[0]:", "1000000000000.0"],
                 id="goal 1e12 m"),
    pytest.param(_set("task.kind", "transit", "task.duration", 0.0, "task.goal.x", 1e5),
                 ["task.goal:", "control steps", "at most 1000000"],
                 id="transit of 100 km over the step limit"),
    pytest.param(_set("task.goal.x", 1e5), ["task.duration:", "shorter than"],
                 id="station keeping 100 km away in 10 s"),
    pytest.param(_set("task.kind", "transit", "task.duration", 0.0, "task.goal.x", 0.0),
                 ["task.goal:", "is 0 m from the start", "a transit must move"],
                 id="transit of zero length"),
    pytest.param(_set("task.duration", 0.0), ["task.duration:", "required"],
                 id="station keeping without duration"),
    pytest.param(_set("task.current.x", 5.0), ["task.current[0]:", "<= 3.0", "5.0"],
                 id="current 5 m/s"),
    pytest.param(_set("task.duration", math.nan), ["task.duration:", "finite"],
                 id="duration nan"),
    pytest.param(_set("task.kind", "hover"), ["task.kind:", "'hover'"], id="kind hover"),
    pytest.param(_set("population", 3), ["population:", "[4, 10000]", "3"], id="population 3"),
    pytest.param(_set("generations", 200000), ["generations:", "200000"],
                 id="generations 200000"),
    pytest.param(_set("deadline", -1.0), ["deadline:", "-1.0"], id="deadline -1"),
    pytest.param(_set("deadline", math.inf), ["deadline:", "inf"], id="deadline inf"),
    pytest.param(_set("ensemble", 100), ["ensemble:", "[1, 64]", "100"], id="ensemble 100"),
    pytest.param(_set("beta", math.nan), ["beta:", "nan"], id="beta nan"),
    pytest.param(_set("start_state", [0.0] * 5), ["start_state:", "12 numbers", "5"],
                 id="start state of 5"),
    pytest.param(_set("start_state", [math.nan] * 12), ["start_state:", "finite"],
                 id="start state nan"),
    pytest.param(_set("current.kp", [1e12] * 6), ["current.kp:", "[0, 100]",
                                                          "1000000000000.0"],
                 id="current kp 1e12"),
    pytest.param(_set("current.tracking_point.x", 50.0), ["current.tracking_point:",
                                                          "10 m", "50.0"],
                 id="current tracking point 50 m"),
    pytest.param(_set("current.azimuth", [0.0, 0.0]), ["current.azimuth:", "needs 4"],
                 id="current of two thrusters"),
    pytest.param(_set("efficiency", [2.0, 1.0, 1.0, 1.0]), ["efficiency", "2.0"],
                 id="efficiency 2"),
    pytest.param(_set("vehicle", "bluerov2_heavy"), ["vehicle:", "'bluerov2_heavy'"],
                 id="another vehicle"),
])
def test_bad_request_is_refused_naming_the_field(edit, words, optimizer):
    """``success`` false, one line ``invalid request: <field>: ... got <value>``."""
    node, client, cex = optimizer
    req = Reconfigure.Request()
    req.task = cv.task_to_msg(TASK, TaskSpec)
    req.current = cv.config_to_msg(node.vehicle.baseline_configuration, PropulsionConfig)
    req.vehicle = node.vehicle.name
    req.population, req.generations, req.seed = 8, 2, 1
    edit(req)
    future = client.call_async(req)
    cex.spin_until_future_complete(future, timeout_sec=60.0)
    assert future.done(), "no answer"
    res = future.result()
    assert not res.success
    assert res.message.startswith("invalid request: ") and "\n" not in res.message
    for word in words:
        assert word in res.message, res.message


# -- the replay node ------------------------------------------------------------------
@pytest.fixture
def bags(tmp_path):
    """{name: path} of the replay inputs."""
    junk = tmp_path / "random.mcap"
    junk.write_bytes(bytes(range(256)) * 16)
    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    fifo = tmp_path / "fifo.mcap"
    os.mkfifo(fifo)
    return {"random": junk, "empty": empty, "missing": tmp_path / "missing", "fifo": fifo,
            "half": status_bag(tmp_path / "half", cut=True),
            "whole": status_bag(tmp_path / "whole", n=20)}


@pytest.mark.parametrize(("args", "words"), [
    (["{random}"], ["{random}", "not an MCAP file"]),
    (["{empty}"], ["{empty}", "not an MCAP file"]),
    (["{missing}"], ["{missing}", "no such bag"]),
    (["/dev/zero"], ["/dev/zero: is a character device, not a regular file"]),
    (["{fifo}"], ["{fifo}: is a FIFO, not a regular file"]),
    (["{whole}", "--rate", "0"], ["--rate", "0"]),
    (["{whole}", "--rate", "fast"], ["--rate", "'fast'"]),
    (["{whole}", "--topics", "/nope"], ["no topic /nope"]),
])
def test_replay_refuses_in_one_line(args, words, bags, own_signals, capsys):
    """Status 2 and one line ``replay: ...`` naming the bag or the option."""
    status = replay.main([a.format(**bags) for a in args])
    err = capsys.readouterr().err.strip().splitlines()
    assert status == 2
    assert len(err) == 1 and err[0].startswith("replay: "), err
    for word in words:
        assert word.format(**bags) in err[0], err[0]


def test_replay_of_a_half_cut_bag_warns(bags, own_signals, capsys):
    """It plays what is complete, and says first that the bag was cut short."""
    status = replay.main([str(bags["half"]), "--rate", "100", "--quiet", "--timeout", "5"])
    err = capsys.readouterr().err
    assert status == 0, err
    assert f"replay: warning: {bags['half']}" in err and "was not closed" in err
    assert "bag repair" in err
