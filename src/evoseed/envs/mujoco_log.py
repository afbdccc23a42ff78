"""MuJoCo's log file, turned off: by default MuJoCo appends every warning and error to
``MUJOCO_LOG.TXT`` in the current folder (Gymnasium's HalfCheetah model alone gives a deprecation
warning each time it is compiled), wherever evoseed happens to be run from. The messages still
go to the console, as MuJoCo prints them.
"""

from __future__ import annotations

import sys


def no_log_file() -> None:
    """Keep MuJoCo from writing ``MUJOCO_LOG.TXT``: its log config (MuJoCo >= 3.4: ``MjLogConfig``),
    else a warning handler of our own in place of the default one (which writes the file)."""
    import mujoco

    if hasattr(mujoco, "MjLogConfig"):
        config = mujoco.MjLogConfig.get()
        if config.logto_file:
            config.logto_file = False
            config.set()
    else:
        mujoco.set_mju_user_warning(_print_warning)


def _print_warning(message: str) -> None:
    print(f"WARNING: {message}", file=sys.stderr, flush=True)
