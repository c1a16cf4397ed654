"""docs/detector_failures.jpg: where the shipped learned detector fails (models/detector.md, *Where it fails*).

    python docs/detector_failures.py TABLE1_SCENES TABLE1_TRACKS HELDOUT_SCENES

TABLE1_SCENES: a truth-noise ``python -m harborwatch.eval.table1 --out DIR`` (its ``<preset>/scenario``, seed 0);
TABLE1_TRACKS: the learned detector's Table 1 run on those scenes (``--detector model --scenarios DIR``);
HELDOUT_SCENES: ``static-1-s2`` and ``occlusion-s1`` scenario folders (``table1_tune --out``'s, or rendered
by ``harborwatch simulate``).  The track and truth ids are the ones of the 2026-12-24 runs.
"""
import sys
import cv2, numpy as np, pandas as pd
from harborwatch.detect import Detector
from harborwatch.geometry import box_corners
det = Detector(flip=False)        # the figure is of v14b without its test-time flip
def frame(path, f):
    cap = cv2.VideoCapture(path)
    for _ in range(f + 1): ok, img = cap.read()
    return img
def draw(img, box, x0, y0, S, col):
    P = box_corners(np.asarray(box, float)[None])[0] - [x0, y0]
    cv2.polylines(img, [((P + 0.5) * S).astype(np.int32)], True, col, 2, cv2.LINE_AA)
def heat(img, x0, y0, x1, y1, S):
    p, _ = det.probabilities(img); fg = np.clip(p[1] + p[2], 0, 1)[y0:y1, x0:x1]
    h = cv2.applyColorMap((fg * 255).astype(np.uint8), cv2.COLORMAP_JET)
    return cv2.resize(h, None, fx=S, fy=S, interpolation=cv2.INTER_NEAREST)
def label(img, text):
    bar = np.zeros((int(22 * img.shape[1] / 640), img.shape[1], 3), np.uint8)
    cv2.putText(bar, text, (6, int(bar.shape[0] * 0.72)), cv2.FONT_HERSHEY_SIMPLEX, 0.5 * img.shape[1] / 640, (255, 255, 255), max(1, int(img.shape[1] / 640)), cv2.LINE_AA)
    return np.vstack([bar, img])
H = 300
panels = []
# 1. Table 1 static-1: top-edge small craft (truth red, track green), frame 286
T1, R1, HO = sys.argv[1:4]
f = 286; img = frame(f"{T1}/static-1/scenario/video.mp4", f)
x0, y0, x1, y1, S = 60, 0, 130, 36, 6
tr = pd.read_csv(f"{T1}/static-1/scenario/truth/objects.csv"); g = tr[(tr.frame == f) & (tr.id == 1)].iloc[0]
tk = pd.read_csv(f"{R1}/static-1/tracks.csv"); k = tk[(tk.frame == f) & (tk.id == 10)].iloc[0]
a = cv2.resize(img[y0:y1, x0:x1], None, fx=S, fy=S, interpolation=cv2.INTER_NEAREST)
draw(a, g[["cx", "cy", "length", "beam", "angle"]], x0, y0, S, (0, 0, 255)); draw(a, k[["cx", "cy", "length", "beam", "angle"]], x0, y0, S, (0, 255, 0))
b = heat(img, x0, y0, x1, y1, S)
panels.append(label(np.hstack([a, b]), "Table 1 static-1: top-edge small craft (truth red, track green) | P(vessel)"))
# 2./3. held-out moored patrol boats missed in every frame
for sc, cx, cy, r in (("static-1-s2", 710, 562, 105), ("occlusion-s1", 1180, 560, 100)):
    img = frame(f"{HO}/{sc}/video.mp4", 75)
    x0, x1, y0, y1 = cx - r, min(1280, cx + r), cy - r, min(720, cy + r)
    S = 1.5
    a = cv2.resize(img[y0:y1, x0:x1], None, fx=S, fy=S, interpolation=cv2.INTER_NEAREST)
    tr = pd.read_csv(f"{HO}/{sc}/truth/objects.csv"); g = tr[(tr.frame == 75) & (tr.id == 1)].iloc[0]
    draw(a, g[["cx", "cy", "length", "beam", "angle"]], x0, y0, S, (0, 0, 255))
    panels.append(label(np.hstack([a, heat(img, x0, y0, x1, y1, S)]), f"held-out {sc}: moored patrol boat, missed | P(vessel)"))
def fitw(p, w): s = w / p.shape[1]; return cv2.resize(p, (w, int(p.shape[0] * s)), interpolation=cv2.INTER_AREA)
W = 640
out = np.vstack([fitw(p, W) for p in panels])
cv2.imwrite(str(__import__("pathlib").Path(__file__).with_suffix(".jpg")), out, [cv2.IMWRITE_JPEG_QUALITY, 85])
print(out.shape)
