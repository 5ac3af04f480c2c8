"""Fast-tier rules that keep a callback from raising into the executor (no ROS needed).

Why: rclpy 7.1.6's EventsExecutor, which the loop nodes spin on, kills the process
with SIGSEGV when a *task* raises (a future's done callback runs as one) and the
executor has one node (ros2/rclpy#1641; ``test_nodes_executor.py`` shows it). The
supervisor died that way: one line of it logged a look-ahead answer at INFO or WARN
depending on the answer, and rclpy refuses to log one call site at a second severity
(``ValueError: Logger severity cannot be changed between calls``), so the first
refused look-ahead after a successful one raised inside its done callback.

Checked on every module of the package, parsed with ``ast``:

* no code reaches a future's done callbacks but ``SuiteNode.when_done``
  (``ros/node.py``), which keeps what a callback raises out of the executor;
* no logger method is chosen at run time: a severity method is only ever called,
  never stored (``a.info if c else a.warn``, ``{0: a.info, 3: a.warn}[s]``), nor
  looked up (``getattr(logger, level)``), nor given as an argument
  (``logger.log(msg, severity)``): one call site, one severity;
* the checker flags each of those forms, so the rules cannot pass by looking at nothing.
"""

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / 'auv_reconfig'
SEVERITIES = {'debug', 'info', 'warn', 'warning', 'error', 'fatal'}
WHEN_DONE_HOME = PACKAGE / 'ros' / 'node.py'


def _is_severity(node):
    return isinstance(node, ast.Attribute) and node.attr in SEVERITIES


def _mentions_logger(node):
    return any(isinstance(n, ast.Attribute) and n.attr == 'get_logger'
               or isinstance(n, ast.Name) and 'log' in n.id.lower() for n in ast.walk(node))


def violations(source, filename='<source>', when_done_home=False):
    """Rule breaks in Python ``source``: list of (line, description)."""
    found = []
    tree = ast.parse(source, filename=filename)
    called = {id(n.func) for n in ast.walk(tree) if isinstance(n, ast.Call)}
    for node in ast.walk(tree):
        if _is_severity(node) and id(node) not in called and _mentions_logger(node.value):
            found.append((node.lineno, 'logger method stored, not called (one call site, '
                          'several severities)'))
        if not isinstance(node, ast.Call):
            continue
        func = node.func
        if isinstance(func, ast.Attribute) and func.attr == 'add_done_callback' \
                and not when_done_home:
            found.append((node.lineno, 'add_done_callback outside SuiteNode.when_done'))
        if isinstance(func, ast.Name) and func.id == 'getattr' and node.args \
                and _mentions_logger(node.args[0]):
            found.append((node.lineno, 'logger method looked up by name'))
        if isinstance(func, ast.Attribute) and func.attr == 'log' and len(node.args) >= 2 \
                and _mentions_logger(func.value):
            found.append((node.lineno, 'logger.log with a severity argument'))
    return found


def _files():
    return sorted(PACKAGE.rglob('*.py'))


def test_the_scan_covers_the_nodes():
    names = {p.stem for p in _files()}
    assert {'supervisor', 'simulator', 'controller', 'allocator', 'optimizer', 'recorder',
            'node', 'runner'} <= names


@pytest.mark.parametrize('path', _files(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_callback_can_raise_into_the_executor(path):
    found = violations(path.read_text(encoding='utf-8'), str(path),
                       when_done_home=path == WHEN_DONE_HOME)
    assert not found, '\n'.join(f'{path}:{line}: {what}' for line, what in found)


@pytest.mark.parametrize('source', [
    'level = self.get_logger().info if ok else self.get_logger().warn\nlevel("x")',
    'log = logger.info if ok else logger.error',
    'log = {0: self.get_logger().info, 3: self.get_logger().warn}.get(code)',
    'getattr(self.get_logger(), "warn")("x")',
    'self.get_logger().log("x", severity)',
    'future.add_done_callback(self._on_answer)',
])
def test_checker_flags_each_form(source):
    assert violations(source)


@pytest.mark.parametrize('source', [
    'if ok:\n    self.get_logger().info("x")\nelse:\n    self.get_logger().warn("x")',
    'self.when_done(future, self._on_answer)',
    'getattr(msg, "name")',
    'np.log(x, out)',
])
def test_checker_accepts_the_allowed_forms(source):
    assert not violations(source)
