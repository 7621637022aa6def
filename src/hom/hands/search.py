"""Finding hands: the project's own configs and the hand search path.

Vendor hand files are never copied into the repository. A config names its description
relative to an entry of the *hand search path*: ``--hand-path`` on the command line, then
the ``HOM_HAND_PATH`` environment variable (``os.pathsep``-separated folders).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from hom.errors import HomError
from hom.hands.config import HandConfig, load_hand_config

CONFIG_DIR = Path(__file__).parent / "configs"
GENERATED_PREFIX = "generated:"


def hand_search_path(extra: list[str] | None = None) -> list[Path]:
    """The folders searched for hand descriptions, in order."""
    entries: list[str] = list(extra or [])
    entries += [e for e in os.environ.get("HOM_HAND_PATH", "").split(os.pathsep) if e]
    return [Path(e).expanduser() for e in entries]


def builtin_hand_names() -> list[str]:
    """Names of the hands the project ships configs for."""
    return sorted(p.stem for p in CONFIG_DIR.glob("*.yaml"))


def load_hand(name_or_path: str) -> HandConfig:
    """A project hand by name, or any hand config by path (``--hand path/to/hand.yaml``)."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or os.sep in name_or_path:
        return load_hand_config(p)
    cfg = CONFIG_DIR / f"{name_or_path}.yaml"
    if not cfg.is_file():
        known = ", ".join(builtin_hand_names())
        raise HomError(f"unknown hand {name_or_path!r}; known hands: {known} "
                       "(or pass a config file: --hand path/to/hand.yaml)")
    return load_hand_config(cfg)


@dataclass(frozen=True)
class Located:
    """Where a hand's description was found (``path`` None when it was not)."""

    config: HandConfig
    path: Path | None
    generated: bool


def locate_description(config: HandConfig, extra: list[str] | None = None) -> Located:
    """Find the description file a config names; generated hands need no file."""
    desc = config.description
    if desc.startswith(GENERATED_PREFIX):
        return Located(config, None, True)
    p = Path(desc).expanduser()
    candidates = [p] if p.is_absolute() else [config.path.parent / p]
    candidates += [root / p for root in hand_search_path(extra)] if not p.is_absolute() else []
    for c in candidates:
        if c.is_file():
            return Located(config, c.resolve(), False)
    return Located(config, None, False)


def require_description(config: HandConfig, extra: list[str] | None = None) -> Located:
    """Like :func:`locate_description`, but a missing file is a clear error."""
    loc = locate_description(config, extra)
    if loc.path is None and not loc.generated:
        searched = [str(config.path.parent)] + [str(s) for s in hand_search_path(extra)]
        raise HomError(
            f"{config.path}: description {config.description!r} of hand {config.name!r} not found "
            f"in {searched or ['(empty search path)']}; set HOM_HAND_PATH or pass --hand-path DIR"
        )
    return loc
