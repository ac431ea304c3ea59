"""The build step that ships compiled kernels in the wheel (everything else is in pyproject.toml).

A non-editable build (``pip install .``, ``python -m build``) compiles every
kernel once for the x86-64-v3 CPU level into ``quatbatch/_compiled`` of the
wheel (:mod:`quatbatch._shipped`), so a fresh process on a matching machine
starts without compiling. Editable installs, machines that cannot run
x86-64-v3 code, and ``QUATBATCH_BUILD_KERNELS=0`` build the wheel without them;
such an install compiles on first use, as before.
"""

import os
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py


class BuildWithKernels(build_py):
    def run(self):
        super().run()
        if getattr(self, "editable_mode", False):
            return
        if os.environ.get("QUATBATCH_BUILD_KERNELS", "1").lower() in ("0", "false", "no", "off"):
            print("quatbatch: QUATBATCH_BUILD_KERNELS=0, no shipped kernels")
            return
        built = Path(self.build_lib).resolve()
        code = (
            "import sys, json\n"
            "from pathlib import Path\n"
            "from quatbatch import _shipped\n"
            "why = _shipped.can_build()\n"
            "if why: print('quatbatch: no shipped kernels:', why); sys.exit(0)\n"
            "tag = _shipped.build(Path(sys.argv[1]) / 'quatbatch')\n"
            "print('quatbatch: shipped kernels:', json.dumps(tag))\n"
        )
        # (pip's isolated build environment reaches its packages through PYTHONPATH: keep it)
        paths = [str(built), *filter(None, [os.environ.get("PYTHONPATH")])]
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths))
        subprocess.run([sys.executable, "-c", code, str(built)], env=env, check=True)


setup(cmdclass={"build_py": BuildWithKernels})
