"""pip install --no-build-isolation .: the posa Python package.

The _posa extension is built by posa's CMake build (target _posa) with
this interpreter; the models and the posa executable go inside the
package. POSA_BUILD_DIR
reuses an existing build directory; POSA_NATIVE=ON optimises for this
machine's CPU (the default builds portable code).
"""

import os
import re
import shutil
import subprocess
import sys

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ROOT = os.path.dirname(os.path.abspath(__file__))


def version():
    with open(os.path.join(ROOT, "CMakeLists.txt")) as f:
        return re.search(r"project\(posa VERSION ([0-9.]+)", f.read()).group(1)


class CMakeExtension(Extension):
    def __init__(self, name):
        super().__init__(name, sources=[])


class CMakeBuild(build_ext):
    def build_extension(self, ext):
        build_dir = os.environ.get("POSA_BUILD_DIR") or os.path.join(os.path.abspath(self.build_temp), "cmake")
        if not os.environ.get("POSA_BUILD_DIR"):
            subprocess.check_call([
                "cmake", "-S", ROOT, "-B", build_dir, "-DCMAKE_BUILD_TYPE=Release",
                f"-DPython3_EXECUTABLE={sys.executable}", "-DPOSA_BUILD_TESTS=OFF",
                "-DPOSA_BUILD_BENCH=OFF", "-DPOSA_WITH_MPI=OFF",
                f"-DPOSA_NATIVE={os.environ.get('POSA_NATIVE', 'OFF')}"])
        subprocess.check_call(["cmake", "--build", build_dir, "--target", "_posa", "posa_cli",
                               "-j", str(os.cpu_count() or 2)])
        package = os.path.join(build_dir, "python", "posa")
        target = self.get_ext_fullpath(ext.name)
        os.makedirs(os.path.dirname(target), exist_ok=True)
        built = [f for f in os.listdir(package) if f.startswith("_posa.") and f.endswith(".so")]
        if len(built) != 1:
            raise RuntimeError(f"expected one _posa module in {package}, found {built}")
        shutil.copy(os.path.join(package, built[0]), target)
        # The models, and the posa executable (posa.variance, posa.compare)
        # placed so that it finds them: bin/ and share/posa/models.
        here = os.path.dirname(target)
        models = os.path.join(here, "share", "posa", "models")
        shutil.rmtree(models, ignore_errors=True)
        shutil.copytree(os.path.join(ROOT, "models"), models)
        os.makedirs(os.path.join(here, "bin"), exist_ok=True)
        shutil.copy(os.path.join(build_dir, "bin", "posa"), os.path.join(here, "bin", "posa"))


setup(
    name="posa",
    version=version(),
    description="Reinforcement learning in high-dimensional continuous action spaces (ASDG on PPO)",
    packages=["posa"],
    package_dir={"": "python"},
    ext_modules=[CMakeExtension("posa._posa")],
    cmdclass={"build_ext": CMakeBuild},
    python_requires=">=3.9",
    install_requires=["numpy"],
    zip_safe=False,
)
