"""Experiment: does adding hand-made colour statistics (car pixels vs a ring around them) to CarNet's pooled
features fix white/silver? Fit on training seeds A, test on training seeds B (disjoint)."""
import sys, time, json
import numpy as np, torch, cv2
from neusis.perception_train import TrainSettings, training_views, fit_probe
from tools.carnet.runtime import network_input, read_weights, CarNetRuntime
from tools.toolkit import CARNET_WEIGHTS
from mission.vocabulary import CAR_COLORS
torch.set_num_threads(1)
from pathlib import Path
from tools.toolkit import WEIGHTS_DIR
rt = CarNetRuntime(read_weights(Path(WEIGHTS_DIR) / CARNET_WEIGHTS))
model = rt.model
def srgb_to_lin(x):
    x = x / 255.0
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)
def hand(frame, m, seg):
    lin = srgb_to_lin(frame.rgb.astype(np.float32))
    car = lin[m]
    k = np.ones((9, 9), np.uint8)
    ring = cv2.dilate(m.astype(np.uint8), k, iterations=2).astype(bool) & ~m
    rr = lin[ring] if ring.any() else lin.reshape(-1, 3)
    cm, rm = car.mean(0), np.median(rr, 0)
    fm = np.median(lin.reshape(-1, 3), 0)
    br = car.mean(1)
    hi = np.percentile(br, 90)
    eps = 1e-3
    return np.concatenate([np.log(cm + eps), np.log(rm + eps), np.log(cm + eps) - np.log(rm + eps),
                           np.log(cm + eps) - np.log(fm + eps), [np.log(hi + eps), car.std(0).mean() / (cm.mean() + eps),
                           (cm.max() - cm.min()) / (cm.mean() + eps)]])
def collect(seeds, frames):
    s = TrainSettings(seeds=tuple(seeds), frames_per_seed=frames)
    F, H, Y, C = [], [], [], []
    for v in training_views(s):
        x = torch.from_numpy(network_input(v.frame))[None]
        h, w = x.shape[-2:]
        ph, pw = (-h) % 8, (-w) % 8
        x = torch.nn.functional.pad(x, (0, pw, 0, ph))
        with torch.inference_mode():
            _, f = model(x)
        f = f[0].numpy()
        fh, fw = (h + 1) // 2, (w + 1) // 2
        f = f[:, :fh, :fw]
        seg = v.frame.seg
        for oid, (typ, col) in v.cars.items():
            m = seg == oid
            if m.sum() < 20: continue
            sm = m[::2, ::2][:fh, :fw]
            if not sm.any(): continue
            F.append(f[:, sm].mean(1)); H.append(hand(v.frame, m, seg)); Y.append(CAR_COLORS.index(col)); C.append("/".join(v.condition))
    return np.array(F, np.float32), np.array(H, np.float32), np.array(Y), np.array(C)
t0 = time.time()
tr = collect(range(0, 48), 12)
te = collect(range(48, 64), 20)
print("data", time.time() - t0, len(tr[2]), len(te[2]), flush=True)
np.savez(sys.argv[1] if len(sys.argv) > 1 else "views.npz", *tr, *te)
def run(name, xtr, xte):
    mu, sd = xtr.mean(0), xtr.std(0) + 1e-6
    w, b, acc = fit_probe((xtr - mu) / sd, tr[2], 8, 400, 7)
    p = (((xte - mu) / sd) @ w.T + b).argmax(1)
    y = te[2]
    ws = np.isin(y, [5, 7])
    print(f"{name}: train {acc:.3f} test {np.mean(p == y):.3f}; white/silver views {ws.sum()}: acc {np.mean(p[ws] == y[ws]):.3f}")
    for c in sorted(set(te[3])):
        s = te[3] == c
        print(f"   {c:12s} n={s.sum():4d} acc {np.mean(p[s]==y[s]):.3f}  w/s {np.mean(p[s&ws]==y[s&ws]) if (s&ws).any() else float('nan'):.3f}")
# shipped probe on the test set for reference
z = (te[0] - rt.feature_mean) / rt.feature_std
pw = rt.probes["color"]
p = (z @ pw.weight.T + pw.bias).argmax(1); ws = np.isin(te[2], [5, 7])
print(f"shipped probe: test {np.mean(p == te[2]):.3f} white/silver {np.mean(p[ws] == te[2][ws]):.3f}")
run("pooled", tr[0], te[0])
run("hand", tr[1], te[1])
run("pooled+hand", np.hstack([tr[0], tr[1]]), np.hstack([te[0], te[1]]))
