"""Child process of :class:`irmarl.ir.llm.backends.EmbeddedBackend`: llama.cpp's server on 127.0.0.1.

    python -m irmarl.ir.llm.server --model FILE.gguf [--threads 2] [--context 2048] [--port 0]

Prints one JSON line ``{"address": "http://127.0.0.1:PORT"}`` once listening, then serves until
its stdin reaches EOF (the parent closed it, or died) or it gets SIGTERM.
"""

from __future__ import annotations

import argparse
import json
import signal
import sys


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", required=True, help="GGUF file")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--context", type=int, default=2048)
    ap.add_argument("--port", type=int, default=0, help="0 = any free port")
    args = ap.parse_args(argv)
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))

    import xllamacpp as xlc

    p = xlc.CommonParams()
    p.model.path = args.model
    p.n_ctx = args.context
    p.n_parallel = 1  # one slot: consecutive requests of a batch reuse its prompt prefix
    p.cpuparams.n_threads = args.threads
    p.cpuparams_batch.n_threads = args.threads
    p.hostnames = ["127.0.0.1"]
    p.port = args.port
    p.ui = False
    server = xlc.Server(p)
    print(json.dumps({"address": server.listening_address}), flush=True)
    try:
        while sys.stdin.buffer.read(4096):
            pass
    finally:
        del server
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
