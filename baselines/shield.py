"""``python -m baselines.shield SRC DST``: a copy of a model flown behind a barrier shield (its
``config.json`` ``"flight"``). The shield itself, and the one reader of ``"flight"``, are
``ewf_env.core.shield`` (``BarrierShield``, ``flight_options``), re-exported here.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

from ewf_env.core.shield import FLIGHT_KEY, FLIGHT_OPTIONS, BarrierShield, flight_options
from ewf_env.guidance.barrier import BARRIERS

__all__ = ["FLIGHT_KEY", "FLIGHT_OPTIONS", "BarrierShield", "flight_options", "write_shielded", "main"]


def write_shielded(
    src: str | Path, dst: str | Path, shield: str | None = "cbf_gate", action_repeat: int | None = 1
) -> Path:
    """Copy the model folder of ``src`` (a ``residual:`` path) to ``dst`` with its ``config.json``
    flown with ``shield`` and ``action_repeat`` (None leaves either as trained); returns ``dst``."""
    from .learned import CONFIG_FILE, _model_file, _train_config

    folder = _model_file(Path(src)).parent
    cfg = _train_config(folder)
    if cfg.get("base") is not None:
        raise ValueError(f"{folder}: a model trained on a --base needs its run's base/; copy the run instead")
    dst = Path(dst)
    if dst.exists():
        raise FileExistsError(f"{dst} exists: choose a new folder for the shielded model")
    flight = {k: v for k, v in (("shield", shield), ("action_repeat", action_repeat)) if v is not None}
    flight_options({FLIGHT_KEY: flight}, "the shield's options")
    shutil.copytree(folder, dst)
    (dst / CONFIG_FILE).write_text(json.dumps({**cfg, FLIGHT_KEY: flight}, indent=2) + "\n", encoding="utf-8")
    return dst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.shield", description=write_shielded.__doc__)
    ap.add_argument("src", help="a model (X.json + X.safetensors, its folder, or a shipped model's name)")
    ap.add_argument("dst", help="the new model folder")
    ap.add_argument("--shield", default="cbf_gate", choices=list(BARRIERS), help="the barriers (default cbf_gate)")
    ap.add_argument("--action-repeat", type=int, default=1, help="decide every k-th step (default 1: every step)")
    args = ap.parse_args(argv)
    if args.action_repeat < 1:
        ap.error(f"--action-repeat must be >= 1, got {args.action_repeat}")
    try:
        print(write_shielded(args.src, args.dst, args.shield, args.action_repeat))
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
