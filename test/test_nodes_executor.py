"""The loop nodes' executor: a raising done callback ends a node with its traceback, never SIGSEGV.

rclpy runs a future's done callbacks as executor tasks. rclpy 7.1.6's EventsExecutor
(what ``ros/runner.py`` gives the loop nodes) dereferences a null handle when a task
raises and the executor has exactly one node — every node process of the suite — so
the process dies with ``Fatal Python error: Segmentation fault`` in ``spin_once``
(ros2/rclpy#1641, fixed by #1718 after 7.1.6). That is how the supervisor died
(``test_callback_rules.py`` says which of its lines raised). Here, each in its own
process (a crash must not take the test run with it):

* the upstream defect itself, so the day a release fixes it this test says so and
  ``SuiteNode.when_done``'s reason can be revisited;
* a suite node whose service answer's ``when_done`` callback raises, spun by
  ``ros.runner.run`` on either executor: exit status 1, the traceback and the
  exception in its output, no segmentation fault.
"""

import signal
import subprocess
import sys

import pytest

pytestmark = pytest.mark.ros

UPSTREAM = """
import rclpy
from rclpy.experimental import EventsExecutor
from rclpy.task import Future
rclpy.init()
node = rclpy.create_node('one_node')
executor = EventsExecutor()
executor.add_node(node)
future = Future(executor=executor)
future.add_done_callback(lambda f: 1 / 0)
future.set_result(None)
executor.spin_once(timeout_sec=1.0)
print('spin_once returned')
"""

SUITE_NODE = """
from std_srvs.srv import Trigger

from auv_reconfig.ros.node import SuiteNode
from auv_reconfig.ros.runner import entry, run


class Asker(SuiteNode):
    def __init__(self):
        super().__init__('asker', sim_time=False)
        self.exit_code = None
        self.create_service(Trigger, '~/ask', lambda req, res: res)
        self.client = self.create_client(Trigger, '~/ask')
        self.timer = self.create_timer(0.05, self.ask)

    def ask(self):
        if self.client.service_is_ready():
            self.timer.cancel()
            self.when_done(self.client.call_async(Trigger.Request()), self.on_answer)

    def on_answer(self, future):
        raise RuntimeError('a bug in a done callback')


entry(lambda: run(Asker, name='asker'))()
"""


def _run(script, env, **extra):
    return subprocess.run([sys.executable, '-c', script], env={**env, **extra},
                          capture_output=True, text=True, timeout=60)


def test_rclpy_events_executor_still_segfaults_on_a_raising_task(ros_env):
    proc = _run(UPSTREAM, ros_env)
    assert proc.returncode == -signal.SIGSEGV, (
        'rclpy\'s EventsExecutor no longer crashes on a raising task (ros2/rclpy#1718 is '
        'in this rclpy?): SuiteNode.when_done and the README\'s executor notes may be '
        f'revisited. status {proc.returncode}\n{proc.stdout}{proc.stderr}')
    assert 'Segmentation fault' in proc.stderr


@pytest.mark.parametrize('executor', ['events', 'single'])
def test_a_raising_done_callback_ends_the_node_with_its_traceback(ros_env, executor):
    proc = _run(SUITE_NODE, ros_env, AUV_RECONFIG_EXECUTOR=executor)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 1, out
    assert 'Segmentation fault' not in out and 'Fatal Python error' not in out, out
    assert 'Traceback' in out and 'RuntimeError: a bug in a done callback' in out, out
    assert 'in on_answer' in out, out  # the callback's own frame is in the traceback
