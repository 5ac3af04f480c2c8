"""The lint tier: ``ruff check`` with the rules in pyproject.toml, and the type check.

The type check is mypy (configured in pyproject.toml) over ``core/``,
``recording/`` and ``analysis/``, whose public functions and methods carry type
annotations on every parameter and on the return: that is checked here from the
source (``ast``), so a new function cannot leave the checked set unannotated.
"""

import ast
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parent.parent
LINTED = ['auv_reconfig', 'test', 'tools', 'bench', 'launch', 'setup.py']
TYPED = ['core', 'recording', 'analysis']


def test_ruff_check_passes():
    """Ruff, from this interpreter's environment, reports nothing."""
    targets = [name for name in LINTED if (REPO_ROOT / name).exists()]
    result = subprocess.run(
        [sys.executable, '-m', 'ruff', 'check', '--output-format', 'concise', *targets],
        cwd=REPO_ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    if result.returncode != 0:
        pytest.fail(f'ruff check failed:\n{result.stdout}{result.stderr}', pytrace=False)


def test_mypy_passes():
    """mypy, from this interpreter's environment, finds no type error in the typed packages."""
    result = subprocess.run([sys.executable, '-m', 'mypy', '--no-error-summary'], cwd=REPO_ROOT,
                            capture_output=True, text=True, timeout=600)
    if result.returncode != 0:
        pytest.fail(f'mypy failed:\n{result.stdout}{result.stderr}', pytrace=False)


def unannotated(source):
    """Public functions and methods of ``source`` lacking an annotation: [(line, what)].

    Public: not starting with ``_`` (``__init__`` counts: its parameters are the
    class's), at module level or in a public class; ``self`` / ``cls`` need none.
    """
    found = []

    def visit(body, owner):
        for node in body:
            if isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
                visit(node.body, f'{owner}{node.name}.')
            elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                if node.name.startswith('_') and node.name != '__init__':
                    continue
                a = node.args
                params = [*a.posonlyargs, *a.args, *a.kwonlyargs]
                if owner and params and params[0].arg in ('self', 'cls'):
                    params = params[1:]
                params += [p for p in (a.vararg, a.kwarg) if p is not None]
                missing = [p.arg for p in params if p.annotation is None]
                if node.returns is None and node.name != '__init__':
                    missing.append('return')
                if missing:
                    found.append((node.lineno, f"{owner}{node.name}: {', '.join(missing)}"))

    visit(ast.parse(source).body, '')
    return found


def _typed_files():
    return sorted(p for pkg in TYPED for p in (REPO_ROOT / 'auv_reconfig' / pkg).rglob('*.py'))


@pytest.mark.parametrize('path', _typed_files(), ids=lambda p: str(p.relative_to(REPO_ROOT)))
def test_public_functions_are_annotated(path):
    assert unannotated(path.read_text(encoding='utf-8')) == []


@pytest.mark.parametrize('source, missing', [
    ('def f(x): return x\n', ['x', 'return']),
    ('def f(x: int): return x\n', ['return']),
    ('def f(*a: int, **k) -> None: pass\n', ['k']),
    ('class A:\n    def __init__(self, n): pass\n', ['n']),
    ('class A:\n    def m(self) -> int: return 1\n    def n(self, v) -> int: return v\n',
     ['v']),
])
def test_the_annotation_check_finds_what_is_missing(source, missing):
    (line, what), = unannotated(source)
    assert what.split(': ', 1)[1].split(', ') == missing


@pytest.mark.parametrize('source', [
    'def _private(x): return x\n',
    'class _Hidden:\n    def m(self, x): return x\n',
    'def f(x: int, *, y: float = 0.0) -> float: return x + y\n',
    'class A:\n    @classmethod\n    def make(cls) -> "A": return cls()\n',
])
def test_the_annotation_check_passes_what_it_should(source):
    assert unannotated(source) == []
