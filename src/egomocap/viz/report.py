"""The run report: ``RUN/report.html`` and ``RUN/report.md`` from what the run folder holds.

Sections, each present when its files are: stage timings (``run.json``), detection
(``keypoints.npz``, ``keypoints.png``), registration (``sfm/report.json``, ``sfm/scene.png``), the
fit (``fit/summary.json``: S and each term's final value per stage, ``fit/loss.png``), metrics
against the truth (``eval.json``), and thumbnails of the renders (``render/*.png``). Images are
linked by relative path, so the folder can be moved or served as it is.
"""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

import numpy as np

from ..atomic import read_json as _load
from ..atomic import write_text
from ..fitting.plausibility import MAX_SPEED_M_S


def collect(run: Path) -> dict[str, Any]:
    from ..workspace import Workspace

    run = Path(run)
    ws = Workspace(run)
    out: dict[str, Any] = {"run": str(run)}
    state = _load(ws.run_json) or {}
    out["stages"] = {k: {"status": v.get("status"), "wall_s": v.get("wall_s")}
                     for k, v in state.get("stages", {}).items()}
    k = ws.keypoints(required=False)
    if k is not None:
        found = (k.xyc[..., 2] > 0).any(1)
        out["detection"] = {"frames": len(k), "detected": int(found.sum()), "rate": float(found.mean()),
                            "partial": int(np.sum(k.partial)) if k.partial is not None else None,
                            "joint_set": k.joint_set}
        tracks = _load(ws.tracks_json) or {}
        if tracks.get("tracks"):
            out["detection"]["tracks"] = tracks["tracks"]
            out["detection"]["partner"] = tracks.get("partner")
            out["detection"]["rule"] = tracks.get("rule")
            out["detection"]["plain"] = tracks.get("plain_detected")
    sfm = _load(ws.sfm_report)
    if sfm:
        keys = ("frames", "mode", "why_not_sfm", "h_over_f", "kept_attempt", "registered", "registration_rate",
                "posed", "bridged", "models", "mean_reprojection_error_px", "points3D", "parallax", "focal_px", "focal_source",
                "gravity_from", "ground_from", "camera_height_m", "features_s", "matching_s", "mapping_s", "rotation_s")
        out["sfm"] = {k: sfm[k] for k in keys if sfm.get(k) is not None}
        if sfm.get("attempts"):
            from ..scene.stage import attempt_outcomes

            out["sfm"]["attempts"] = "; ".join(attempt_outcomes(sfm["attempts"]))
    if ws.cameras_npz.exists():
        src = ws.cameras().pose_source
        if src is not None:
            kinds, counts = np.unique(src.astype(str), return_counts=True)
            out.setdefault("sfm", {})["poses by source"] = ", ".join(f"{k} {c}" for k, c in zip(kinds, counts))
            # one letter a frame: s sfm, m merged (turned from an SfM frame), r rotation, t static, i interpolated, g given
            letter = {"sfm": "s", "merged": "m", "rotation": "r", "static": "t", "interpolated": "i", "given": "g"}
            out["sfm"]["pose timeline"] = "".join(letter.get(str(x), "?") for x in src)
    fit = ws.fit_summary_of("fit")
    if fit:
        out["fit"] = {"method": fit.get("method"), "scale": fit.get("scale"), "scale_cues": fit.get("scale_cues"),
                      "wall_s": fit.get("wall_s"), "plausibility": fit.get("plausibility"),
                      "people": fit.get("people") or {},
                      "final": {s: v.get("final", {}) for s, v in fit.get("stages", {}).items()}}
    metrics = _load(ws.eval_json)
    if metrics:
        out["metrics"] = metrics
    images = [p for p in ("keypoints.png", "keypoints_tracks.png", "sfm/scene.png", "fit/loss.png") if (run / p).exists()]
    images += sorted(str(p.relative_to(run)) for p in ws.render_dir.glob("*.png")) if ws.render_dir.exists() else []
    out["images"] = images
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {_fmt(x)}" for k, x in v.items() if k != "iteration")
    return str(v)


def _tables(info: dict[str, Any]) -> list[tuple[str, list[tuple[str, str]]]]:
    t: list[tuple[str, list[tuple[str, str]]]] = []
    if info["stages"]:
        t.append(("Stages", [(k, f"{v['status']}, {_fmt(v['wall_s'])} s") for k, v in info["stages"].items()]))
    if "detection" in info:
        d = info["detection"]
        rows = [("frames with the partner", f"{d['detected']} / {d['frames']} ({d['rate']:.0%})"),
                ("partial frames", _fmt(d["partial"])), ("joint set", d["joint_set"])]
        if d.get("tracks"):
            rows += [("frames plain MediaPipe found someone in", _fmt(d.get("plain"))),
                     ("people tracked", ", ".join(f"id {tr['id']} ({tr['frames_seen']} frames)" for tr in d["tracks"])),
                     ("partner followed", f"id {d['partner']}: {d.get('rule')} (keypoints_tracks.png; "
                                          "--person ID follows another)")]
        t.append(("Detection", rows))
    if "sfm" in info:
        s = info["sfm"]
        t.append(("Cameras", [(k.replace("_", " "), _fmt(v)) for k, v in s.items()]))
    if "fit" in info:
        f = info["fit"]
        rows = [("method", _fmt(f["method"])), ("scale S", _fmt(f["scale"]))]
        cues = f.get("scale_cues") or {}
        if cues.get("contact") is not None:
            who = "the partner's size" if not f.get("people") else "the people's sizes"
            rows += [(f"S from {who}", _fmt(cues["contact"])),
                     ("S from the camera at eye height", _fmt(cues.get("eye"))),
                     ("chance the camera is at eye height", _fmt(cues.get("p_at_eye")))]
        rows += [(f"stage {k}", _fmt(v)) for k, v in f["final"].items()]
        for tid, p in (f.get("people") or {}).items():  # fitted besides the partner, the same world (--people)
            w = p.get("plausibility") or {}
            rows.append((f"person {tid} (fit/{p['bodies']})",
                         f"{p['frames_detected']} frames detected, {p['filled_frames']} filled, "
                         f"{p['stature_m']:.2f} m tall; world check "
                         + ("plausible" if w.get("ok") else "NOT PLAUSIBLE: " + "; ".join(w.get("problems", [])))))
        t.append(("Fit", rows))
        w = f.get("plausibility")
        if w:
            t.append(("World check", [("verdict", "plausible" if w["ok"] else "NOT PLAUSIBLE: " + "; ".join(w["problems"])),
                                      ("likely wrong", w.get("likely_cause", "")),
                                      ("partner's body from upright, deg (standing frames)", _fmt(w.get("tilt_deg"))),
                                      ("frames' up directions agree (1 = all the same)", _fmt(w.get("tilt_agreement"))),
                                      ("feet above the ground, m", _fmt(w.get("foot_offset_m"))),
                                      ("camera above the ground, m", _fmt(w.get("camera_height_m"))),
                                      (f"the partner's jumps between detected frames (over {MAX_SPEED_M_S:.0f} m/s)",
                                       "; ".join(w.get("warnings", [])) or _fmt(w.get("jumps")))]))
    if "metrics" in info:
        t.append(("Metrics against the truth", [(k, _fmt(v)) for k, v in info["metrics"].items()]))
    return t


def _inline(text: str) -> str:
    """Escaped text with Markdown's `code` and **bold** spans."""
    import re

    t = html.escape(text)
    t = re.sub(r"`([^`]+)`", r"<code>\1</code>", t)
    return re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", t)


def markdown_to_html(md: str) -> str:
    """The Markdown this package writes (headings, pipe tables, paragraphs) as HTML."""
    out: list[str] = []
    lines = md.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        if not line:
            i += 1
        elif line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")), 6)
            out.append(f"<h{level}>{_inline(line[level:].strip())}</h{level}>")
            i += 1
        elif line.startswith("|"):
            rows = []
            while i < len(lines) and lines[i].strip().startswith("|"):
                cells = [c.strip() for c in lines[i].strip().strip("|").split("|")]
                if not all(set(c) <= set("-: ") for c in cells):  # the |---| rule
                    rows.append(cells)
                i += 1
            head, rest = rows[0], rows[1:]
            out.append("<table><tr>" + "".join(f"<th>{_inline(c)}</th>" for c in head) + "</tr>"
                       + "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in r) + "</tr>" for r in rest)
                       + "</table>")
        else:
            para = []
            while i < len(lines) and lines[i].strip() and not lines[i].strip().startswith(("#", "|")):
                para.append(lines[i].strip())
                i += 1
            out.append(f"<p>{_inline(' '.join(para))}</p>")
    return "\n".join(out)


def scale_svg(cues: dict[str, Any] | None, S: float | None, width: int = 560) -> str:
    """S and its two cues (the partner's size, the camera's height at eye level) on one log axis,
    as inline SVG; '' without cues."""
    import math

    if not cues or S is None:
        return ""
    points = [(label, v) for label, v in (("from the partner's size", cues.get("contact")),
                                          ("from the camera's height", cues.get("eye")), ("S", S))
              if isinstance(v, (int, float)) and v > 0 and math.isfinite(v)]
    if not points:
        return ""
    lo, hi = min(v for _, v in points) / 1.15, max(v for _, v in points) * 1.15
    x = lambda v: 20 + (width - 40) * (math.log(v) - math.log(lo)) / (math.log(hi) - math.log(lo))  # noqa: E731
    colour = {"S": "#c00", "from the partner's size": "#06c", "from the camera's height": "#090"}
    parts = [f"<line x1='20' y1='40' x2='{width - 20}' y2='40' stroke='#888'/>"]
    row = {"from the partner's size": 14, "from the camera's height": 28, "S": 62}  # no two labels on a row
    for label, v in points:
        cx = x(v)
        parts.append(f"<circle cx='{cx:.1f}' cy='40' r='6' fill='{colour[label]}'/>"
                     f"<text x='{cx:.1f}' y='{row[label]}' font-size='12' text-anchor='middle' "
                     f"fill='{colour[label]}'>{html.escape(label)} {v:.3g}</text>")
    p_eye = cues.get("p_at_eye")
    caption = "" if p_eye is None else (f"<text x='20' y='82' font-size='11' fill='#555'>chance the camera is at "
                                        f"eye height: {p_eye:.2f} (log axis)</text>")
    return (f"<svg class='scale' width='{width}' height='90' xmlns='http://www.w3.org/2000/svg'>"
            + "".join(parts) + caption + "</svg>")


def write_report(run: Path, extra_markdown: str = "") -> dict[str, Any]:
    from ..workspace import Workspace

    run = Path(run)
    ws = Workspace(run)
    info = collect(run)
    tables = _tables(info)
    md = [f"# egomocap run report\n\n`{info['run']}`\n"]
    if extra_markdown:
        md.append(extra_markdown)
    for title, rows in tables:
        md.append(f"## {title}\n\n| | |\n|---|---|\n" + "\n".join(f"| {k} | {v} |" for k, v in rows) + "\n")
    if info["images"]:
        md.append("## Pictures\n\n" + "\n".join(f"![{p}]({p})" for p in info["images"]) + "\n")
    write_text(ws.report_md, "\n".join(md))
    body = [f"<h1>egomocap run report</h1><p><code>{html.escape(info['run'])}</code></p>"]
    if extra_markdown:
        body.append(markdown_to_html(extra_markdown))
    for title, rows in tables:
        body.append(f"<h2>{html.escape(title)}</h2><table>" + "".join(
            f"<tr><th>{html.escape(k)}</th><td>{html.escape(v)}</td></tr>" for k, v in rows) + "</table>")
        if title == "Fit":
            fit = info.get("fit") or {}
            svg = scale_svg(fit.get("scale_cues"), fit.get("scale"))
            if svg:
                body.append("<h3>The scale and its cues</h3>" + svg)
    if info["images"]:
        body.append("<h2>Pictures</h2><div class='grid'>" + "".join(
            f"<figure><img src='{html.escape(p)}' alt='{html.escape(p)}'><figcaption>{html.escape(p)}</figcaption></figure>"
            for p in info["images"]) + "</div>")
    page = ("<!doctype html><html lang='en'><head><meta charset='utf-8'><title>egomocap report</title><style>"
            "body{font-family:sans-serif;margin:2em;max-width:1200px}table{border-collapse:collapse}"
            "th,td{border:1px solid #ccc;padding:4px 8px;text-align:left}th{background:#f4f4f4}"
            ".grid{display:flex;flex-wrap:wrap;gap:12px}figure{margin:0}img{max-width:380px;display:block}"
            "figcaption{font-size:12px;color:#555}</style></head><body>" + "".join(body) + "</body></html>")
    write_text(ws.report_html, page)
    return info
