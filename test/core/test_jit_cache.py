"""numba's cache folder follows the core's sources (a stale kernel would fly an old law)."""

import shutil

import pytest
from quad_ftc.core import jit
from quad_ftc.core.control.external import import_file


def test_an_edit_anywhere_in_the_core_moves_the_cache(tmp_path, monkeypatch):
    monkeypatch.delenv('NUMBA_CACHE_DIR', raising=False)
    monkeypatch.setenv('XDG_CACHE_HOME', str(tmp_path / 'cache'))
    here = jit.cache_dir()
    assert here == tmp_path / 'cache' / 'quad_ftc' / 'numba' / jit.source_hash()
    core = tmp_path / 'core'
    shutil.copytree(jit.CORE_DIR, core, ignore=shutil.ignore_patterns('__pycache__'))
    monkeypatch.setattr(jit, 'CORE_DIR', core)
    assert jit.cache_dir() == here                     # same sources, same folder
    attitude = core / 'control' / 'attitude.py'        # a callee of the flight kernel
    attitude.write_text(attitude.read_text() + '\n# an edit\n')
    moved = jit.cache_dir()
    assert moved.parent == here.parent and moved != here
    monkeypatch.setenv('NUMBA_CACHE_DIR', str(tmp_path / 'mine'))
    assert jit.cache_dir() == tmp_path / 'mine'


@pytest.mark.skipif(not jit.JIT_ENABLED, reason='numba dispatchers')
def test_a_module_that_names_a_kernel_after_its_first_call_compiles(tmp_path):
    # flight_kernel.law_kernel writes a module whose ``attitude_command`` is an outside
    # law's ``command``, which may already have been called tick by tick: its own name for
    # the kernel must still become the dispatcher (it stayed a Kernel, which numba cannot
    # type: TypingError on a fresh cache).
    callee = jit.jit(_plus_one)
    assert callee(1.0) == 2.0   # dispatched before the module below exists
    source = tmp_path / 'quad_ftc_late_caller.py'
    source.write_text('from quad_ftc.core.jit import jit\n\n\n@jit\ndef outer(x):\n'
                      '    return callee(x) * 2.0\n')
    module = import_file(source, 'quad_ftc_late_caller')
    module.callee = callee
    assert module.outer(1.0) == 4.0


def _plus_one(x):
    return x + 1.0
