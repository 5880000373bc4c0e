"""Where the Hydra configs live: the repository's top-level `conf/`, or its copy in a wheel.

The configs are kept in `conf/` at the top of the repository (one group per pipeline stage).
A wheel carries a copy at `navfusion/conf` (pyproject maps `conf` there), so the installed
commands find their configs without a checkout. `NAVFUSION_CONF_DIR` overrides both.
"""
from __future__ import annotations

import os
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def conf_dir(required: str = "eval.yaml") -> Path:
    """The config directory holding `required`: $NAVFUSION_CONF_DIR, else the copy inside the
    installed package, else the checkout's `conf/`. Raises FileNotFoundError naming the
    places looked at when none holds it."""
    candidates = []
    env = os.environ.get("NAVFUSION_CONF_DIR")
    if env:
        candidates.append(Path(env).expanduser().resolve())
    candidates += [_PACKAGE / "conf", _PACKAGE.parent / "conf"]
    for c in candidates:
        if (c / required).is_file():
            return c
    raise FileNotFoundError(f"no navfusion config directory with {required!r}; looked in "
                            f"{[str(c) for c in candidates]} (set NAVFUSION_CONF_DIR to the repository's conf/)")


def run_hydra(task, config_name: str, argv: list[str] | None, prog: str) -> int:
    """Run `task(cfg)` as a Hydra app on `conf/<config_name>.yaml` (the shared `main` of the
    navfusion commands). argv: Hydra overrides and flags such as -m; None reads sys.argv."""
    import sys

    import hydra

    entry = hydra.main(config_path=str(conf_dir(f"{config_name}.yaml")), config_name=config_name,
                       version_base=None)(task)
    if argv is None:
        entry()
        return 0
    saved = sys.argv
    sys.argv = [saved[0] if saved else prog, *argv]
    try:
        entry()
    finally:
        sys.argv = saved
    return 0
