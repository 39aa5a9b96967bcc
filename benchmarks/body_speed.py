"""Forward+backward time of the body model: fast keypoint path against the full mesh.

    python benchmarks/body_speed.py [--body anny] [--repeats 5]

Prints one row per batch size (1, 64, 300 frames): milliseconds per forward+backward of the
body25 keypoints plus contact vertices, on each path, and the ratio.
"""
import argparse
import time

import torch

from egomocap.body.anny_body import AnnyBody


def time_path(body, B, full, repeats):
    p = body.zero_params(B)
    p.body_pose = (0.2 * torch.randn_like(p.body_pose)).requires_grad_(True)
    p.shape = torch.zeros(1, body.shape_dim, requires_grad=True)  # one shape per sequence
    p.global_orient.requires_grad_(True)
    p.transl.requires_grad_(True)
    times = []
    for i in range(repeats + 1):
        t0 = time.perf_counter()
        out = body(p, "body25", full_mesh=full)
        loss = out.keypoints.square().sum() + out.contact.square().sum()
        if full:
            loss = loss + out.vertices.square().mean()
        loss.backward()
        if i:  # the first call warms up
            times.append(time.perf_counter() - t0)
    return 1000 * sorted(times)[len(times) // 2]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    torch.manual_seed(0)
    body = AnnyBody(torch.float32)
    print(f"torch {torch.__version__}, threads {torch.get_num_threads()}")
    print("| frames | keypoint path (ms) | full mesh (ms) | speed-up |")
    print("|---:|---:|---:|---:|")
    for B in (1, 64, 300):
        fast = time_path(body, B, False, args.repeats)
        full = time_path(body, B, True, args.repeats)
        print(f"| {B} | {fast:.1f} | {full:.1f} | {full / fast:.1f}x |")


if __name__ == "__main__":
    main()
