"""Wall time of fitting a synthetic sequence: the batched full method against the per-frame
``em`` loop as SMPLify-X runs it (one frame after another).

    python benchmarks/fit_speed.py [--frames 300] [--loop-frames 10] [--only-hands-face]

Then the full method on the same motion in MediaPipe's joint set with hands, the fingers moving,
fitted with the fingers straight (``fit.fingers: false``) and with them fitted: the fingers'
share of the fit's time. And on a greeting (the partner faces the wearer) with hands and face
landmarks: the body alone (``fit.fingers`` and ``fit.face`` false), the fingers, the fingers and
the face (issue 20's target: hands and face at most 1.5x the body alone).

The per-frame loop is timed on ``--loop-frames`` frames and extrapolated to ``--frames``
(running it on all 300 would take the better part of an hour here). Prints one table.

The hands-and-face ratio is read from per-iteration costs measured interleaved: each stage's
iterations of the body alone and of the fingers and face, a few at a time in turn, the median of
each times the stage's iterations. This machine's speed drifts by up to 2x over minutes, and
three whole fits one after another gave the same code's ratio anywhere from 1.1x to 2.1x; the
whole fits' walls are printed beside it, not used for the ratio.
"""
import argparse
import statistics
import time

import torch

from egomocap.body.anny_body import AnnyBody
from egomocap.config import FitConfig
from egomocap.fitting.optimise import Fitter
from egomocap.synth.sequence import SynthSpec, make_sequence
from egomocap.types import CameraTrack, Keypoints2D


def _slice(seq, i, j):
    k, c = seq.keypoints, seq.cameras
    kp = Keypoints2D(xyc=k.xyc[i:j], joint_set=k.joint_set, frame_indices=k.frame_indices[i:j],
                     image_size=k.image_size, partial=k.partial[i:j])
    cam = CameraTrack(world_from_cam=c.world_from_cam[i:j], K=c.K, registered=c.registered[i:j],
                      frame_indices=c.frame_indices[i:j], image_size=c.image_size)
    return kp, cam


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--loop-frames", type=int, default=10)
    ap.add_argument("--only-hands-face", action="store_true", help="only the greeting's hands-and-face rows")
    args = ap.parse_args()
    body = AnnyBody(torch.float32)
    rows = []
    ratios = []
    face = make_sequence(SynthSpec(interaction="greeting", distance=2.0, frames=args.frames, seed=1,
                                   joint_set="mediapipe33+hands", fingers=True, face=True), body)
    for fingers, with_face in ((False, False), (True, False), (True, True)):
        t0 = time.perf_counter()
        Fitter(body, face.keypoints, face.cameras, face.scene, FitConfig(fingers=fingers, face=with_face)).run()
        rows.append((f"full, greeting, mediapipe33+hands and face, {'fingers' if fingers else 'body only'}"
                     f"{' and face' if with_face else ''}, {args.frames} frames", time.perf_counter() - t0))
    ratios += [f"greeting, whole fits one after another: fingers / body only {rows[1][1] / rows[0][1]:.2f}x, "
               f"fingers and face / body only {rows[2][1] / rows[0][1]:.2f}x (the machine's drift is in these)"]
    ratios += interleaved_ratio(body, face)
    if args.only_hands_face:
        _print(rows, ratios)
        return
    seq = make_sequence(SynthSpec(interaction="touring", frames=args.frames, seed=1), body)
    for method in ("em", "full"):
        t0 = time.perf_counter()
        Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(method=method)).run()
        rows.append((f"{method}, batched, {args.frames} frames", time.perf_counter() - t0))
    t0 = time.perf_counter()
    for i in range(args.loop_frames):
        kp, cam = _slice(seq, i, i + 1)
        Fitter(body, kp, cam, seq.scene, FitConfig(method="em")).run()
    loop = (time.perf_counter() - t0) / args.loop_frames * args.frames
    rows.append((f"em, per-frame loop, {args.frames} frames (extrapolated)", loop))
    em = rows[-3][1]
    hands = make_sequence(SynthSpec(interaction="touring", frames=args.frames, seed=1, joint_set="mediapipe33+hands",
                                    fingers=True), body)
    for fingers in (False, True):
        t0 = time.perf_counter()
        Fitter(body, hands.keypoints, hands.cameras, hands.scene, FitConfig(fingers=fingers)).run()
        rows.append((f"full, mediapipe33+hands, fingers {'fitted' if fingers else 'straight'}, {args.frames} frames",
                     time.perf_counter() - t0))
    ratios += [f"per-frame em loop / batched em: {loop / em:.1f}x",
               f"fingers fitted / straight: {rows[-1][1] / rows[-2][1]:.2f}x"]
    _print(rows, ratios)


def interleaved_ratio(body, seq, rounds: int = 6, per_round: int = 4) -> list[str]:
    """The fingers-and-face fit's time over the body alone's from per-iteration costs measured in
    turn (see the module's docstring): one line per stage, then the ratio."""
    from egomocap.fitting.optimise import before_stage_together

    fits = {"body only": Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(fingers=False, face=False)),
            "fingers and face": Fitter(body, seq.keypoints, seq.cameras, seq.scene, FitConfig(fingers=True, face=True))}
    stages = {n: f.stages() for n, f in fits.items()}
    total = dict.fromkeys(fits, 0.0)
    lines = []
    for i in range(max(len(s) for s in stages.values())):
        todo = [(n, stages[n][i]) for n in fits if i < len(stages[n])]
        opts = {}
        for n, st in todo:  # the stage's start as the fit reaches it (shape shared, S chosen), small steps
            f = fits[n]
            before_stage_together([f], st)
            names = f.trainable(st)
            for k, t in f.v.items():
                f.v[k] = t.detach().requires_grad_(k in names)
            opts[n] = torch.optim.Adam([f.v[k] for k in names], lr=1e-4)
        cost = {n: [] for n, _ in todo}
        # the iteration of run_stage_together without its outlier passes and snapshots: in rounds
        # of four iterations those would run every round, not three and thirty times a stage
        for _ in range(rounds):
            for n, st in todo:
                f, t0 = fits[n], time.perf_counter()
                for it in range(per_round):
                    f.prepare_iteration(st, it + 1)
                    opts[n].zero_grad()
                    f.energy(st)[0].backward()
                    opts[n].step()
                cost[n].append((time.perf_counter() - t0) / per_round)
        for n, st in todo:
            total[n] += statistics.median(cost[n]) * st.iterations
        lines.append(f"stage {todo[-1][1].name}: " + ", ".join(
            f"{n} {1000 * statistics.median(cost[n]):.1f} ms x {st.iterations}" for n, st in todo))
    ratio = total["fingers and face"] / total["body only"]
    return lines + [f"greeting, per-iteration costs measured in turn: body only {total['body only']:.1f} s, fingers "
                    f"and face {total['fingers and face']:.1f} s: {ratio:.2f}x (target: at most 1.5x)"]


def _print(rows, ratios):
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print("| run | wall s |")
    print("|---|---:|")
    for name, s in rows:
        print(f"| {name} | {s:.1f} |")
    for r in ratios:
        print(r)


if __name__ == "__main__":
    main()
