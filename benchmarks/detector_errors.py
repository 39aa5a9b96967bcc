"""MediaPipe's errors on rendered frames against their truth: the numbers behind the
keypoint-level detector model of ``egomocap.synth.sequence.SynthSpec``.

    egomocap bench --out DIR                  # renders, detects, fits (slow)
    python benchmarks/detector_errors.py DIR  # reads DIR/render/*/gt.npz and DIR/runs/*/keypoints.npz

Core joints (neck, shoulders, elbows, wrists, hips, knees, ankles) in BODY_25, detections at
confidence > 0.3, split by partial and untruncated frames. Prints one table.
"""
import argparse
from pathlib import Path

import numpy as np

from egomocap.body import joint_sets
from egomocap.keypoints.convert import to_body25

CORE = ["Neck", "RShoulder", "RElbow", "RWrist", "LShoulder", "LElbow", "LWrist", "MidHip", "RHip", "RKnee",
        "RAnkle", "LHip", "LKnee", "LAnkle"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("root", type=Path)
    args = ap.parse_args()
    names = joint_sets.names("body25")
    core = [names.index(n) for n in CORE]
    err = {True: [], False: []}
    frames = {True: [0, 0], False: [0, 0]}
    conf_good, conf_bad, out_conf, hall = [], [], [], []
    lost_runs = []
    for syn in sorted((args.root / "render").glob("*")):
        run = args.root / "runs" / syn.name
        if not (run / "keypoints.npz").exists():
            continue
        g = np.load(syn / "gt.npz")
        k = np.load(run / "keypoints.npz", allow_pickle=True)
        js = str(k["joint_set"])
        det = to_body25(k["xyc"][:, :33], "mediapipe33") if js.startswith("mediapipe33") else to_body25(k["xyc"], js)
        gt, part = g["keypoints_2d"], g["partial"].astype(bool)
        W, H = [int(x) for x in k["image_size"]]
        found = (det[:, core, 2] > 0.3).any(1)
        run_len = 0
        for t in range(len(gt)):
            vis = gt[t, :, 2] > 0
            if vis[core].any():
                frames[bool(part[t])][0] += 1
                frames[bool(part[t])][1] += int(found[t])
            run_len = 0 if found[t] else run_len + 1
            if run_len and (t == len(gt) - 1 or found[t + 1]):
                lost_runs.append(run_len)
            if not found[t]:
                continue
            for j in core:
                c = det[t, j, 2]
                if vis[j] and c > 0.3:
                    e = float(np.linalg.norm(det[t, j, :2] - gt[t, j, :2]))
                    err[bool(part[t])].append(e)
                    (conf_bad if e > 30 else conf_good).append(c)
                elif not vis[j]:
                    out_conf.append(c)
                    if c > 0.3:
                        x, y = det[t, j, :2]
                        hall.append((np.linalg.norm(det[t, j, :2] - gt[t, j, :2]), 0 <= x < W and 0 <= y < H, c))
    print("| frames | with a visible core joint | person found | joint err median px | p90 px | > 30 px | > 80 px |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for p in (False, True):
        e = np.array(err[p]) if err[p] else np.full(1, np.nan)
        n, f = frames[p]
        print(f"| {'partial' if p else 'untruncated'} | {n} | {f / max(n, 1):.2f} | {np.median(e):.1f} | "
              f"{np.percentile(e, 90):.1f} | {(e > 30).mean():.3f} | {(e > 80).mean():.3f} |")
    print(f"confidence of joints within 30 px: median {np.median(conf_good):.2f}; beyond 30 px: {np.median(conf_bad):.2f}")
    oc = np.array(out_conf)
    print(f"out-of-view core joints: {len(oc)}, reported at confidence > 0.3: {(oc > 0.3).mean():.2f}")
    if hall:
        h = np.array(hall)
        print(f"  those: inside the image {h[:, 1].mean():.2f}, error to the true (outside) point median "
              f"{np.median(h[:, 0]):.0f} px, confidence median {np.median(h[:, 2]):.2f}")
    print(f"runs of frames with the person lost: {lost_runs}")


if __name__ == "__main__":
    main()
