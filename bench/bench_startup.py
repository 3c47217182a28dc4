"""Start-up and stage overhead: how long a stage that does little takes, Python start-up included.

    python bench/bench_startup.py [--repeat 7]

Times `wganvo --help` and `wganvo mirror` of one synthetic 300-frame table as separate processes
(what DVC runs), prints the median wall and CPU seconds of each (the aim: mirror under 2 s), and
the heavy modules each process imported.
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from wganvo.data.frames import write_frames

HEAVY = ("torch", "mlflow", "matplotlib", "pandas", "cv2", "pyarrow", "numpy")
PROBE = (
    "import sys, atexit\n"
    "atexit.register(lambda: print('MODULES', *[m for m in {h!r} if m in sys.modules], file=sys.stderr))\n"
)


def timed(args: list[str], cwd: Path) -> tuple[float, float, str]:
    code = PROBE.format(h=HEAVY) + f"sys.argv = {['wganvo', *args]!r}\nfrom stages.cli import main\nmain()\n"
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    modules = next((line.split()[1:] for line in out.stderr.splitlines() if line.startswith("MODULES")), [])
    return wall, cpu, " ".join(modules)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        (folder / "params.yaml").write_text("{}\n")
        rng = np.random.default_rng(0)
        write_frames(
            folder / "03.arrow",
            sequence="03",
            images=rng.integers(0, 256, (300, 96, 128), dtype=np.uint8),
            K=np.eye(3),
            native_size=(1241, 376),
            crop_box=(370, 0, 500, 375),
            poses=np.tile(np.eye(4), (300, 1, 1)),
        )
        commands = {
            "wganvo --help": ["--help"],
            "wganvo mirror (300 frames)": ["mirror", "--frames", "03.arrow", "--out", "03m.arrow"],
        }
        for name, argv in commands.items():
            runs = [timed(argv, folder) for _ in range(args.repeat)]
            wall = statistics.median(r[0] for r in runs)
            cpu = statistics.median(r[1] for r in runs)
            print(
                f"{name:28s} median {wall:5.2f} s wall, {cpu:5.2f} s CPU over {args.repeat} runs; "
                f"imports: {runs[-1][2] or 'none of ' + ', '.join(HEAVY)}"
            )


if __name__ == "__main__":
    main()
