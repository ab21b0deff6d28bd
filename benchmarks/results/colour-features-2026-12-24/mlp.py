import numpy as np, torch
torch.set_num_threads(1)
d = np.load(__import__("sys").argv[1])
Ftr, Htr, Ytr, Ctr, Fte, Hte, Yte, Cte = [d[f"arr_{i}"] for i in range(8)]
def mlp(xtr, xte, hidden=64, wd=1e-3, epochs=300, seed=0):
    torch.manual_seed(seed)
    mu, sd = xtr.mean(0), xtr.std(0) + 1e-6
    a, b = torch.tensor((xtr - mu) / sd, dtype=torch.float32), torch.tensor((xte - mu) / sd, dtype=torch.float32)
    y = torch.tensor(Ytr)
    net = torch.nn.Sequential(torch.nn.Linear(a.shape[1], hidden), torch.nn.ReLU(), torch.nn.Dropout(0.2), torch.nn.Linear(hidden, 8))
    opt = torch.optim.AdamW(net.parameters(), 3e-3, weight_decay=wd)
    for e in range(epochs):
        net.train(); opt.zero_grad(); loss = torch.nn.functional.cross_entropy(net(a), y); loss.backward(); opt.step()
    net.eval()
    with torch.no_grad(): p = net(b).argmax(1).numpy()
    ws = np.isin(Yte, [5, 7])
    cd = Cte == "clear/day"
    print(f"test {np.mean(p==Yte):.3f} w/s {np.mean(p[ws]==Yte[ws]):.3f} clear/day w/s {np.mean(p[ws&cd]==Yte[ws&cd]):.3f} (n={np.sum(ws&cd)})")
print("pooled mlp"); mlp(Ftr, Fte)
print("pooled+hand mlp"); mlp(np.hstack([Ftr, Htr]), np.hstack([Fte, Hte]))
# confusion within w/s on clear/day
