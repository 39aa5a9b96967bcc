"""The ``egomocap`` command line.

``run`` does everything on a video; ``detect``, ``sfm`` and ``fit`` run the pipeline up to that
stage (on a video with ``--out``, or again on an existing run folder); ``demo``, ``synth``,
``bench``, ``eval``, ``render`` and ``export`` work on synthetic data and on results.

Errors caused by input print one line and exit with status 2.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Optional

import typer

from . import cli_options
from . import threads as threads_

threads_.short_spins()  # before anything loads torch: two egomocap processes must not spin on one core

from .config import RunConfig, check_height  # noqa: E402
from .errors import EgomocapError, InputError  # noqa: E402
from .run_options import build_config, check_source_fps  # noqa: E402

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Capture the 3D motion of the person an egocentric camera is looking at, "
                       "and place it in the scene reconstructed from the same video.")
log = logging.getLogger("egomocap")


@app.callback()
def _global_options(threads: Optional[int] = typer.Option(
        None, "--threads", min=1,
        help="Threads for torch, OpenCV and COLMAP in this run (default: all cores; "
             "set 1 or 2 when running several egomocap processes side by side).")) -> None:
    threads_.use_threads(threads if threads is not None else threads_.budget())

# -- shared options: declared once in cli_options, typed by the config ---------------------------
PIPELINE = ("out", "config", "fps", "all_frames", "max_size", "max_frames", "source_fps", "force")
DETECT = ("keypoints", "person", "people", "detect_mode")
SFM = ("colmap_model", "scene_mesh", "intrinsics", "matcher", "dense", "trajectory", "trajectory_offset")
FIT = ("body", "body_model_path", "method", "partner_height", "wearer_height")
ConfigOpt = cli_options.parameter("config").default
VerboseOpt = cli_options.parameter("verbose").default


def _setup_logging(verbose: bool) -> None:
    """Warnings on the terminal (every step with --verbose); RUN/run.log gets every step anyway."""
    logging.basicConfig(level=logging.INFO if verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    for h in logging.getLogger().handlers:
        h.setLevel(logging.INFO if verbose else logging.WARNING)


_RUN_DIR: Path | None = None  # the run folder of this command, for run.log and crash reports


def _open_run(root: Path):
    """The run folder, with this command's log lines also going to RUN/run.log."""
    global _RUN_DIR
    from .workspace import Workspace

    ws = Workspace(root)
    _RUN_DIR = ws.root
    ws.log_to_file()
    return ws


def _run_pipeline(source: Path, until: str, out: Optional[Path] = None, config: Optional[Path] = None,
                  force: list[str] = (), keypoints: Optional[str] = None, colmap_model: Optional[Path] = None,
                  scene_mesh: Optional[Path] = None, source_fps: Optional[float] = None,
                  trajectory: Optional[Path] = None, **overrides) -> None:
    from .stages import Inputs, run_stages

    check_source_fps(source_fps)
    if trajectory is not None and not trajectory.is_file():
        raise InputError(f"--trajectory {trajectory}: no such file")
    if out is None and source.is_dir() and (source / "run.json").exists():
        ws = _open_run(source)  # an existing run folder: run again with its saved inputs
        if ws.saved_inputs is None:
            raise InputError(f"{source / 'run.json'}: no saved inputs; run 'egomocap run VIDEO --out DIR'")
        inputs = Inputs.from_dict(ws.saved_inputs)
        cfg = build_config(config, base=ws.saved_config, **overrides)
    else:
        if out is None:
            raise InputError(f"{source}: give --out DIR for the run folder")
        from .io.video import probe

        probe(source)  # fail on a bad video, and on bad options, before anything is written
        cfg = build_config(config, **overrides)
        ws = _open_run(out)
        inputs = Inputs(video=source, keypoints=keypoints, colmap_model=colmap_model,
                        scene_mesh=scene_mesh, source_fps=source_fps, trajectory=trajectory)
    for name, value in (("keypoints", keypoints), ("colmap_model", colmap_model), ("scene_mesh", scene_mesh),
                        ("trajectory", trajectory)):
        if value is not None:
            setattr(inputs, name, value)
    with ws.locked():
        report = run_stages(ws, cfg, inputs, force=tuple(force), until=until)
    for stage, r in report.items():
        wall = r.get("wall_s")
        typer.echo(f"{stage:8s} {r['status']:8s} {'' if wall is None else f'{wall:7.1f} s'}")
    fit_info = (report.get("fit") or {}).get("info") or {}
    if fit_info.get("world_ok") is False:
        typer.echo("world    NOT PLAUSIBLE: " + "; ".join(fit_info["world_problems"]) + f" (see {ws.root / 'report.html'})")
    elif fit_info.get("world_ok"):
        typer.echo("world    plausible (partner upright, feet on the ground, camera at a person's height)")
    typer.echo(f"run folder: {ws.root}")


@app.command()
@cli_options.with_options(*PIPELINE, *DETECT, *SFM, *FIT, "verbose")
def run(video: Path = typer.Argument(..., help="Video file (mp4/avi/mov) or folder of images."), **options) -> None:
    """Run every stage (frames, detect, sfm, fit) on VIDEO into the run folder; resumes."""
    _setup_logging(options.pop("verbose"))
    _run_pipeline(video, "fit", **options)


@app.command()
@cli_options.with_options(*PIPELINE, *DETECT, "verbose")
def detect(source: Path = typer.Argument(..., help="Video, image folder, or an existing run folder."),
           **options) -> None:
    """Detect the partner's 2D keypoints in every kept frame (writes keypoints.npz)."""
    _setup_logging(options.pop("verbose"))
    _run_pipeline(source, "detect", **options)


@app.command()
@cli_options.with_options(*PIPELINE, *SFM, "verbose")
def sfm(source: Path = typer.Argument(..., help="Video, image folder, or an existing run folder."),
        **options) -> None:
    """Recover cameras and a scene mesh with COLMAP (writes cameras.npz, scene.npz)."""
    _setup_logging(options.pop("verbose"))
    _run_pipeline(source, "sfm", **options)


@app.command()
@cli_options.with_options("config", "force", *FIT, "verbose")
def fit(run_dir: Path = typer.Argument(..., help="A run folder that has keypoints and cameras."),
        fit_dir: Optional[str] = typer.Option(None, "--fit-dir", help="Write this fit into RUN/NAME (e.g. fit_em) instead of fit/, leaving the pipeline's fit alone; for 'render --compare'."),
        **options) -> None:
    """Fit bodies to the keypoints in the scene (writes fit/bodies.npz, fit/summary.json)."""
    _setup_logging(options.pop("verbose"))
    if not (run_dir / "run.json").exists():
        raise InputError(f"{run_dir}: not a run folder (no run.json); run 'egomocap run VIDEO --out DIR' first")
    ws = _open_run(run_dir)
    config, force = options.pop("config"), options.pop("force")
    if (ws.saved_inputs or {}).get("video") and fit_dir is None:
        _run_pipeline(run_dir, "fit", config=config, force=force, **options)
        return
    with ws.locked():
        _fit_here(ws, config, fit_dir, tuple(force), **options)


def _fit_here(ws, config: Optional[Path], fit_dir: Optional[str], force: tuple[str, ...] = (), **overrides) -> None:
    """The fit stage alone on the files of a run folder (into fit/, or RUN/FIT_DIR)."""
    if fit_dir is not None:
        if "/" in fit_dir or fit_dir in ("fit", "", ".", ".."):
            raise InputError(f"--fit-dir {fit_dir}: give a new folder name inside the run, such as fit_em")
        from .fitting.stage import run_fit

        saved = ws.saved_config if (ws.saved_config or {}).get("fit") else None
        cfg = build_config(config, base=saved, **overrides)
        info = run_fit(ws, cfg.fit, out_dir=ws.root / fit_dir)
        typer.echo(f"wrote {ws.root / fit_dir}: method {cfg.fit.method}, S = {info['scale']:.4f}")
        return
    # no video behind this folder (a synthetic sequence, or keypoints and cameras brought by the
    # user): the pipeline's fit stage on the files that are there, the earlier stages "given"
    from .stages import run_stages

    cfg = build_config(config, **overrides)
    report = run_stages(ws, cfg, None, force=tuple(force), until="fit", given=("frames", "detect", "sfm"))
    r = report["fit"]
    wall = f"{r['wall_s']:7.1f} s" if r.get("wall_s") is not None else ""
    typer.echo(f"fit      {r['status']:8s} {wall}   S = {ws.stage_status('fit')['info']['scale']:.4f}")


@app.command()
def demo(out: Path = typer.Option(Path("demo_out"), "--out", "-o", help="Run folder to write."),
         verbose: bool = VerboseOpt) -> None:
    """Make a built-in synthetic sequence, run the pipeline on it and evaluate against its truth."""
    _setup_logging(verbose)
    from .demo import run_demo

    run_demo(out)


MotionsOpt = typer.Option(None, "--motions", help="A folder of BVH clips that move the partner (e.g. "
                          "../shared/data/mocap/bandai1; clips chosen by the action in their names: walk, run, "
                          "bow/bye, call/guide); default: procedural motions.")
PhotosOpt = typer.Option(None, "--scene-photos", help="A folder of photographs (.jpg, .png) whose mosaics texture the "
                         "rendered scene (e.g. ../shared/data/sfm/sacre_coeur); default: dead-leaves noise.")


def check_photos(folder: Path | None) -> None:
    """One line naming the folder where it holds no readable photographs, before anything is rendered."""
    if folder is not None:
        from .synth.photo_textures import photographs

        try:
            photographs(str(folder))
        except ValueError as e:
            raise InputError(f"--scene-photos: {e}") from None


@app.command()
def synth(out: Path = typer.Option(..., "--out", "-o", help="Folder for the sequence."),
          interaction: str = typer.Option("greeting", help="greeting, touring, jogging or throw_catch; with furniture "
                                          "(gt.npz: furniture_boxes, contact_label): sitting (on a bench), leaning "
                                          "(on a wall) or steps (walking up them)."),
          distance: float = typer.Option(2.0, help="Interpersonal distance, metres."),
          frames: int = typer.Option(60, help="Number of frames."),
          scene_scale: float = typer.Option(0.5, help="Unknown SfM scale applied to the scene and cameras."),
          seed: int = typer.Option(0, help="Random seed (same seed, same truth)."),
          eye_height: Optional[float] = typer.Option(None, "--eye-height",
                                                     help="The wearer's eye height in metres (default: drawn from the adult population by the seed)."),
          render: bool = typer.Option(False, help="Also render RGB frames into OUT/rgb/ (textured scene, lit body)."),
          motions: Optional[Path] = MotionsOpt,
          wearer: str = typer.Option("interaction", help="The wearer's head motion: interaction (the interaction's "
                                     "own), standing, turning, sitting, walk_stop_look or orbiting (round the "
                                     "partner, any length)."),
          distractors: int = typer.Option(0, help="Other people in the renders: walkers crossing in front of and "
                                          "behind the partner, bystanders (people.npz: each one's silhouette)."),
          companions: int = typer.Option(0, help="Other people beside the partner, seen by the same cameras, with "
                                         "keypoints of their own (keypoints_<id>.npz: fit everyone with --people; "
                                         "gt.npz: companion_*)."),
          fingers: bool = typer.Option(False, help="The partner's fingers move (waving, pointing, grasping, fists, "
                                       "counting; gt.npz: hand_pose), and keypoints.npz has hand points "
                                       "(mediapipe33+hands) for the fit's fingers."),
          face: bool = typer.Option(False, help="keypoints.npz has the partner's face landmarks (where the face is "
                                    "turned towards the camera; gt.npz: face_cam) for the fit's face."),
          camera_effects: bool = typer.Option(False, help="With --render: the frames as a headset's camera records "
                                              "them (motion blur of head turns, a wide lens's barrel distortion, "
                                              "exposure drift, sensor noise, JPEG; gt.npz: dist)."),
          scene_photos: Optional[Path] = PhotosOpt,
          verbose: bool = VerboseOpt) -> None:
    """Generate a synthetic egocentric sequence with 3D ground truth (gt.npz)."""
    _setup_logging(verbose)
    from .synth.run_folder import write_synthetic_run
    from .synth.sequence import SynthSpec

    try:
        if eye_height is not None:
            check_height(eye_height, "--eye-height")
        if scene_photos is not None and not render:
            raise ValueError("--scene-photos: only with --render (the keypoint-level files have no scene to texture)")
        check_photos(scene_photos)
        spec = SynthSpec(interaction=interaction, distance=distance, frames=frames, scene_scale=scene_scale, seed=seed,
                         eye_height=eye_height, motions=None if motions is None else str(motions), wearer=wearer,
                         distractors=distractors, companions=companions, fingers=fingers, face=face,
                         camera_effects=camera_effects,
                         scene_photos=None if scene_photos is None else str(scene_photos),
                         **({"joint_set": "mediapipe33+hands"} if fingers else {}))
        if distractors < 0 or companions < 0:
            raise ValueError(f"--distractors and --companions must be 0 or more, got {distractors} and {companions}")
        ws, seq = write_synthetic_run(out, spec, render=render)
    except ValueError as e:
        raise InputError(str(e)) from None
    typer.echo(f"wrote {ws.root}: keypoints.npz, cameras.npz, scene.npz, gt.npz{', rgb/' if render else ''} "
               f"({frames} frames, {seq.keypoints.partial.mean():.0%} partial; partner {float(seq.gt['stature']):.2f} m, "
               f"wearer's eye at {float(seq.gt['wearer_eye_height']):.2f} m; partner's motion: "
               f"{seq.gt['motion_source']})")


@app.command()
def bench(out: Path = typer.Option(..., "--out", "-o", help="Folder for bench.json and bench.md (and, at the "
                                   "pipeline level, the rendered sequences and their runs)."),
          level: str = typer.Option("pipeline", help="pipeline: render, detect, pose the cameras and fit "
                                    "(the benchmark); keypoints: the four methods on synthetic keypoints and "
                                    "cameras (fast, for the optimiser)."),
          quick: bool = typer.Option(False, help="The small suite used in CI."),
          config: Path | None = typer.Option(None, "--config", "-c",
                                             help="A run config: every stage's settings at the pipeline level "
                                             "(every rendered frame is kept and COLMAP runs on one thread "
                                             "whatever it says), the fit section at the keypoint level."),
          motions: Optional[Path] = MotionsOpt,
          jobs: int = typer.Option(1, min=1, help="Pipeline level: sequences run at once, each in its own "
                                   "process with an equal share of the cores."),
          starts: int = typer.Option(1, min=1, help="Keypoint level: fits per sequence, each from a start moved "
                                     "by a micrometre; the table is their mean, with their spread beneath "
                                     "(the fit is chaotic in its start)."),
          dense: Optional[str] = typer.Option(None, help="Pipeline level: the scene mesh, as sfm.dense (cpu, colmap "
                                              "or none: the ground's height field), to measure one against "
                                              "another; default the config's (cpu)."),
          camera_effects: bool = typer.Option(False, help="Pipeline level: the suite rendered through a headset's "
                                              "camera (motion blur of head turns, a barrel lens, exposure drift, "
                                              "sensor noise, JPEG)."),
          scene_photos: Optional[Path] = PhotosOpt,
          verbose: bool = VerboseOpt) -> None:
    """Score the method on the seeded synthetic suite and print the metrics table."""
    _setup_logging(verbose)
    if motions is not None and not Path(motions).is_dir():
        raise InputError(f"{motions}: not a folder of BVH clips")
    if level != "pipeline" and camera_effects:
        raise InputError("--camera-effects: only at the pipeline level (the keypoint level renders no frames)")
    if level != "pipeline" and scene_photos is not None:
        raise InputError("--scene-photos: only at the pipeline level (the keypoint level renders no frames)")
    check_photos(scene_photos)
    if level == "pipeline" and starts != 1:
        raise InputError(f"--starts {starts}: only with --level keypoints (the pipeline level fits each rendered run once)")
    if level == "pipeline":
        from .config import validate
        from .synth.pipeline_bench import markdown, run_pipeline_bench

        cfg = RunConfig.load(config) if config is not None else RunConfig()
        if dense is not None:
            cfg.sfm.dense = dense
        validate(cfg, flags={"sfm.dense": "--dense"} if dense is not None else {})
        result = run_pipeline_bench(out, quick=quick, motions=motions, jobs=jobs, log=typer.echo, cfg=cfg,
                                    camera_effects=camera_effects, scene_photos=scene_photos)
        typer.echo(markdown(result))
    elif level == "keypoints":
        from .synth.bench import run_bench, spread_markdown, table_markdown

        fit_cfg = RunConfig.load(config).fit if config is not None else None
        result = run_bench(out, quick=quick, log=typer.echo, fit_cfg=fit_cfg, motions=motions, starts=starts)
        typer.echo(table_markdown(result["rows"]) + (spread_markdown(result["spread"], starts) if starts > 1 else ""))
    else:
        raise InputError(f"--level {level}: expected pipeline or keypoints")
    typer.echo(f"wrote {out / 'bench.json'} and {out / 'bench.md'} ({result['wall_s']:.0f} s)")


@app.command("train-prior")
def train_prior_cmd(mocap_dir: Path = typer.Argument(..., help="A folder of BVH clips."),
                    out: Path = typer.Option(Path("pose_prior.npz"), "--out", "-o", help="Prior file to write."),
                    components: int = typer.Option(8, help="Gaussians in the mixture."),
                    fps: float = typer.Option(10.0, help="Retarget the clips at this frame rate (the motion "
                                              "prior's: the runs it weighs must have it)."),
                    motion_out: Optional[Path] = typer.Option(
                        None, "--motion-out", help="Also write a motion prior learned from the same clips "
                        "(use: fit.motion_prior_file)."),
                    verbose: bool = VerboseOpt) -> None:
    """Retarget BVH mocap onto the body and fit a Gaussian-mixture pose prior (use: fit.pose_prior_file)."""
    _setup_logging(verbose)
    import torch

    from .body.anny_body import AnnyBody
    from .body.gmm_prior import train_prior

    info = train_prior(AnnyBody(torch.float32), mocap_dir, out, components, fps, log=typer.echo,
                       motion_out=motion_out)
    typer.echo(f"wrote {out}: {info['components']} components from {info['poses']} poses of {len(info['clips'])} clips")
    if motion_out is not None:
        typer.echo(f"wrote {motion_out}: a motion prior at {fps:g} fps from {info['motion_triples']} frame triples")


@app.command("eval")
def eval_(run_dir: Path = typer.Argument(..., help="A run folder with fit/bodies.npz."),
          gt: Path = typer.Option(..., "--gt", help="Ground-truth gt.npz of a synthetic sequence."),
          verbose: bool = VerboseOpt) -> None:
    """Evaluate a fit against ground truth: PJE-P/U, smoothness, MPJPE, PA-MPJPE, W-MPJPE, scale."""
    _setup_logging(verbose)
    from .eval.evaluate import evaluate_run

    m = evaluate_run(run_dir, gt)
    for k, v in m.items():
        typer.echo(f"{k:20s} {v:10.3f}")


@app.command()
def render(run_dir: Path = typer.Argument(..., help="A run folder with fit/bodies.npz."),
           compare: list[str] = typer.Option([], "--compare", help="Another fit folder of this run (e.g. fit_em, from 'egomocap fit RUN --method em --fit-dir fit_em') to render side by side with fit/; repeatable."),
           verbose: bool = VerboseOpt) -> None:
    """Render the overlay video and the world views (chase, top) of a fitted run into RUN/render/."""
    _setup_logging(verbose)
    from .viz.run_render import render_run

    from .viz.report import write_report

    info = render_run(run_dir, compare=compare)
    write_report(run_dir)
    typer.echo(f"wrote {run_dir / 'render'}: {', '.join(info['files'])}; and {run_dir / 'report.html'}")


@app.command()
def report(run_dir: Path = typer.Argument(..., help="A run folder."), verbose: bool = VerboseOpt) -> None:
    """Write RUN/report.html and RUN/report.md: timings, detection, registration, S, losses, metrics, pictures."""
    _setup_logging(verbose)
    from .viz.report import write_report

    write_report(run_dir)
    typer.echo(f"wrote {run_dir / 'report.html'} and {run_dir / 'report.md'}")


@app.command()
def export(run_dir: Path = typer.Argument(..., help="A run folder with fit/bodies.npz."),
           obj: bool = typer.Option(False, "--obj", help="Also write one OBJ per frame."),
           verbose: bool = VerboseOpt) -> None:
    """Export the fitted motion (metric world): animated GLB over the scene, scene PLY, params npz."""
    _setup_logging(verbose)
    from .export.run_export import export_run

    info = export_run(run_dir, obj=obj)
    typer.echo(f"wrote {run_dir / 'export'}: {', '.join(info['files'])}")


EXIT_OK, EXIT_BUG, EXIT_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130


@app.command()
def batch(inputs: list[str] = typer.Argument(..., help="Videos, folders of videos, globs, or manifests (CSV or YAML, one row per clip with its own options)."),
          out: Path = typer.Option(..., "--out", "-o", help="Folder for the run folders (OUT/<clip>/), batch.csv and batch.html."),
          config: Optional[Path] = typer.Option(None, "--config", "-c", help="Config for every clip (a manifest row's own config replaces it)."),
          jobs: Optional[int] = typer.Option(None, "--jobs", "-j", help="Clips at once (default: cores / cpus-per-clip)."),
          cpus_per_clip: Optional[int] = typer.Option(None, "--cpus-per-clip", help="CPUs, and so threads, of each clip (default: cores / jobs, at least 1)."),
          memory_per_clip: Optional[float] = typer.Option(None, "--memory-per-clip", help="GiB reserved for each clip on Ray (default: none reserved)."),
          address: Optional[str] = typer.Option(None, "--address", help="Join a Ray cluster: auto, or ray://HOST:PORT (default: start Ray on this machine)."),
          retry_failed: bool = typer.Option(False, "--retry-failed", help="Run again the clips that failed on bad input (they are kept as failed otherwise)."),
          verbose: bool = VerboseOpt) -> None:
    """Run many clips, each into its own run folder, on local Ray or a cluster; resumable."""
    _setup_logging(verbose)
    from .batch.clips import collect
    from .batch.runner import Plan, run_batch
    from .batch.summary import table

    clips = collect(inputs)
    if config is not None:
        if not config.is_file():
            raise InputError(f"--config {config}: no such file")
        for c in clips:
            c.options.setdefault("config", str(config))
    p = Plan(jobs, cpus_per_clip, address, memory_per_clip, retry_failed)
    rows = run_batch(clips, out, p, echo=typer.echo)
    typer.echo(table(rows))
    typer.echo(f"wrote {out / 'batch.csv'} and {out / 'batch.html'}")
    if any(r["status"] != "done" for r in rows):
        raise typer.Exit(EXIT_INPUT)


def _click_exceptions():
    """typer's own click (typer >= 0.16 vendors it as ``typer._click``), else click."""
    try:
        from typer._click import exceptions
    except ImportError:  # older typer depends on click
        from click import exceptions
    return exceptions


def main(argv: list[str] | None = None) -> int:
    """Exit codes: 0 done, 2 bad input or usage (one line), 130 interrupted, 1 a bug (the
    traceback goes to RUN/run.log, or a file in the temporary folder, and one line says where)."""
    global _RUN_DIR
    _RUN_DIR = None
    exc = _click_exceptions()
    from .progress import catch_interrupts

    catch_interrupts()
    try:
        rv = app(args=argv, standalone_mode=False)
    except EgomocapError as e:
        typer.echo(f"egomocap: error: {e}", err=True)
        return EXIT_INPUT
    except KeyboardInterrupt:
        return _interrupted()
    except SystemExit as e:  # typer's own exits (--help)
        return int(e.code or 0)
    except exc.ClickException as e:  # usage errors: click's one-line message
        if isinstance(e, exc.UsageError):
            typer.echo(f"egomocap: usage error: {e.format_message()} (see 'egomocap {_command(argv)}--help')", err=True)
        else:
            e.show()
        return EXIT_INPUT if isinstance(e, exc.UsageError) else e.exit_code
    except Exception as e:  # noqa: BLE001 - a bug: one line here, the traceback in a file
        import traceback

        import typer as _t

        from . import progress

        # a Ctrl-C inside a C extension's import comes out as that import's ImportError
        if isinstance(e, _t.Abort) or progress.interrupted():
            return _interrupted()
        from .workspace import write_crash_log

        where = write_crash_log(_RUN_DIR, traceback.format_exc())
        typer.echo(f"egomocap: internal error: {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
                   f" (a bug; the traceback is in {where})", err=True)
        return EXIT_BUG
    if rv == EXIT_INTERRUPTED:  # typer turns Ctrl-C into Exit(130)
        return _interrupted()
    return int(rv) if isinstance(rv, int) else EXIT_OK


def _command(argv) -> str:
    args = sys.argv[1:] if argv is None else argv
    return f"{args[0]} " if args and not args[0].startswith("-") else ""


def _interrupted() -> int:
    where = f"; re-run the same command to resume from {_RUN_DIR}" if _RUN_DIR else ""
    typer.echo(f"egomocap: interrupted{where}", err=True)
    return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
