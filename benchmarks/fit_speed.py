"""Wall time of fitting a synthetic sequence: the batched full method against the per-frame
``em`` loop as SMPLify-X runs it (one frame after another).

    python benchmarks/fit_speed.py [--frames 300] [--loop-frames 10]

Then the full method on the same motion in MediaPipe's joint set with hands, the fingers moving,
fitted with the fingers straight (``fit.fingers: false``) and with them fitted: the fingers'
share of the fit's time (issue 20's target: at most 1.5x).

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
    args = ap.parse_args()
    body = AnnyBody(torch.float32)
    seq = make_sequence(SynthSpec(interaction="touring", frames=args.frames, seed=1), body)
    rows = []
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
    hands = make_sequence(SynthSpec(interaction="touring", frames=args.frames, seed=1, joint_set="mediapipe33+hands",
                                    fingers=True), body)
    for fingers in (False, True):
        t0 = time.perf_counter()
        Fitter(body, hands.keypoints, hands.cameras, hands.scene, FitConfig(fingers=fingers)).run()
        rows.append((f"full, mediapipe33+hands, fingers {'fitted' if fingers else 'straight'}, {args.frames} frames",
                     time.perf_counter() - t0))
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads")
    print("| run | wall s |")
    print("|---|---:|")
    for name, s in rows:
        print(f"| {name} | {s:.1f} |")
    print(f"per-frame em loop / batched em: {loop / rows[0][1]:.1f}x")
    print(f"fingers fitted / straight: {rows[-1][1] / rows[-2][1]:.2f}x")


if __name__ == "__main__":
    main()
