"""What pybullet's ``rayTestBatch`` costs inside a harness flight, and what would not make it cheaper.

    python benchmarks/bench_rays.py              # replay rays captured in flight (~1 minute)
    python benchmarks/bench_rays.py --harness    # + the whole hard-tier harness, rays timed (~7 minutes)

**Replay.** One batch of 16 hard test fields flies the ``ewf`` baseline. Three of its
``rayTestBatch`` calls are captured (the rays as sent, and where every obstacle and UAV sphere
was), and each is cast again, side by side, in fresh worlds: as sent; with a collision mask no
body matches (no hit can be reported); with every ray ending 1 % of its length past where it hit;
without the UAV spheres; in an empty world. Prints the median µs per ray of each, then the
same for one capsule alone, crossed and passed by.

**Harness** (``--harness``): ``baselines.evaluate`` on 100 hard test fields, the five scripted
baselines, 2 workers, with a timer around every ``rayTestBatch`` call. Prints each task's CPU time
and its time inside ``rayTestBatch``, and the floor the rays alone set on the wall clock
(their CPU time over the workers).

The timers wrap pybullet's client methods from outside (``BulletClient.__getattr__``), so the
package is benchmarked as it ships.
"""

from __future__ import annotations

import argparse
import pickle
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

CAPTURE_AT = (500, 1500, 2500)  # rayTestBatch calls of the batch (steps, roughly) to capture


def _wrap_ray_calls(on_call) -> None:
    """Call ``on_call(client, method, starts, ends, kwargs)`` instead of every ``rayTestBatch``."""
    from pybullet_utils import bullet_client

    plain = bullet_client.BulletClient.__getattr__

    def getattr_(self, name):
        method = plain(self, name)
        if name != "rayTestBatch":
            return method
        return lambda starts, ends, **kw: on_call(self, method, starts, ends, kw)

    bullet_client.BulletClient.__getattr__ = getattr_


def capture(out: Path) -> list[dict]:
    """Fly 16 hard test fields with ``ewf`` and keep the rays of the ``CAPTURE_AT`` calls, with
    the world's fields and its last push (what ``_world`` needs to build the same world)."""
    import ewf_env.core.world as world_module

    worlds: list = []
    plain_cast = world_module.BulletWorld.cast_rays

    def cast_rays(self, *args, **kwargs):  # to know which world a call comes from
        worlds[:] = [self]
        return plain_cast(self, *args, **kwargs)

    world_module.BulletWorld.cast_rays = cast_rays
    captured: list[dict] = []
    count = [0]

    def on_call(client, method, starts, ends, kw):
        count[0] += 1
        result = method(starts, ends, **kw)
        if count[0] in CAPTURE_AT:
            w = worlds[0]
            captured.append(
                {
                    "starts": np.array(starts),
                    "ends": np.array(ends),
                    "fields": w._field_specs(),
                    "pushed": w._pushed,
                    "fractions": np.array([r[2] for r in result]),
                    "normals": np.array([r[4] for r in result]),
                }
            )
        return result

    _wrap_ray_calls(on_call)
    from baselines.evaluate import episode_seeds, fly_batch

    fly_batch("ewf", "hard", episode_seeds("hard", "test", 16, 0), 16)
    out.write_bytes(pickle.dumps(captured))
    return captured


def _world(c: dict, uavs: bool = True, obstacles: bool = True):
    """A ``BulletWorld`` built as the captured one was (optionally without its UAV spheres or its
    obstacles)."""
    from ewf_env.core.world import BulletWorld

    world = BulletWorld()
    world.build_fields([(n if uavs else 0, r, alt, o if obstacles else o[:0]) for n, r, alt, o in c["fields"]])
    if uavs:
        world.push(*c["pushed"])
    return world


def _per_ray(p, starts, ends, mask: int = 2, repeats: int = 15) -> tuple[float, list]:
    result = p.rayTestBatch(starts, ends, collisionFilterMask=mask)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        p.rayTestBatch(starts, ends, collisionFilterMask=mask)
        times.append(time.perf_counter() - t0)
    return 1e6 * statistics.median(times) / len(starts), result


def one_capsule() -> None:
    """A world of one capsule (radius 6 m, the hard tier's size): rays that cross it against rays
    that pass beside its bounding box."""
    from ewf_env.core.world import BulletWorld

    world = BulletWorld()
    world.build(0, 0.5, 10.0, np.array([[0.0, 0.0, 6.0]]))
    ang = np.linspace(-0.1, 0.1, 2000)
    s = np.stack([-40.0 * np.cos(ang), -40.0 * np.sin(ang), np.full(ang.size, 10.0)], axis=1)
    e = s + np.stack([64.0 * np.cos(ang), 64.0 * np.sin(ang), np.zeros(ang.size)], axis=1)
    across, _ = _per_ray(world.client, s, e)
    beside, _ = _per_ray(world.client, s + [0.0, 20.0, 0.0], e + [0.0, 20.0, 0.0])
    world.close()
    print(f"one capsule alone: {across:.2f} µs per ray through it, {beside:.2f} µs per ray beside its box")


def replay(captured: list[dict]) -> None:
    print("µs per ray, median of 15 casts of each captured call (mask 2: the obstacles' group)")
    cols = ("as sent", "mask 4", "to hit+1%", "no UAVs", "empty")
    print(f"{'call':>5} {'rays':>6} {'hits':>6} | " + " ".join(f"{c:>9}" for c in cols))
    for k, c in zip(CAPTURE_AT, captured):
        s, e = c["starts"], c["ends"]
        full, bare, empty_world = _world(c), _world(c, uavs=False), _world(c, uavs=False, obstacles=False)
        as_sent, result = _per_ray(full.client, s, e)
        no_group, _ = _per_ray(full.client, s, e, mask=4)  # no body is in group 4
        frac = np.array([r[2] for r in result])
        short, _ = _per_ray(full.client, s, s + (e - s) * np.minimum(1.0, frac + 0.01)[:, None])
        no_uavs, _ = _per_ray(bare.client, s, e)
        empty, _ = _per_ray(empty_world.client, s, e)
        for world in (full, bare, empty_world):
            world.close()
        hits = sum(r[0] >= 0 for r in result)
        same = np.array_equal(frac, c["fractions"]) and np.array_equal(np.array([r[4] for r in result]), c["normals"])
        row = " ".join(f"{v:>9.2f}" for v in (as_sent, no_group, short, no_uavs, empty))
        note = "" if same else "  (the rebuilt world's hits differ from the flight's)"
        print(f"{k:>5} {len(s):>6} {hits:>6} | {row}{note}")


HARNESS = """
import sys, time
sys.path.insert(0, {root!r}); sys.path.insert(0, {bench!r})
from bench_rays import _wrap_ray_calls
timer = {{"ray": 0.0}}
def on_call(client, method, starts, ends, kw):
    t0 = time.perf_counter()
    try:
        return method(starts, ends, **kw)
    finally:
        timer["ray"] += time.perf_counter() - t0
_wrap_ray_calls(on_call)
import baselines.evaluate as ev
plain = ev.run_batch
def run_batch(task):  # forked workers inherit this, and append one line per task
    timer["ray"] = 0.0
    c0 = time.process_time()
    out = plain(task)
    with open({log!r}, "a") as f:
        f.write(f"{{task[0]}} {{len(task[2])}} {{time.process_time() - c0:.2f}} {{timer['ray']:.2f}}\\n")
    return out
ev.run_batch = run_batch
t0 = time.perf_counter()
ev.main(["--policies", "ewf,constant,switch,apf,formation", "--suite", "hard", "--split", "test",
         "--episodes", "100", "--seed", "0", "--workers", "2", "--out", {out!r}, "--no-progress"])
print("WALL", time.perf_counter() - t0)
"""


def harness(tmp: Path) -> None:
    log = tmp / "tasks.log"
    code = HARNESS.format(root=str(ROOT), bench=str(ROOT / "benchmarks"), log=str(log), out=str(tmp / "out"))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=tmp)
    wall = float(out.stdout.split("WALL")[-1])
    rows = [line.split() for line in log.read_text().splitlines()]
    print(f"{'policy':>10} {'fields':>6} {'CPU s':>7} {'rays s':>7} {'share':>6}")
    for name, n, cpu, ray in rows:
        print(f"{name:>10} {n:>6} {float(cpu):>7.1f} {float(ray):>7.1f} {float(ray) / float(cpu):>6.0%}")
    cpu = sum(float(r[2]) for r in rows)
    ray = sum(float(r[3]) for r in rows)
    print(f"tasks: {cpu:.0f} CPU s, of which rayTestBatch {ray:.0f} s ({ray / cpu:.0%}); wall clock {wall:.0f} s")
    print(f"floor set by the rays alone on 2 workers: {ray / 2:.0f} s; every other stage would have to fit in")
    print(f"the rest of a target, e.g. 300 s leaves {2 * 300 - ray:.0f} CPU s for what now takes {cpu - ray:.0f}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--harness", action="store_true", help="also time the rays of the whole hard-tier harness")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        # the capture runs in a child, so the flight is the package's own (no wrapper left behind)
        code = (
            f"import sys; sys.path.insert(0, {str(ROOT)!r}); sys.path.insert(0, {str(ROOT / 'benchmarks')!r}); "
            f"from pathlib import Path; from bench_rays import capture; capture(Path({str(tmp / 'cap.pkl')!r}))"
        )
        subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp, stdout=subprocess.DEVNULL)
        replay(pickle.loads((tmp / "cap.pkl").read_bytes()))
        one_capsule()
        if args.harness:
            harness(tmp)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
