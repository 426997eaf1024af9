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
