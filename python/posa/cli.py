"""The posa command line from Python: posa.variance and posa.compare run
the `posa` executable shipped with the package and return its JSON as
dicts (the same keys as `posa variance --json` and `summary.json`)."""

import json
import os
import shutil
import subprocess

from . import _posa

_REPEATED = {"env_arg", "env_plugin"}


def cli_path():
    """The posa executable: the package's own, else $POSA_CLI, else PATH's."""
    own = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bin", "posa")
    for candidate in (own, os.environ.get("POSA_CLI"), shutil.which("posa")):
        if candidate and os.access(candidate, os.X_OK):
            return candidate
    raise RuntimeError("the posa executable was not found (not in the package, $POSA_CLI or PATH)")


def _flags(options):
    args = []
    for key, value in options.items():
        if value is None or value is False:
            continue
        flag = "--" + key.replace("_", "-")
        if value is True:
            args.append(flag)
        elif key in _REPEATED:
            for item in [value] if isinstance(value, str) else value:
                args += [flag, os.fspath(item) if key == "env_plugin" else str(item)]
        elif isinstance(value, (list, tuple)):
            args += [flag, ",".join(str(v) for v in value)]
        else:
            args += [flag, os.fspath(value) if isinstance(value, os.PathLike) else str(value)]
    return args


def run(subcommand, **options):
    """Runs `posa SUBCOMMAND --key value ...`; its stdout. An argument the
    command line refuses (its parser's exit codes, 100 and above) raises
    ValueError, any other failure RuntimeError, with posa's message."""
    done = subprocess.run([cli_path(), subcommand, *_flags(options)], capture_output=True, text=True)
    if done.returncode != 0:
        lines = [line for line in done.stderr.splitlines()
                 if line.strip() and not line.startswith("Run with --help")]
        message = (lines or [done.stdout.strip()])[-1].removeprefix("posa: error: ")
        raise (ValueError if done.returncode >= 100 else RuntimeError)(message)
    return done.stdout


def _check_env(env, options):
    for plugin in options.get("env_plugin") or []:
        _posa.load_env_plugin(os.fspath(plugin))
    args = {}
    for item in options.get("env_arg") or []:
        key, _, value = str(item).partition("=")
        args[key] = value
    _posa.Env(env, args).close()  # a ValueError naming a bad id or option


def variance(env="Quadratic-m20-k4", estimators=("ppo", "gadb", "adfb", "asdg"), **options):
    """Bias and variance of the estimators against the closed-form gradient
    of a quadratic task: the dict of `posa variance --json`. Options as its
    flags: critic, repeats, batch, subspaces, run, seed, env_arg, ..."""
    _check_env(env, options)
    return json.loads(run("variance", env=env, estimators=list(estimators), json=True, **options))


def compare(env, steps, out, estimators=("ppo", "gadb", "adfb", "asdg"), seeds=(1, 2, 3), **options):
    """Trains every (estimator, seed) pair into `out` as `posa compare` does
    (finished runs kept, interrupted ones resumed) and returns its
    summary.json. Options as its flags: jobs, threads, env_arg, env_plugin,
    train_config."""
    _check_env(env, options)
    run("compare", env=env, steps=steps, out=out, estimators=list(estimators), seeds=list(seeds),
        **options)
    with open(os.path.join(os.fspath(out), "summary.json")) as f:
        return json.load(f)
