"""Start-up stays light: ``import jdr``, ``jdr --version`` and ``jdr methods`` load no heavy library.

Checked by the modules a fresh interpreter holds afterwards, not by a wall time (machines here differ 2x).
"""

import json
import subprocess
import sys

import pytest

HEAVY = ("colour", "colour_demosaicing", "matplotlib", "torch", "bpy", "dask", "distributed", "numba", "scipy",
         "pandas", "h5py", "skimage", "tqdm", "OpenEXR", "rawpy")


def _loaded_after(code: str) -> list[str]:
    probe = f"import sys, json\n{code}\nprint(json.dumps(sorted({{m.split('.')[0] for m in sys.modules}})))"
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    return [m for m in json.loads(done.stdout.strip().splitlines()[-1]) if m in HEAVY]


@pytest.mark.parametrize("code", [
    "import jdr",
    "import jdr; jdr.JdrInputError; jdr.__version__",
    "from jdr.cli import main; main(['--version'])",
    "from jdr.cli import main; main(['methods'])",
    "import jdr; jdr.methods()",
])
def test_start_up_loads_no_heavy_library(code):
    assert _loaded_after(code) == []


def test_what_is_used_still_loads_and_the_api_is_whole():
    import jdr

    assert callable(jdr.methods) and "joint" in jdr.methods() and "bilinear" in jdr.methods()
    assert jdr.rectify is jdr.methods.rectify and {"maps", "cameras", "photos"} <= set(dir(jdr))
    assert "colour_demosaicing" in _loaded_after("import jdr, numpy as np\nm = np.zeros((8, 8), np.float32)\n"
                                                 "g = np.meshgrid(np.arange(8.0), np.arange(8.0))\n"
                                                 "jdr.rectify(m, g[0].astype('f4'), g[1].astype('f4'), "
                                                 "method='menon2007')")
    with pytest.raises(AttributeError):
        jdr.no_such_thing  # noqa: B018


#: What a built-in method may still import on its first run after its ``warm_up`` (the bench times that run).
_LAZY = ("colour", "colour_demosaicing", "torch", "bm3d", "numba")


@pytest.mark.parametrize("name", ["bilinear", "hql", "menon2007", "nlm", "nlm_bayer", "bm3d", "ffdnet",
                                  "demosaicnet", "ffdnet_demosaicnet", "joint", "pnp"])
def test_a_warmed_method_imports_nothing_heavy_when_it_first_runs(name):
    import jdr

    method = jdr.get_method(name) if name in jdr.methods() else None
    if method is None or method.unavailable:
        pytest.skip(f"{name} is not available here")
    code = ("import jdr, numpy as np\n"
            f"jdr.get_method({name!r}).warm()\n"
            "before = {m.split('.')[0] for m in sys.modules}\n"
            "g = np.meshgrid(np.arange(32.0), np.arange(32.0))\n"
            "m = (0.5 + 0.2 * np.sin(g[0] / 3)).astype('f4')\n"
            f"jdr.rectify(m, (g[0] * 0.9 + 1).astype('f4'), (g[1] * 0.9 + 1).astype('f4'), method={name!r}, "
            "sigma=5.0)\n"
            "print(json.dumps(sorted({m.split('.')[0] for m in sys.modules} - before)))")
    done = subprocess.run([sys.executable, "-c", "import sys, json\n" + code], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    new = json.loads(done.stdout.strip().splitlines()[-1])
    assert not [m for m in new if m in _LAZY], f"{name}'s first run imported {new}: its warm_up misses them"
