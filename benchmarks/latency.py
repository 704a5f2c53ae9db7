"""Prediction latency of the registered model: one grasp in-process and over HTTP.

    .venv/bin/python benchmarks/latency.py          # models:/tactilegcn-stability@champion
    .venv/bin/python benchmarks/latency.py --model runs:/<id>/model --requests 2000 --skip-http

In-process: ``mlflow.pyfunc.load_model(URI).predict(one_row_frame)`` (the pyfunc wrapper and our
input validation included, and MLflow's per-column check for a model logged with an input
schema, as the champion of LATENCY.md was); the registered model's Python
object, ``load_model(URI).unwrap_python_model().predict_readings(row)`` with the grasp as a dict
of its 72 named columns (the fast path: our validation, no pandas, no pyfunc wrapper); and
the bare :class:`tactilegcn.tracking.serving.Predictor` on a [1, 24, 3] array (the network and
scaling alone). A per-session model gets the session's calibration (``session_mean`` /
``session_std`` of the whole ``--csv`` file) as params on every path. Over HTTP:
``mlflow models serve --env-manager local`` on 127.0.0.1, one grasp per ``POST /invocations``
(JSON ``dataframe_split``) on one kept-alive connection. Each: warm-up, then ``--requests``
timed calls; p50 / p99 / mean. Prints a table and, as the last line, one JSON object
(``inprocess_p50_us``, ``inprocess_p99_us``, ``python_p50_us``, ``python_p99_us``,
``bare_p99_us``, ``http_p50_ms``, ``http_p99_ms``, ...).
The grasp is the first row of the palm_45 test file (``--csv``, which must exist).
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import platform
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np


def percentiles(seconds: list[float], scale: float) -> dict[str, float]:
    a = np.asarray(seconds) * scale
    return {
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "mean": float(a.mean()),
    }


def timed(call, n: int, warmup: int) -> list[float]:
    for _ in range(warmup):
        call()
    out = []
    for _ in range(n):
        t = time.perf_counter()
        call()
        out.append(time.perf_counter() - t)
    return out


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def http_latency(model_uri: str, body: bytes, n: int, warmup: int) -> dict[str, float]:
    bin_dir = os.path.dirname(sys.executable)
    env = {**os.environ, "PATH": bin_dir + os.pathsep + os.environ.get("PATH", "")}
    port = free_port()
    server = subprocess.Popen(
        [os.path.join(bin_dir, "mlflow"), "models", "serve", "-m", model_uri, "--env-manager",
         "local", "-h", "127.0.0.1", "-p", str(port), "-w", "1"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    headers = {"Content-Type": "application/json"}
    try:
        deadline = time.time() + 180
        while True:
            try:
                conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
                conn.request("GET", "/ping")
                if conn.getresponse().status == 200:
                    break
            except OSError:
                pass
            if time.time() > deadline or server.poll() is not None:
                raise RuntimeError("mlflow models serve did not come up")
            time.sleep(0.3)
        conn = http.client.HTTPConnection("127.0.0.1", port, timeout=10)

        def call():
            conn.request("POST", "/invocations", body=body, headers=headers)
            resp = conn.getresponse()
            payload = resp.read()
            if resp.status != 200:
                raise RuntimeError(f"HTTP {resp.status}: {payload[:200]!r}")

        return percentiles(timed(call, n, warmup), 1e3)
    finally:
        server.terminate()
        server.wait(timeout=30)


def main() -> None:
    import mlflow
    import pandas as pd
    import torch

    from tactilegcn.tracking.serving import (
        COLUMNS,
        Predictor,
        calibration_from_params,
        calibration_params,
        readings_from_frame,
    )

    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", default="models:/tactilegcn-stability@champion")
    p.add_argument("--csv", default="data/raw/bts3v2_palm_45_test.csv")
    p.add_argument("--requests", type=int, default=1000)
    p.add_argument("--warmup", type=int, default=100)
    p.add_argument("--threads", type=int, default=1, help="torch threads in-process (1)")
    p.add_argument("--skip-http", action="store_true")
    args = p.parse_args()

    torch.set_num_threads(args.threads)
    if not Path(args.csv).is_file():
        sys.exit(f"latency: {args.csv} not found (run `dvc repro download` first)")
    session = pd.read_csv(args.csv)
    row = session.head(1)[list(COLUMNS)].astype("int64")
    named = {c: int(row[c].iloc[0]) for c in COLUMNS}
    params = calibration_params(readings_from_frame(session), args.csv)
    model = mlflow.pyfunc.load_model(args.model)
    python_model = model.unwrap_python_model()
    want = float(model.predict(row, params=params)["p_slip"].iloc[0])
    got = float(python_model.predict_readings(named, params)[0])
    if got != want:  # the fast path must answer what the pyfunc answers, bit for bit
        sys.exit(f"latency: predict_readings gave {got!r}, pyfunc predict {want!r}")
    inproc = percentiles(
        timed(lambda: model.predict(row, params=params), args.requests, args.warmup), 1e6
    )
    python_t = percentiles(
        timed(lambda: python_model.predict_readings(named, params), args.requests, args.warmup),
        1e6,
    )
    bundle = next(Path(mlflow.artifacts.download_artifacts(args.model)).rglob("*.pt"))
    bare = Predictor.load(bundle)
    readings = readings_from_frame(row)
    calibration = calibration_from_params(params)
    bare_t = percentiles(
        timed(lambda: bare.p_slip(readings, calibration), args.requests, args.warmup), 1e6
    )
    result = {
        "model": args.model,
        "requests": args.requests,
        "threads": args.threads,
        "inprocess_p50_us": inproc["p50"],
        "inprocess_p99_us": inproc["p99"],
        "inprocess_mean_us": inproc["mean"],
        "python_p50_us": python_t["p50"],
        "python_p99_us": python_t["p99"],
        "python_mean_us": python_t["mean"],
        "bare_p50_us": bare_t["p50"],
        "bare_p99_us": bare_t["p99"],
        "http_p50_ms": None,
        "http_p99_ms": None,
        "http_mean_ms": None,
        "torch": torch.__version__,
        "mlflow": mlflow.__version__,
        "cpu": platform.processor() or platform.machine(),
        "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
    }
    if not args.skip_http:
        body = json.dumps(
            {
                "dataframe_split": {"columns": list(COLUMNS), "data": row.values.tolist()},
                "params": params,
            }
        ).encode()
        h = http_latency(args.model, body, args.requests, args.warmup)
        result.update(http_p50_ms=h["p50"], http_p99_ms=h["p99"], http_mean_ms=h["mean"])
    print(f"{'path':<40} {'p50':>10} {'p99':>10} {'mean':>10}")
    print(f"{'pyfunc predict, one grasp (us)':<40} {inproc['p50']:>10.1f} {inproc['p99']:>10.1f} "
          f"{inproc['mean']:>10.1f}")  # fmt: skip
    print(f"{'python object predict_readings (us)':<40} {python_t['p50']:>10.1f} "
          f"{python_t['p99']:>10.1f} {python_t['mean']:>10.1f}")  # fmt: skip
    print(f"{'bare network, one grasp (us)':<40} {bare_t['p50']:>10.1f} {bare_t['p99']:>10.1f} "
          f"{bare_t['mean']:>10.1f}")  # fmt: skip
    if result["http_p50_ms"] is not None:
        print(f"{'HTTP /invocations, one grasp (ms)':<40} {result['http_p50_ms']:>10.2f} "
              f"{result['http_p99_ms']:>10.2f} {result['http_mean_ms']:>10.2f}")  # fmt: skip
    print(json.dumps(result))


if __name__ == "__main__":
    main()
