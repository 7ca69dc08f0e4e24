"""numba's cache folder follows the core's sources (a stale kernel would fly an old law)."""

import shutil

from quad_ftc.core import jit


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
