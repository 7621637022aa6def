"""The allocator a run uses (``hom.allocator``): mimalloc preloaded by the ``hom`` command by
default, the C library's with ``HOM_ALLOCATOR=system``, and the same physics to the bit."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_cli import assert_clean_error, run_cli

from hom import allocator
from hom.errors import HomError

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="LD_PRELOAD is Linux's")


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items()
           if k not in ("LD_PRELOAD", allocator.MARK_ENV, allocator.CHOICE_ENV)}
    env.update(extra)
    return env


def test_choice_defaults_to_mimalloc_and_rejects_unknown_names():
    assert allocator.choice({}) == "mimalloc"
    assert allocator.choice({"HOM_ALLOCATOR": " MiMalloc "}) == "mimalloc"
    assert allocator.choice({"HOM_ALLOCATOR": "System"}) == "system"
    assert allocator.effective({"HOM_ALLOCATOR": "system"}) == "system"
    assert allocator.effective({}) == ("mimalloc" if allocator.library() else "system")
    with pytest.raises(HomError, match="HOM_ALLOCATOR='tcmalloc' is not an allocator"):
        allocator.choice({"HOM_ALLOCATOR": "tcmalloc"})


@linux
def test_the_wheel_ships_the_library():
    lib = allocator.library()
    assert lib is not None and lib.is_file() and lib.name.startswith("libmimalloc.so")


@linux
def test_preload_env_puts_mimalloc_first_once():
    lib = str(allocator.library())
    env = allocator.preload_env({"LD_PRELOAD": f"/x/libfoo.so {lib}", "PATH": "/bin",
                                 "HOM_ALLOCATOR": "mimalloc"})
    assert env["LD_PRELOAD"] == f"{lib}:/x/libfoo.so"
    assert env[allocator.MARK_ENV] == lib and env["PATH"] == "/bin"
    assert allocator.preload_env({})["LD_PRELOAD"] == lib  # mimalloc by default
    # Nothing to do: the system allocator asked for, or already started once.
    assert allocator.preload_env({"HOM_ALLOCATOR": "system"}) is None
    assert allocator.preload_env(env) is None


@linux
def test_forget_gives_back_the_environment_before_the_preload():
    before = {"LD_PRELOAD": "/x/libfoo.so", "PATH": "/bin", "HOM_ALLOCATOR": "mimalloc"}
    env = allocator.preload_env(before)
    allocator.forget(env)
    assert env == before
    env = allocator.preload_env({"HOM_ALLOCATOR": "mimalloc"})
    allocator.forget(env)
    assert env == {"HOM_ALLOCATOR": "mimalloc"}
    allocator.forget(env)  # nothing of ours: nothing to do
    assert env == {"HOM_ALLOCATOR": "mimalloc"}


@linux
def test_programs_started_by_hom_do_not_inherit_the_preload():
    """A hom process keeps mimalloc; a program it starts does not get it (Chromium fails
    with mimalloc preloaded), and a hom it starts preloads it by itself."""
    script = ("import os, subprocess, sys; from hom import allocator; "
              "allocator.reexec([sys.executable, '-c', sys.argv[1], sys.argv[1]]); "
              "child = subprocess.run(['cat', '/proc/self/maps'], capture_output=True, "
              "text=True).stdout; "
              "print(allocator.loaded(), 'libmimalloc' in child, "
              "os.environ.get('LD_PRELOAD', '-'), allocator.MARK_ENV in os.environ)")
    out = subprocess.run([sys.executable, "-c", script, script], capture_output=True,
                         text=True, env=_clean_env(HOM_ALLOCATOR="mimalloc"), check=True)
    assert out.stdout.split() == ["mimalloc", "False", "-", "False"], out.stderr


@linux
def test_module_runs_a_command_with_mimalloc_or_without():
    probe = [sys.executable, "-m", "hom.allocator", sys.executable, "-c",
             "from hom.allocator import loaded; print(loaded())"]
    for env in (_clean_env(HOM_ALLOCATOR="mimalloc"), _clean_env()):
        out = subprocess.run(probe, capture_output=True, text=True, env=env, check=True)
        assert out.stdout.strip() == "mimalloc", out.stderr
    out = subprocess.run(probe, capture_output=True, text=True,
                         env=_clean_env(HOM_ALLOCATOR="system"), check=True)
    assert out.stdout.strip() == "system", out.stderr
    bad = subprocess.run([sys.executable, "-m", "hom.allocator", "/no/such/program"],
                         capture_output=True, text=True, env=_clean_env())
    assert bad.returncode == 2 and "cannot run '/no/such/program'" in bad.stderr


def test_a_bad_choice_is_one_clean_error():
    assert_clean_error(run_cli("hands", env={"HOM_ALLOCATOR": "nope"}),
                       "HOM_ALLOCATOR='nope'", "mimalloc or system")


@linux
def test_the_hom_command_preloads_mimalloc_unless_told_not_to(tmp_path: Path):
    """``hom run ...``: the run's result says mimalloc; with ``HOM_ALLOCATOR=system``, the
    system's (``test_sweep``'s command-line runs: the default)."""
    import json

    p = subprocess.run([sys.executable, "-m", "hom.cli", "run", "free-motion", "--hand",
                        "custom_a", "--out", str(tmp_path)], capture_output=True, text=True,
                       env=_clean_env(HOM_ALLOCATOR="system"), timeout=600)
    assert p.returncode == 0, p.stderr
    assert json.loads((tmp_path / "result.json").read_text())["allocator"] == "system"


_PICK = """
import sys, numpy as np
from hom.allocator import loaded
from hom.experiments import pinch_twist
from hom.hands.search import load_hand
log = pinch_twist.pick_up(load_hand("custom_a"))[0].controller.log
np.savez(sys.argv[1], q=np.array([x.q for x in log]), v=np.array([x.v for x in log]),
         force=np.array([[x.force.get(k, np.nan) for k in (1, 2)] for x in log]),
         pose=np.array([x.object_pose for x in log]), allocator=loaded())
"""


@linux
def test_the_same_pinch_to_the_bit_with_either_allocator(tmp_path: Path):
    """The pinch pick-up (hydroelastic contact, the controller in the loop), run by two
    processes at once: mimalloc and the C library's allocator give the same trajectory."""
    procs = {}
    for name in allocator.CHOICES:
        cmd = [sys.executable, "-m", "hom.allocator", sys.executable, "-c", _PICK,
               str(tmp_path / f"{name}.npz")]
        procs[name] = subprocess.Popen(cmd, env=_clean_env(HOM_ALLOCATOR=name),
                                       stderr=subprocess.PIPE, text=True)
    for p in procs.values():
        _, err = p.communicate(timeout=600)
        assert p.returncode == 0, err
    a, b = (np.load(tmp_path / f"{n}.npz") for n in ("system", "mimalloc"))
    assert (str(a["allocator"]), str(b["allocator"])) == ("system", "mimalloc")
    assert a["q"].shape[0] > 100 and np.nanmax(a["force"]) > 0.5  # it pinched
    for k in ("q", "v", "force", "pose"):
        assert np.array_equal(a[k], b[k], equal_nan=True), k
