"""The batch's summary: ``OUT/batch.csv``, ``OUT/batch.html`` and a short table on the terminal.

One row per clip, from the batch record (status, error, what this run did) and the clip's run
folder (run.json's stage info and wall times, fit/summary.json's scale cues, the thumbnail).
"""

from __future__ import annotations

import csv
import html
import io
from pathlib import Path
from typing import Any

from ..atomic import read_json, write_text
from ..workspace import STAGES
from .clips import Clip
from .worker import THUMBNAIL

COLUMNS = ("clip", "status", "action", "error", "failed_stage", "frames", "detection_rate", "registration_rate",
           "camera", "scale", "scale_contact", "scale_eye", "world_ok",
           *(f"{s}_s" for s in STAGES), "wall_s", "host", "video", "run_dir", "thumbnail")


def _read(path: Path) -> dict[str, Any]:
    return read_json(path) or {}


def row(out: Path, clip: Clip, rec: dict[str, Any]) -> dict[str, Any]:
    run = out / clip.name
    stages = _read(run / "run.json").get("stages", {})  # read, not a Workspace: that would create the folder
    info = lambda s: stages.get(s, {}).get("info") or {}  # noqa: E731
    cues = _read(run / "fit" / "summary.json").get("scale_cues") or {}
    fit_done = stages.get("fit", {}).get("status") == "done"
    r = {"clip": clip.name, "status": rec.get("status", "not run"), "action": rec.get("action", ""),
         "error": rec.get("error") or "", "failed_stage": rec.get("stage") or "",
         "frames": info("frames").get("frames"), "detection_rate": info("detect").get("detection_rate"),
         "registration_rate": info("sfm").get("registration_rate"), "camera": info("sfm").get("mode"),
         "scale": info("fit").get("scale") if fit_done else None,
         "scale_contact": cues.get("contact") if fit_done else None,
         "scale_eye": cues.get("eye") if fit_done else None,
         "world_ok": info("fit").get("world_ok") if fit_done else None,
         **{f"{s}_s": stages.get(s, {}).get("wall_s") for s in STAGES},
         "wall_s": rec.get("wall_s"), "host": rec.get("host"), "video": str(clip.video), "run_dir": str(run),
         "thumbnail": f"{clip.name}/{THUMBNAIL}" if fit_done and (run / THUMBNAIL).exists() else ""}
    return r


def write_summary(out: Path, clips: list[Clip], records: dict[str, dict[str, Any]]) -> list[dict[str, Any]]:
    rows = [row(out, c, records.get(c.name, {})) for c in clips]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: _csv(v) for k, v in r.items()})
    write_text(out / "batch.csv", buf.getvalue())
    write_text(out / "batch.html", to_html(rows))
    return rows


def _csv(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float):
        return f"{v:.6g}"
    return v


def _pct(v) -> str:
    return "" if v is None else f"{100 * v:.0f}%"


def _num(v, fmt="{:.3g}") -> str:
    return "" if v is None else fmt.format(v)


def table(rows: list[dict[str, Any]]) -> str:
    """The short table printed at the end of a batch."""
    head = ("clip", "status", "this run", "frames", "detected", "posed", "S", "fit s", "error")
    lines = [[r["clip"], r["status"], r["action"], _num(r["frames"], "{}"), _pct(r["detection_rate"]),
              _pct(r["registration_rate"]), _num(r["scale"]), _num(r["fit_s"], "{:.0f}"),
              (r["error"][:70] + "...") if len(r["error"]) > 73 else r["error"]] for r in rows]
    widths = [max(len(h), *(len(str(l[i])) for l in lines)) for i, h in enumerate(head)]
    fmt = lambda cells: "  ".join(str(c).ljust(w) for c, w in zip(cells, widths)).rstrip()  # noqa: E731
    counts = {s: sum(r["status"] == s for r in rows) for s in ("done", "failed", "interrupted")}
    return "\n".join([fmt(head), fmt(["-" * w for w in widths]), *map(fmt, lines),
                      ", ".join(f"{n} {s}" for s, n in counts.items() if n) or "nothing run"])


def to_html(rows: list[dict[str, Any]]) -> str:
    e = html.escape
    head = ("", "clip", "status", "frames", "detected", "posed", "camera", "S", "S from size", "S from eye height",
            "world", *(f"{s} s" for s in STAGES), "error")
    body = []
    for r in rows:
        thumb = f'<img src="{e(r["thumbnail"])}" width="200">' if r["thumbnail"] else ""
        world = {True: "plausible", False: "NOT plausible", None: ""}[r["world_ok"]]
        cells = [thumb, f'<a href="{e(r["clip"])}/report.html">{e(r["clip"])}</a>', e(r["status"]),
                 _num(r["frames"], "{}"), _pct(r["detection_rate"]), _pct(r["registration_rate"]),
                 e(r["camera"] or ""), _num(r["scale"]), _num(r["scale_contact"]), _num(r["scale_eye"]), world,
                 *(_num(r[f"{s}_s"], "{:.1f}") for s in STAGES),
                 e(r["error"] + (f" [{r['failed_stage']}]" if r["failed_stage"] else ""))]
        cls = {"done": "ok", "failed": "bad", "interrupted": "warn"}.get(r["status"], "")
        body.append(f'<tr class="{cls}">' + "".join(f"<td>{c}</td>" for c in cells) + "</tr>")
    return ("<!doctype html><meta charset=utf-8><title>egomocap batch</title>"
            "<style>body{font-family:sans-serif}table{border-collapse:collapse}td,th{border:1px solid #ccc;"
            "padding:4px 6px;vertical-align:top}tr.bad td{background:#fde}tr.warn td{background:#ffd}</style>"
            "<h1>egomocap batch</h1><table><tr>" + "".join(f"<th>{e(h)}</th>" for h in head) + "</tr>"
            + "".join(body) + "</table>\n")
