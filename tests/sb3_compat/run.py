"""
Stable-Baselines3's own DQN tests, run with BDQN and with SU in DQN's place.

The tests come from the source distribution of the installed SB3 version (PyPI's sdist holds ``tests/``), fetched
once with ``pip download`` into a cache folder. Every test module of it that mentions ``DQN`` is run, once per
algorithm, through ``sb3_compat_plugin`` (next to this file), which substitutes the algorithm, keeps the tests that
exercise it and marks the listed expected failures. The tests that assert wall-clock speeds run after the others, one
at a time. Exit status 0 when every kept test passes or fails as listed.

Usage::

    python tests/sb3_compat/run.py                    # both algorithms
    python tests/sb3_compat/run.py --algos su -- -k save_load   # extra arguments go to pytest
"""

import argparse
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import pytest
import stable_baselines3

PLUGIN_DIR = Path(__file__).resolve().parent


def default_cache() -> Path:
    return Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "sb3-bdqn-compat"


def fetch_sb3_tests(cache: Path, version: str) -> Path:
    """
    The root of SB3's ``tests/`` and ``pyproject.toml`` (its pytest settings) for ``version``, downloaded if needed.

    Only these two are extracted: with SB3's package sources beside the tests, ``import stable_baselines3`` could
    pick them up instead of the installed package.

    :param cache: Folder holding one subfolder per version
    :param version: SB3 version
    :return: The folder holding ``tests/`` and ``pyproject.toml``
    """
    root = cache / f"stable-baselines3-{version}"
    if (root / "tests").is_dir() and (root / "pyproject.toml").is_file():
        return root
    with tempfile.TemporaryDirectory() as download:
        subprocess.run(
            [
                sys.executable,
                "-m",
                "pip",
                "download",
                "--quiet",
                "--no-deps",
                "--no-binary",
                ":all:",
                f"stable-baselines3=={version}",
                "--dest",
                download,
            ],
            check=True,
        )
        (archive,) = Path(download).glob("*.tar.gz")
        cache.mkdir(parents=True, exist_ok=True)
        # extracted beside the destination, then moved there in one step: an interrupted run leaves no partial copy
        staging = Path(tempfile.mkdtemp(dir=cache))
        with tarfile.open(archive) as tar:
            members = [
                m
                for m in tar.getmembers()
                if m.isfile() and len(Path(m.name).parts) >= 2 and Path(m.name).parts[1] in {"tests", "pyproject.toml"}
            ]
            tar.extractall(staging, members=members, filter="data")
        (top,) = staging.iterdir()
        if root.exists():
            shutil.rmtree(root)
        top.rename(root)
        staging.rmdir()
    return root


def dqn_test_files(root: Path) -> list[str]:
    """The test modules that mention DQN (the plugin then keeps the tests that exercise it)."""
    return sorted(str(p.relative_to(root)) for p in (root / "tests").glob("test_*.py") if "DQN" in p.read_text())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", choices=["bdqn", "su"], default=["bdqn", "su"])
    parser.add_argument("--cache", type=Path, default=default_cache(), help="download folder (default: %(default)s)")
    parser.add_argument("-n", "--workers", default="2", help="pytest-xdist workers (default: %(default)s)")
    parser.add_argument("pytest_args", nargs="*", help="extra pytest arguments (after --)")
    args = parser.parse_args()

    root = fetch_sb3_tests(args.cache, stable_baselines3.__version__)
    files = dqn_test_files(root)
    env = dict(
        os.environ, OMP_NUM_THREADS="1", PYTHONPATH=os.pathsep.join([str(PLUGIN_DIR), os.environ.get("PYTHONPATH", "")])
    )
    status = 0
    for algo in args.algos:
        command = [
            sys.executable,
            "-m",
            "pytest",
            *files,
            "-p",
            "sb3_compat_plugin",
            f"--sb3-compat-algo={algo}",
            "-c",
            "pyproject.toml",
            "--rootdir",
            ".",
            "-q",
            "-rfEX",
            "--durations=5",
        ]
        workers = ["-n", args.workers] if args.workers != "0" else []
        if args.pytest_args:
            runs = [([*command, *workers, *args.pytest_args], False)]
        else:
            # the whole selection, in parallel, except the tests that time themselves: those after it, one at a time
            runs = [
                ([*command, *workers, "-m", "not sb3_compat_timing", "--sb3-compat-check-list"], False),
                ([*command, "-m", "sb3_compat_timing"], True),
            ]
        for run, may_be_empty in runs:
            print(f"SB3 {stable_baselines3.__version__} DQN tests with {algo}: {' '.join(run[3:])}", flush=True)
            start = time.perf_counter()
            returncode = subprocess.run(run, cwd=root, env=env, check=False).returncode
            print(f"{algo}: exit status {returncode} in {time.perf_counter() - start:.0f} s", flush=True)
            if not (may_be_empty and returncode == pytest.ExitCode.NO_TESTS_COLLECTED):
                status = status or returncode
    return status


if __name__ == "__main__":
    sys.exit(main())
