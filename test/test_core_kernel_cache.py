"""The kernels' numba cache is dropped when a file they inline code from changes (fast tier).

numba's cache index checks only the cached function's own file, but the kernels
inline math3d's rotation and Euler-rate map (and vkernels the scalar kernels'
pieces): ``kernels.forget_stale_cache`` removes the module's cache files older
than any such source, and only those, before anything is loaded. Checked on a
folder of cache files made by hand, and on the real modules' wiring.
"""

import os
from pathlib import Path

from auv_reconfig.core import kernels, math3d, vkernels


def _touch(path, mtime):
    path.write_text('x')
    os.utime(path, (mtime, mtime))
    return path


def test_only_the_modules_cache_files_older_than_a_source_go(tmp_path):
    cache = tmp_path / '__pycache__'
    cache.mkdir()
    module = _touch(tmp_path / 'kernels.py', 1000.0)
    source = _touch(tmp_path / 'math3d.py', 2000.0)
    old = [_touch(cache / f'kernels.rot-10.py311.{ext}', 1500.0) for ext in ('nbi', 'nbc')]
    fresh = _touch(cache / 'kernels.wrap-20.py311.nbi', 2500.0)
    other = _touch(cache / 'vkernels._run-30.py311.nbi', 1500.0)  # another module's
    pyc = _touch(cache / 'kernels.cpython-311.pyc', 1500.0)
    assert kernels.forget_stale_cache(str(module), (str(source),), cache) == 2
    assert not any(p.exists() for p in old)
    assert fresh.exists() and other.exists() and pyc.exists()
    assert kernels.forget_stale_cache(str(module), (str(source),), cache) == 0


def test_the_kernels_share_one_rotation_euler_rate_map_and_force_model():
    """Both kernels compile math3d's functions and one force model (no copies of their own)."""
    assert kernels.rzyx.py_func is math3d.rzyx_entries
    assert kernels.euler_rates.py_func is math3d.euler_rates
    assert vkernels.rzyx is kernels.rzyx and vkernels.euler_rates is kernels.euler_rates
    for module in (kernels, vkernels):
        text = Path(module.__file__).read_text()
        assert '1e-6' not in text and 'cpsi * cth' not in text, module.__name__
    # The model's forces (C(ν)ν + D(ν)ν + g(η)) are written once, in kernels.model_forces.
    both = Path(kernels.__file__).read_text() + Path(vkernels.__file__).read_text()
    assert both.count('wxv0 = q * w - r * v') == 1
    assert vkernels.model_forces is kernels.model_forces


def test_the_euler_rate_map_is_guarded_at_ninety_degrees():
    import numpy as np

    T = math3d.Tzyx(0.3, np.pi / 2)  # noqa: N806
    assert np.all(np.isfinite(T))
    rates = math3d.euler_rates(np.cos(0.3), np.sin(0.3), np.cos(np.pi / 2), 1.0, 0.1, 0.2, 0.3)
    np.testing.assert_allclose(T @ [0.1, 0.2, 0.3], rates[:3])
    assert abs(rates[3]) == math3d.COS_THETA_GUARD
