"""Batch throughput and the fit under load, on this machine. Prints two tables.

    python benchmarks/batch_throughput.py [--clips 4] [--max-frames 20] [--skip-throughput] [--skip-load]

1. **Clips per hour** with ``egomocap batch --jobs 1`` (one clip at a time, all cores) and
   ``--jobs 2`` (two at a time, one CPU each), on the same clips in one run: the first
   ``--clips`` real clips of ``../shared/data/video``, ``--max-frames`` kept frames each, every
   stage (frames, MediaPipe, COLMAP, the fit).
2. **The fit under load**: the fit stage of a 54-frame synthetic sequence alone, and beside a
   second fit on the other sequence, with the thread settings a user could have: libgomp's
   default waiting (300,000 spins: the slowdown the issue measured), sleeping at once
   (``OMP_WAIT_POLICY=PASSIVE``), egomocap's default (3,000 spins, ``threads.short_spins``), and
   ``--threads 1``. The time is the fit's own, its three stages summed (``fit/summary.json: wall_s``).
"""
import argparse
import csv
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
VIDEOS = ROOT.parent / "shared" / "data" / "video"
EGOMOCAP = [sys.executable, "-m", "egomocap.cli"]


def batch(clips: list[Path], out: Path, jobs: int, max_frames: int) -> dict:
    manifest = out.parent / f"{out.name}.csv"
    with open(manifest, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["video", "max_frames"])
        for c in clips:
            w.writerow([str(c), max_frames])
    t0 = time.perf_counter()
    r = subprocess.run([*EGOMOCAP, "batch", str(manifest), "-o", str(out), "--jobs", str(jobs)],
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    rows = list(csv.DictReader(open(out / "batch.csv")))
    stage = {s: sum(float(r[f"{s}_s"] or 0) for r in rows) for s in ("frames", "detect", "sfm", "fit")}
    return {"jobs": jobs, "wall_s": wall, "done": sum(r["status"] == "done" for r in rows), "clips": len(rows),
            "clips_per_hour": len(rows) / wall * 3600, "stage_s": stage, "rc": r.returncode,
            "failed": [(r["clip"], r["error"]) for r in rows if r["status"] != "done"]}


def throughput(n: int, max_frames: int, work: Path) -> None:
    clips = sorted(VIDEOS.glob("*.mp4"))[:n]
    if not clips:
        sys.exit(f"no clips in {VIDEOS}")
    rows = [batch(clips, work / f"jobs{j}", j, max_frames) for j in (1, 2)]
    print(f"\n## Batch throughput: {len(clips)} real clips ({', '.join(c.stem for c in clips)}), "
          f"{max_frames} kept frames each, {os.cpu_count()} cores\n")
    print("| --jobs | CPU per clip | clips done | wall (s) | clips per hour | detect s | sfm s | fit s |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        st = r["stage_s"]
        print(f"| {r['jobs']} | {os.cpu_count() // r['jobs']} | {r['done']}/{r['clips']} | {r['wall_s']:.0f} | "
              f"{r['clips_per_hour']:.0f} | {st['detect']:.0f} | {st['sfm']:.0f} | {st['fit']:.0f} |")
    print(f"\n2 workers / 1 worker: {rows[1]['clips_per_hour'] / rows[0]['clips_per_hour']:.2f}x "
          "(stage columns: the sum over clips of each stage's own wall time)")
    for r in rows:
        for name, err in r["failed"]:
            print(f"  --jobs {r['jobs']}: {name} not done: {err}")


def fit_seconds(run: Path, fit_dir: str) -> float:
    return sum(json.loads((run / fit_dir / "summary.json").read_text())["wall_s"].values())  # per stage


def under_load(work: Path) -> None:
    seqs = []
    for i in (1, 2):
        s = work / f"seq{i}"
        subprocess.run([*EGOMOCAP, "synth", "-o", str(s), "--frames", "54", "--seed", str(i)], check=True,
                       capture_output=True)
        seqs.append(s)

    def fits(n: int, extra_env: dict, flags: list[str], tag: str) -> list[float]:
        env = {k: v for k, v in {**os.environ, **extra_env}.items() if v != ""}
        procs = [subprocess.Popen([*EGOMOCAP, *flags, "fit", str(seqs[k]), "--fit-dir", f"fit_{tag}"], env=env,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for k in range(n)]
        for p in procs:
            if p.wait() != 0:
                sys.exit(f"fit {tag} failed")
        return [fit_seconds(seqs[k], f"fit_{tag}") for k in range(n)]

    quiet = {"OMP_WAIT_POLICY": "", "GOMP_SPINCOUNT": ""}  # unset: egomocap's default (threads.short_spins)
    cases = [("alone, default threads, egomocap's default waits", 1, quiet, []),
             ("alone, default threads, libgomp's default waits (300,000 spins)", 1, {"GOMP_SPINCOUNT": "300000"}, []),
             ("alone, --threads 1", 1, quiet, ["--threads", "1"]),
             ("beside a 2nd fit, default threads, libgomp's default waits", 2, {"GOMP_SPINCOUNT": "300000"}, []),
             ("beside a 2nd fit, default threads, OMP_WAIT_POLICY=PASSIVE", 2, {"OMP_WAIT_POLICY": "PASSIVE"}, []),
             ("beside a 2nd fit, default threads, egomocap's default waits (3,000 spins)", 2, quiet, []),
             ("beside a 2nd fit, --threads 1 each (egomocap batch --jobs 2)", 2, quiet, ["--threads", "1"])]
    fits(1, quiet, [], "warmup")  # first-run costs (caches, page cache) out of the table
    alone = None
    print(f"\n## The fit stage of a 54-frame sequence under load ({os.cpu_count()} cores)\n")
    print("| case | fit stage (s) | x alone |")
    print("|---|---|---|")
    for k, (label, n, env, flags) in enumerate(cases):
        t = fits(n, env, flags, f"c{k}")[0]
        alone = t if alone is None else alone
        print(f"| {label} | {t:.1f} | {t / alone:.2f} |")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--clips", type=int, default=4)
    ap.add_argument("--max-frames", type=int, default=20)
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-load", action="store_true")
    ap.add_argument("--keep", type=Path, help="Work folder to keep (default: a temporary one, removed).")
    args = ap.parse_args()
    work = args.keep or Path(tempfile.mkdtemp(prefix="egomocap-batch-bench-"))
    work.mkdir(parents=True, exist_ok=True)
    try:
        if not args.skip_throughput:
            throughput(args.clips, args.max_frames, work)
        if not args.skip_load:
            under_load(work)
    finally:
        if args.keep is None:
            shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
