"""A picture of a Rerun recording in the Rerun web viewer, taken with headless chromium.

    .venv/bin/python benchmarks/rerun_screenshot.py FILE.rrd OUT.png [--wait 90]

Serves FILE.rrd with the SDK's own viewer (`rerun FILE.rrd --serve-web`: the web viewer on port 9090, the
recording through its gRPC relay on 9876), opens the viewer's page in headless chromium (Debian's
`chromium`; WebGL through SwiftShader, the software rasterizer) and, after `--wait` seconds of real time
(the viewer's WebAssembly must load and stream the recording in), saves a 1600 x 1000 screenshot through
the DevTools protocol (the websocket client of `aiohttp`, which `pip install aiohttp` gives). Prints the
page title every few seconds while it waits.
"""

from __future__ import annotations

import argparse
import asyncio
import base64
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

VIEWER_PORT, GRPC_PORT, DEVTOOLS_PORT = 9090, 9876, 9222


async def screenshot(url: str, out: Path, wait_s: float) -> None:
    """Open `url` in headless chromium, wait `wait_s` seconds, write a PNG screenshot to `out`."""
    import aiohttp

    proc = subprocess.Popen(["chromium", "--headless=new", "--no-sandbox", "--disable-dev-shm-usage",
                             "--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist",
                             "--window-size=1600,1000", f"--remote-debugging-port={DEVTOOLS_PORT}", "about:blank"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        async with aiohttp.ClientSession() as session:
            tabs = None
            for _ in range(60):
                try:
                    async with session.get(f"http://127.0.0.1:{DEVTOOLS_PORT}/json") as r:
                        tabs = await r.json()
                        break
                except aiohttp.ClientError:
                    await asyncio.sleep(0.5)
            if tabs is None:
                raise RuntimeError("chromium's DevTools endpoint did not come up")
            page = next(t for t in tabs if t["type"] == "page")["webSocketDebuggerUrl"]
            async with session.ws_connect(page, max_msg_size=0) as ws:
                calls = 0

                async def call(method: str, **params: object) -> dict:
                    nonlocal calls
                    calls += 1
                    await ws.send_json({"id": calls, "method": method, "params": params})
                    while True:
                        msg = json.loads((await ws.receive()).data)
                        if msg.get("id") == calls:
                            return msg

                await call("Page.enable")
                await call("Page.navigate", url=url)
                t0 = time.time()
                while time.time() - t0 < wait_s:
                    await asyncio.sleep(5)
                    r = await call("Runtime.evaluate", expression="document.title")
                    print(f"{time.time() - t0:.0f} s: {r['result']['result'].get('value', '')!r}", flush=True)
                shot = await call("Page.captureScreenshot", format="png")
                out.write_bytes(base64.b64decode(shot["result"]["data"]))
    finally:
        proc.terminate()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("recording", type=Path)
    p.add_argument("out", type=Path)
    p.add_argument("--wait", type=float, default=90.0, help="seconds to let the viewer load (default 90)")
    a = p.parse_args(argv)
    rerun = shutil.which("rerun", path=str(Path(sys.executable).parent)) or shutil.which("rerun")
    if rerun is None or shutil.which("chromium") is None:
        print("rerun_screenshot: needs the `rerun` CLI (the rerun extra) and Debian's chromium", file=sys.stderr)
        return 2
    server = subprocess.Popen([rerun, str(a.recording), "--serve-web", "--web-viewer-port", str(VIEWER_PORT),
                               "--port", str(GRPC_PORT)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        time.sleep(5)
        relay = quote(f"rerun+http://127.0.0.1:{GRPC_PORT}/relay", safe="")
        asyncio.run(screenshot(f"http://127.0.0.1:{VIEWER_PORT}/?url={relay}", a.out, a.wait))
    finally:
        server.terminate()
    print(f"rerun_screenshot: {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
