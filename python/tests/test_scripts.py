"""The analysis scripts of scripts/ that RESULTS' figures come from."""
import importlib.util
import itertools
import pathlib
import random
import subprocess
import sys

import pytest

SCRIPTS = pathlib.Path(__file__).resolve().parents[2] / "scripts"


def load(name):
    spec = importlib.util.spec_from_file_location(name, SCRIPTS / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def ari_by_pairs(x, y):
    """The adjusted Rand index from the four pair counts (together in both,
    in x only, in y only, apart in both), the form of Steinley (2004): an
    independent route to partition_ari.py's contingency-table formula."""
    a = b = c = d = 0
    for i, j in itertools.combinations(range(len(x)), 2):
        sx, sy = x[i] == x[j], y[i] == y[j]
        a += sx and sy
        b += sx and not sy
        c += sy and not sx
        d += not sx and not sy
    den = (a + b) * (b + d) + (a + c) * (c + d)
    return 1.0 if den == 0 else 2.0 * (a * d - b * c) / den


def test_ari_matches_the_pair_counts():
    ari = load("partition_ari").ari
    rng = random.Random(3)
    for _ in range(200):
        n = rng.randint(2, 30)
        x = [rng.randrange(rng.randint(1, n)) for _ in range(n)]
        y = [rng.randrange(rng.randint(1, n)) for _ in range(n)]
        assert ari(x, y) == pytest.approx(ari_by_pairs(x, y), abs=1e-12)
    assert ari([0, 0, 1, 1], [5, 5, 7, 7]) == 1.0  # the same partition, relabelled


def test_partition_ari_knows_any_member_of_a_family(posa_cli, tmp_path):
    # PointMass-n3 is not among the listed tasks; its true blocks are {0,1}, {2,3}, {4,5}.
    run = tmp_path / "pm3"
    trained = posa_cli("train", "--env", "PointMass-n3", "--estimator", "asdg", "--subspaces",
                       "true", "--steps", "2048", "--out", str(run))
    assert trained.returncode == 0, trained.stderr
    from posa.cli import cli_path
    out = subprocess.run([sys.executable, str(SCRIPTS / "partition_ari.py"), str(run),
                          "--posa", str(cli_path())], check=True, capture_output=True,
                         text=True).stdout.split("\n")
    assert out[0] == "iteration total_steps K ARI"
    assert out[1] == "1 2048 3 1.000"  # the true partition, given


def test_the_ceiling_table_and_figure_read_a_decomposition(tmp_path, posa_cli):
    out = posa_cli("variance", "--decompose", "--env", "Quadratic-m6-k2", "--estimators",
                   "ppo,adfb", "--states", 40, "--actions", 4, "--threads", 1, "--bootstrap", 50,
                   "--fit-samples", 1024, "--json")
    assert out.returncode == 0, out.stderr
    report = tmp_path / "q.json"
    report.write_text(out.stdout)
    table = subprocess.run([sys.executable, SCRIPTS / "variance_table.py", "--ceiling", report],
                           capture_output=True, text=True, check=True).stdout.splitlines()
    assert table[0].startswith("| task | steps | ppo total | exact V removes % |")
    assert "oracle K=m removes beyond V %" in table[0] and "adfb: % of its ceiling" in table[0]
    row = table[2].split(" | ")
    assert row[0] == "| Quadratic-m6-k2" and len(row) == len(table[0].split(" | "))
    # The full table gains the same columns, and reads a report without them.
    full = subprocess.run([sys.executable, SCRIPTS / "variance_table.py", report],
                          capture_output=True, text=True, check=True).stdout
    assert "exact V removes %" in full
    import json
    old = json.loads(out.stdout)
    for e in old["estimators"]:
        e.pop("oracle_v"), e.pop("oracle_blocks", None), e.pop("ceiling_reached", None)
    old.pop("oracle_blocks")
    (tmp_path / "old.json").write_text(json.dumps(old))
    subprocess.run([sys.executable, SCRIPTS / "variance_table.py", tmp_path / "old.json"],
                   check=True, capture_output=True)
    figure = subprocess.run([sys.executable, SCRIPTS / "ceiling_figure.py", tmp_path / "c",
                             report], capture_output=True, text=True)
    assert figure.returncode == 0, figure.stderr
    assert (tmp_path / "c.png").stat().st_size > 1000
    assert "<svg" in (tmp_path / "c.svg").read_text()
