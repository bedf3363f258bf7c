"""Where the SSMA repository is: built from this package's path, never the cwd."""

from __future__ import annotations

import os
import pathlib

# A file every checkout of the repository has at its root's launch/.
_MARKER = pathlib.Path("launch") / "scenario.launch"


def repo_root() -> pathlib.Path:
    """The repository root: $SSMA_ROOT (set by scripts/env.sh), else the checkout this
    package's source lives in. Raises RuntimeError when neither holds the repository."""
    env = os.environ.get("SSMA_ROOT")
    if env:
        root = pathlib.Path(env).resolve()
        if not (root / _MARKER).is_file():
            raise RuntimeError(f"SSMA_ROOT={env} is not the SSMA repository (no {_MARKER})")
        return root
    # <root>/src/ssma_eval/src/ssma_eval/paths.py; catkin's devel space runs this file
    # from the source tree, so the path holds there too.
    root = pathlib.Path(__file__).resolve().parents[4]
    if not (root / _MARKER).is_file():
        raise RuntimeError(f"cannot find the SSMA repository from {__file__}; source scripts/env.sh or set SSMA_ROOT")
    return root
