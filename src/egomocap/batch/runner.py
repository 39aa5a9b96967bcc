"""``egomocap batch``: many clips, each an ordinary run folder ``OUT/<name>/``, run as Ray tasks.

The driver (this module) decides what each clip needs, submits at most ``jobs`` Ray tasks at a
time (:func:`egomocap.batch.worker.run_clip`, ``threads`` CPUs each, so the cores are filled
without oversubscribing them), records each clip's end in ``OUT/batch.json`` as soon as it comes
back, and writes ``OUT/batch.csv`` and ``OUT/batch.html`` (:mod:`.summary`).

What a clip needs, on every run of the same command:

- *done*: every stage of its run folder is done with the fingerprints its options give, and the
  stages' files are there: nothing to do (a deleted ``fit/`` makes only the fit run again);
- *failed* (a bad input: corrupt video, nobody in view, SfM stopped): kept as it is unless its
  options or its file changed, or ``--retry-failed``; the same input would fail the same way;
- *interrupted* (its worker died: killed, out of memory, the batch stopped) or never run: run,
  resuming from the stages its run folder has finished.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

from ..atomic import read_json, write_json
from ..errors import EgomocapError, InputError
from ..workspace import STAGES, file_fingerprint, fingerprint
from .clips import Clip
from .worker import prepare, run_clip

log = logging.getLogger(__name__)
STATE = "batch.json"


@dataclass
class Plan:
    """How the clips run: ``jobs`` at once, ``threads`` CPUs each (None: this machine's
    defaults, :meth:`sized`), on Ray at ``address``."""

    jobs: int | None = None
    threads: int | None = None
    address: str | None = None
    memory_gb: float | None = None
    retry_failed: bool = False

    def __post_init__(self) -> None:
        if self.jobs is not None and self.jobs < 1:
            raise InputError(f"--jobs {self.jobs}: must be at least 1")
        if self.threads is not None and self.threads < 1:
            raise InputError(f"--cpus-per-clip {self.threads}: must be at least 1")
        if self.memory_gb is not None and not self.memory_gb > 0:
            raise InputError(f"--memory-per-clip {self.memory_gb}: must be positive")

    def sized(self, n_clips: int) -> "Plan":
        """Jobs and threads for ``n_clips`` clips to run. On this machine: as many clips at once
        as cores, one thread each (two one-thread clips beat one two-thread clip on 2 cores:
        docs/batch.md), and the cores shared among fewer clips when fewer are left; on a cluster,
        one CPU per clip and every clip submitted (Ray places them)."""
        import dataclasses

        n = max(1, n_clips)
        if self.address:
            return dataclasses.replace(self, jobs=min(self.jobs or n, n), threads=self.threads or 1)
        cores = local_cores()
        jobs = min(self.jobs or max(1, cores // (self.threads or 1)), n)
        return dataclasses.replace(self, jobs=jobs, threads=self.threads or max(1, cores // jobs))


def local_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def load_state(out: Path) -> dict[str, Any]:
    path = out / STATE
    if not path.exists():
        return {"clips": {}}
    try:
        state = json.loads(path.read_text())
    except (OSError, ValueError) as e:
        raise EgomocapError(f"{path}: unreadable batch state ({e}); delete it to start the batch record again "
                            "(the run folders keep their own)") from None
    state.setdefault("clips", {})
    return state


def clip_key(clip: Clip) -> str:
    """Changes when the clip's options or its file change (a failed clip is then tried again)."""
    video = Path(clip.video)
    return fingerprint(clip.to_dict(), file_fingerprint(video) if video.exists() else None)


def finished(run: Path, cfg, inputs) -> bool:
    """Every stage done in ``run`` with these options' fingerprints, and its files there."""
    from ..stages import stage_fingerprints
    from ..workspace import Workspace

    if not (run / "run.json").exists():
        return False
    ws = Workspace(run)
    fps = stage_fingerprints(cfg, inputs)
    return all(ws.is_done(s, fps[s]) for s in STAGES)


def run_batch(clips: list[Clip], out: Path, p: Plan, echo: Callable[[str], None] = print) -> list[dict[str, Any]]:
    """Run every clip that needs it; the summary rows (also in ``OUT/batch.csv`` and ``batch.html``)."""
    from .summary import write_summary

    out.mkdir(parents=True, exist_ok=True)
    state = load_state(out)
    records: dict[str, dict[str, Any]] = state["clips"]
    todo: list[Clip] = []
    keys: dict[str, str] = {}  # of the clips to run, recorded when each starts
    for clip in clips:
        key, prev = clip_key(clip), records.get(clip.name, {})
        base = {"video": str(clip.video), "options": clip.options, "key": key}
        try:
            cfg, inputs = prepare(clip.to_dict())
        except EgomocapError as e:  # a bad option: no task
            records[clip.name] = {**base, "status": "failed", "error": str(e), "action": "ran", "wall_s": 0.0}
            continue
        if finished(out / clip.name, cfg, inputs):
            records[clip.name] = {**prev, **base, "status": "done", "action": "skipped"}
        elif prev.get("status") == "failed" and prev.get("key") == key and not p.retry_failed:
            records[clip.name] = {**prev, "action": "kept"}
        else:
            todo.append(clip)
            keys[clip.name] = key
    _save(out, state)
    if todo:
        sized = p.sized(len(todo))
        echo(f"batch: {len(todo)} of {len(clips)} clips to run into {out}, {sized.jobs} at a time, "
             f"{sized.threads} CPU each" + (f", on Ray at {p.address}" if p.address else ""))
        _execute(todo, keys, out, sized, records, lambda: _save(out, state), echo)
    else:
        done = sum(records[c.name].get("status") == "done" for c in clips)
        kept = sum(records[c.name].get("action") == "kept" for c in clips)
        echo(f"batch: nothing to run; {done} of {len(clips)} clips are done"
             + (f", {kept} kept as failed (--retry-failed runs them again)" if kept else ""))
    return write_summary(out, clips, records)


def _save(out: Path, state: dict[str, Any]) -> None:
    write_json(out / STATE, state)


def _execute(todo: list[Clip], keys: dict[str, str], out: Path, p: Plan, records: dict[str, dict[str, Any]],
             save: Callable[[], None], echo: Callable[[str], None]) -> None:
    ray = _ray()
    from ..progress import bar

    sentinel = out / f".batch-{os.getpid()}-{int(time.time())}"
    sentinel.write_text("egomocap batch: this file shows each worker that it sees the --out folder\n")
    env = {k: os.environ[k] for k in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT", "ANNY_CACHE_DIR", "EGOMOCAP_SMPLX_PATH")
           if k in os.environ}
    started_ray = not ray.is_initialized()
    if started_ray:
        kwargs: dict[str, Any] = dict(include_dashboard=False, log_to_driver=False,
                                      logging_level=logging.WARNING, runtime_env={"env_vars": env})
        if p.address:
            ray.init(address=p.address, **kwargs)
        else:
            # the tasks pass small records only: a small object store, not Ray's 30% of the memory
            ray.init(num_cpus=p.jobs * p.threads, object_store_memory=200 * 2**20, **kwargs)
    try:
        total = ray.cluster_resources()
        if p.threads > total.get("CPU", 0):
            raise InputError(f"--cpus-per-clip {p.threads}: the Ray cluster has {total.get('CPU', 0):g} CPUs")
        if p.memory_gb is not None and p.memory_gb * 2**30 > total.get("memory", 0):
            raise InputError(f"--memory-per-clip {p.memory_gb}: the Ray cluster has "
                             f"{total.get('memory', 0) / 2**30:.1f} GiB for tasks")
        opts: dict[str, Any] = {"num_cpus": p.threads, "max_retries": 0}
        if p.memory_gb is not None:
            opts["memory"] = int(p.memory_gb * 2**30)
        task = ray.remote(run_clip)
        queue = list(todo)
        running: dict[Any, tuple[Clip, float]] = {}
        done_walls: list[float] = []
        progress = bar(total=len(todo), desc="batch", unit="clip")
        try:
            while queue or running:
                while queue and len(running) < p.jobs:
                    clip = queue.pop(0)
                    ref = task.options(name=f"egomocap:{clip.name}", **opts).remote(
                        clip.to_dict(), str(out / clip.name), p.threads, str(sentinel))
                    running[ref] = (clip, time.time())
                    records[clip.name] = {**records.get(clip.name, {}), "video": str(clip.video),
                                          "options": clip.options, "key": keys[clip.name],
                                          "status": "running", "action": "ran", "error": None}
                    save()
                ready, _ = ray.wait(list(running), num_returns=1, timeout=2.0)
                if not ready:
                    progress.set_postfix_str(_stages_now(out, [c for c, _ in running.values()]), refresh=True)
                    continue
                ref = ready[0]
                clip, t0 = running.pop(ref)
                try:
                    rec = ray.get(ref)
                except ray.exceptions.RayError as e:  # the worker died: killed, out of memory
                    rec = {"status": "interrupted", "wall_s": round(time.time() - t0, 2),
                           "error": f"the worker process died ({_ray_reason(e)}); re-run the batch to resume "
                                    "this clip from its last finished stage"}
                records[clip.name] = {**records[clip.name], **rec, "finished": time.strftime("%Y-%m-%dT%H:%M:%S")}
                save()
                done_walls.append(rec["wall_s"])
                progress.update()
                left = len(queue) + len(running)
                eta = sum(done_walls) / len(done_walls) * left / p.jobs
                line = (f"[{len(done_walls)}/{len(todo)}] {clip.name}: {rec['status']} in {rec['wall_s']:.0f} s"
                        + (f" ({rec['error']})" if rec.get("error") else "")
                        + (f"; {left} to go, about {_duration(eta)}" if left else ""))
                progress.write(line) if not progress.disable else echo(line)
        except KeyboardInterrupt:
            for ref, (clip, _) in running.items():
                ray.cancel(ref, force=True)
                records[clip.name] = {**records[clip.name], "status": "interrupted",
                                      "error": "the batch was interrupted; re-run it to resume this clip"}
            save()
            raise
        finally:
            progress.close()
    finally:
        sentinel.unlink(missing_ok=True)
        if started_ray:
            ray.shutdown()


def _duration(s: float) -> str:
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.0f} min" if s < 5400 else f"{s / 3600:.1f} h"


def _ray():
    try:
        import ray
    except ImportError:
        raise InputError("egomocap batch runs its clips on Ray, which is not installed: "
                         "pip install 'egomocap[batch]'") from None
    return ray


def _ray_reason(e: Exception) -> str:
    text = str(e).strip().splitlines()
    first = next((t for t in text if t.strip()), "")
    return f"{type(e).__name__}: {first}"[:300]


def _stages_now(out: Path, clips: list[Clip]) -> str:
    """``name:stage`` of each running clip, from its run.json."""
    parts = []
    for c in clips:
        stages = (read_json(out / c.name / "run.json") or {}).get("stages", {})
        stage = next((s for s in STAGES if stages.get(s, {}).get("status") == "running"), "start")
        parts.append(f"{c.name}:{stage}")
    return " ".join(parts)
