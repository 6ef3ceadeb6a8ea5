import os
import subprocess

import pytest


@pytest.fixture(scope="session")
def posa_cli():
    """The posa executable of this build (ctest sets POSA_CLI)."""
    path = os.environ.get("POSA_CLI", "posa")

    def run(*args):
        return subprocess.run([path, *map(str, args)], capture_output=True, text=True)

    return run
