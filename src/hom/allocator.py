"""The memory allocator a simulation runs with: mimalloc (the default) or the C library's.

A hydroelastic plant step allocates and frees thousands of small blocks (contact polygons,
SAP constraints and their Jacobians): with glibc's allocator, ``malloc``/``free`` are about a
fifth of a screwdriver step's CPU time (``perf`` on a frozen state). mimalloc (the
``cmeel-mimalloc`` wheel, a dependency) does the same work in less time and gives the same
numbers to the bit. The ``hom`` command (and each benchmark) starts again at once with
mimalloc in ``LD_PRELOAD``; ``HOM_ALLOCATOR=system`` keeps the C library's. Linux only:
elsewhere, or without the wheel, the system allocator.

It was opt-in for one session: processes running several simulations one after another
crashed with it about once in ten runs. The cause was ours, not mimalloc's: a Python wrapper
of a context Drake passed to the controller outlived the simulator owning the context, and
pybind11 handed that stale wrapper out for the next context made at the same address, freeing
the new context at once (with glibc too, when one is kept on purpose: nineteenth session).
mimalloc reuses a freed block of the same size sooner, so it met the stale address more often.
hom no longer leaves such wrappers behind, and checks each context it makes
(:mod:`hom.sim.lifetime`).

A process started with the preload drops it from its own environment again (:func:`forget`):
other programs it starts (a browser, a compiler) get the environment they would have had
(Chromium does not start with mimalloc preloaded), and a ``hom`` among them preloads mimalloc
again by itself.

    python -m hom.allocator COMMAND [ARGS...]
        run COMMAND with mimalloc preloaded (unless HOM_ALLOCATOR=system)
"""

from __future__ import annotations

import os
import re
import sys
from collections.abc import Mapping, MutableMapping, Sequence
from pathlib import Path

from hom.errors import HomError

CHOICE_ENV = "HOM_ALLOCATOR"
CHOICES = ("mimalloc", "system")
# In the environment of a process started with the preload: it does not start again, and it
# removes both this and the preload (forget) for the programs it starts.
MARK_ENV = "HOM_ALLOCATOR_PRELOADED"
_DISTRIBUTION = "cmeel-mimalloc"
_LIBRARY = re.compile(r"libmimalloc\.so(\.\d+)*$")


def choice(env: Mapping[str, str] = os.environ) -> str:
    """The allocator asked for: ``HOM_ALLOCATOR``, ``mimalloc`` when unset."""
    value = env.get(CHOICE_ENV, "").strip().lower() or "mimalloc"
    if value not in CHOICES:
        raise HomError(f"{CHOICE_ENV}={env.get(CHOICE_ENV)!r} is not an allocator; set it to "
                       f"{' or '.join(CHOICES)} (or unset it for mimalloc)")
    return value


def effective(env: Mapping[str, str] = os.environ) -> str:
    """The allocator a ``hom`` started with ``env`` runs with: the choice, if it can be had
    here (mimalloc needs Linux and the wheel's library)."""
    return "mimalloc" if choice(env) == "mimalloc" and library() is not None else "system"


def library() -> Path | None:
    """mimalloc's shared library from the installed wheel, or None (not installed, not Linux)."""
    if not sys.platform.startswith("linux"):
        return None
    from importlib import metadata

    try:
        files = metadata.distribution(_DISTRIBUTION).files or []
    except metadata.PackageNotFoundError:
        return None
    found = [f for f in files if _LIBRARY.match(Path(str(f)).name)]
    # The shortest name is the unversioned or the soname copy; any of them is the library.
    for f in sorted(found, key=lambda f: len(str(f))):
        path = Path(str(f.locate())).resolve()
        if path.is_file():
            return path
    return None


def loaded() -> str:
    """Which allocator this process runs with: ``mimalloc`` if its library is mapped."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return "system"
    return "mimalloc" if "libmimalloc" in maps else "system"


def _entries(value: str) -> list[str]:
    return [p for p in re.split(r"[:\s]+", value) if p]


def preload_env(env: Mapping[str, str] = os.environ) -> dict[str, str] | None:
    """``env`` with mimalloc first in ``LD_PRELOAD``, or None when there is nothing to do.

    Nothing to do: ``HOM_ALLOCATOR=system``, no library here, or a process of ours already
    started with it (``HOM_ALLOCATOR_PRELOADED`` set, whether or not the loader took it).
    """
    if choice(env) == "system" or env.get(MARK_ENV):
        return None
    lib = library()
    if lib is None:
        return None
    out = dict(env)
    rest = [p for p in _entries(env.get("LD_PRELOAD", "")) if p != str(lib)]
    out["LD_PRELOAD"] = ":".join([str(lib), *rest])
    out[MARK_ENV] = str(lib)
    return out


def forget(env: MutableMapping[str, str] = os.environ) -> None:
    """Drop the preload :func:`preload_env` added from ``env`` (this process keeps mimalloc:
    it is loaded), so that the programs this process starts do not inherit it."""
    lib = env.pop(MARK_ENV, None)
    if not lib:
        return
    rest = [p for p in _entries(env.get("LD_PRELOAD", "")) if p != lib]
    if rest:
        env["LD_PRELOAD"] = ":".join(rest)
    else:
        env.pop("LD_PRELOAD", None)


def reexec(argv: Sequence[str]) -> None:
    """Replace this process by ``argv`` with mimalloc preloaded; return if nothing to do.

    Call it first thing, before a simulation is built: the process starts again from scratch.
    In the process so started it returns at once, after :func:`forget`.
    """
    if os.environ.get(MARK_ENV):
        forget()
        return
    env = preload_env()
    if env is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os.execve(argv[0], list(argv), env)


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    if not args:
        print("usage: python -m hom.allocator COMMAND [ARGS...]",
              file=sys.stderr)
        return 2
    try:
        env = preload_env() or dict(os.environ)
    except HomError as e:
        print(f"hom.allocator: error: {e}", file=sys.stderr)
        return 2
    import shutil

    exe = shutil.which(args[0]) or args[0]
    try:
        os.execve(exe, [exe, *args[1:]], env)
    except OSError as e:
        print(f"hom.allocator: error: cannot run {args[0]!r}: {e.strerror}", file=sys.stderr)
        return 2
    return 0  # not reached


if __name__ == "__main__":
    sys.exit(main())
