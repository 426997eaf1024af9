"""The boundary of jdr.rectify: read-only inputs, checked outputs, checked options."""

import re

import numpy as np
import pytest

import jdr
from jdr.cfa import mosaic
from jdr.errors import JdrInputError
from jdr.methods import MethodOutputError, _registry, register_method
from jdr.methods.lan2020 import CONFIGS


@pytest.fixture
def case(smooth_pair):
    fisheye, _, rmap = smooth_pair
    return mosaic(fisheye), rmap.map_x, rmap.map_y


@pytest.fixture
def scratch_registry(monkeypatch):
    _registry._load_builtins()
    monkeypatch.setattr(_registry, "_REGISTRY", dict(_registry._REGISTRY))


def _register(name, function, **kwargs):
    register_method(name, description="test method", **kwargs)(function)


@pytest.mark.parametrize("corrupt, message", [
    (lambda out: out.fill(np.nan), "49152 non-finite values (NaN or infinity) of 49152"),
    (lambda out: out.__setitem__((0, 0, 0), np.inf), "1 non-finite"),
    (lambda out: out.__imul__(255), "far outside [0, 1]"),
])
def test_bad_outputs_are_refused(case, scratch_registry, corrupt, message):
    def method(bayer, map_x, map_y, *, pattern, sigma=None):
        out = jdr.rectify(bayer, map_x, map_y, method="bilinear", pattern=pattern).copy()
        corrupt(out)
        return out

    _register("corrupting", method)
    with pytest.raises(MethodOutputError, match=re.escape(message)):
        jdr.rectify(*case, method="corrupting")


def test_overshoot_is_clipped_not_refused(case, scratch_registry):
    _register("overshoot", lambda bayer, map_x, map_y, *, pattern, sigma=None: np.full(map_x.shape + (3,), 1.7))
    assert jdr.rectify(*case, method="overshoot").max() == 1.0


def test_methods_get_read_only_inputs_and_the_caller_keeps_its_own(case, scratch_registry):
    bayer, map_x, map_y = (a.copy() for a in case)

    def shifts(bayer, map_x, map_y, *, pattern, sigma=None):
        map_x -= 1
        return np.zeros(map_x.shape + (3,))

    _register("shifts", shifts)
    with pytest.raises(ValueError, match="read-only"):
        jdr.rectify(bayer, map_x, map_y, method="shifts")
    assert np.array_equal(map_x, case[1]) and map_x.flags.writeable  # the caller's array: unchanged, writable


def test_options_from_python_and_from_a_command_line(case):
    out = jdr.rectify(*case, method="joint", config=CONFIGS["thesis"], iterations=1)  # objects from Python
    assert out.shape == case[1].shape + (3,)
    with pytest.raises(JdrInputError, match="h_ratio must be a finite number"):
        jdr.rectify(*case, method="nlm", h_ratio="strong")
    with pytest.raises(JdrInputError, match="odd integer"):
        jdr.rectify(*case, method="nlm", template_window=6)
    with pytest.raises(JdrInputError, match="unknown config 'nope'"):
        jdr.rectify(*case, method="joint", config="nope")
    method = jdr.get_method("joint")
    with pytest.raises(JdrInputError, match="Python API only"):
        method.validate_options({"trace": 5}, command_line=True)
    with pytest.raises(JdrInputError, match="should be text"):
        method.validate_options({"backend": 3}, command_line=True)
    method.validate_options({"trace": []})  # from Python: a list to fill is the point


def test_citations_of_a_method_depend_on_its_options():
    joint = jdr.get_method("joint")
    assert "buades2005" in joint.citations({"config": "guided"})
    assert "buades2005" in joint.citations({}) and "menon2007" in joint.citations({})  # the default's pilot, data terms
    assert "buades2005" not in joint.citations({"config": "local"})
    assert "malvar2004" in joint.citations({}) and "malvar2004" not in joint.citations({"config": "thesis"})
    assert "dabov2007" in joint.citations({"guide": "bm3d"})
    with pytest.raises(ValueError, match="unknown reference"):
        register_method("uncited", description="x", cite=("nosuchpaper",))


def test_a_method_digest_covers_its_own_files_and_the_shared_code_not_the_digest_reader():
    """A row's ``code_sha256`` (jdr/methods/_code.py): the method's own files and jdr's shared ones; the reader of
    the code is not code a row runs, so an edit to it leaves every digest as it was."""
    from jdr.methods import _code

    shared = {p.relative_to(_code.ROOT).as_posix() for p in _code.shared_files()}
    assert "methods/_code.py" not in shared and {"maps.py", "cluster.py", "methods/_registry.py"} <= shared
    assert "jdr/methods/zhang2018.py" in _code.method_code("jdr.methods.zhang2018")
    assert "jdr/methods/zhang2018.py" not in _code.method_code("jdr.methods.baselines")
    before = _code.code_digest("jdr.methods.baselines")
    assert before == _code.code_digest("jdr.methods.baselines") and len(before) == 16


def test_a_method_digest_does_not_depend_on_where_the_checkout_lies(tmp_path):
    """The same files give the same ``code_sha256`` in another folder (a clone, CI, a user's machine): the bench
    harness files are named relative to the checkout, not by their absolute paths."""
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    from benchmark._specs import _defaults
    from benchmark.bench import parse_method_spec

    repo = Path(__file__).resolve().parents[3]
    ignore = shutil.ignore_patterns("__pycache__", "data", "studies")
    for name in ("jdr", "benchmark"):
        shutil.copytree(repo / name, tmp_path / name, ignore=ignore)
    script = ("import json, jdr; from benchmark._specs import _defaults; from benchmark.bench import "
              "parse_method_spec; assert jdr.__file__.startswith(%r); "
              "print(_defaults(parse_method_spec('hql'))['code_sha256'])" % str(tmp_path))
    there = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert there.returncode == 0, there.stderr[-800:]
    assert there.stdout.strip() == _defaults(parse_method_spec("hql"))["code_sha256"]
