"""Which optional extra installs a missing module, for a clear error instead of a traceback.

The extras themselves are defined once, in pyproject.toml; this reads them back from the
installed distribution's metadata (``Requires-Dist: scipy; extra == "build"``).
"""

from __future__ import annotations

import re
from importlib import metadata

#: import names that differ from their distribution's name
DISTRIBUTION_OF = {"cv2": "opencv-python-headless", "sklearn": "scikit-learn",
                   "skimage": "scikit-image", "zenoh": "eclipse-zenoh", "yaml": "pyyaml",
                   "mpl_toolkits": "matplotlib"}


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def extras_providing(module: str) -> list[str]:
    """The extras of graspdb that install the top-level ``module`` (smallest first)."""
    root = module.split(".")[0]
    dist = _norm(DISTRIBUTION_OF.get(root, root))
    try:
        requires = metadata.requires("graspdb") or []
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return []
    sizes: dict[str, int] = {}
    found = []
    for req in requires:
        m = re.match(r"\s*([A-Za-z0-9_.-]+)[^;]*;.*extra\s*==\s*['\"]([a-z]+)['\"]", req)
        if not m:
            continue
        sizes[m.group(2)] = sizes.get(m.group(2), 0) + 1
        if _norm(m.group(1)) == dist:
            found.append(m.group(2))
    return sorted(set(found) - {"test"}, key=lambda e: (sizes[e], e))


#: the extra each command needs (pyproject.toml's comments say the same)
COMMAND_EXTRA = {"build": "build", "synth": "build", "object": "build", "hand": "build",
                 "validate": "physics", "report": "report", "serve": "serve", "query": "serve",
                 "pose": "serve", "track": "track"}


def missing_module_message(command: str, exc: ModuleNotFoundError) -> str | None:
    """What to install for ``command`` when ``exc`` names a module an extra provides (the
    command's own extra when it is one of them), else None."""
    extras = extras_providing(exc.name or "")
    if not extras:
        return None
    extra = COMMAND_EXTRA.get(command) if COMMAND_EXTRA.get(command) in extras else extras[0]
    return (f"`graspdb {command}` needs {exc.name}, which this installation lacks; install "
            f"the {extra!r} extra: pip install 'graspdb[{extra}]' (or 'graspdb[all]')")
