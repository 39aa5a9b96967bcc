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
"""
import argparse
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
    ratios += [f"greeting: fingers / body only: {rows[1][1] / rows[0][1]:.2f}x",
               f"greeting: fingers and face / body only: {rows[2][1] / rows[0][1]:.2f}x (target: at most 1.5x)"]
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
