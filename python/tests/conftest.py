import subprocess

import pytest


@pytest.fixture(scope="session")
def posa_cli():
    """The posa executable beside the package (a link to the build's)."""
    from posa.cli import cli_path

    path = cli_path()

    def run(*args):
        return subprocess.run([path, *map(str, args)], capture_output=True, text=True)

    return run
