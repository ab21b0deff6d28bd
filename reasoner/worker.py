"""Entry point of the sandbox worker process: `python -m reasoner.worker SOCKET` (started by `Sandbox`)."""

from __future__ import annotations

import os
import sys
from multiprocessing.connection import Client

from .sandbox import worker_main


def main() -> None:
    key = bytes.fromhex(os.environ.pop("NEUSIS_SANDBOX_KEY"))
    worker_main(Client(sys.argv[1], family="AF_UNIX", authkey=key))


if __name__ == "__main__":
    main()
