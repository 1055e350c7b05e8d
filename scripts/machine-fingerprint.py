#!/usr/bin/env python3
"""What decides a softmanip build's bits on this machine, as one tab-separated line.

  scripts/machine-fingerprint.py BINARY      id, vendor, model, SIMD features, MKL's banner

PPO, gSDE and the simulator pick their SIMD kernels from the CPU's features (matrixmultiply's
sgemm, the spring terms); the six methods with a bonus also run MKL, which picks its kernels by
vendor and features (Zen kernels on AMD, AVX-512 ones on Intel parts that have it). Two machines
with the same id take the same code paths; the id is a hash of everything else on the line.
"""
import hashlib
import os
import re
import subprocess
import sys
import tempfile

FEATURES = ["sse4_2", "avx", "avx2", "fma", "avx512f", "avx512dq", "avx512bw", "avx512vl",
            "avx512_vnni", "avx512_bf16", "avx512_fp16", "avx_vnni", "amx_tile"]


def cpuinfo():
    fields = {}
    for line in open("/proc/cpuinfo"):
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    return fields


def mkl_banner(binary):
    """MKL's first verbose line: its version and the processor family it dispatches for."""
    with tempfile.TemporaryDirectory() as out:
        run = subprocess.run(
            [binary, "train", "--task", "Pusher-v0", "--body", "pusher_bot", "--method", "rnd",
             "--steps", "2048", "--out", f"{out}/run", "--quiet"],
            env={**os.environ, "MKL_VERBOSE": "1"}, capture_output=True, text=True,
            check=True)
    for line in (run.stdout + run.stderr).splitlines():
        if line.startswith("MKL_VERBOSE oneMKL") or line.startswith("MKL_VERBOSE Intel(R) MKL"):
            # The clock it prints varies between machines of one kind and picks no kernel.
            return re.sub(r" [0-9.]+GHz", "", line.removeprefix("MKL_VERBOSE ").strip())
    return "no MKL banner"


def main():
    info = cpuinfo()
    flags = set(info.get("flags", "").split())
    simd = " ".join(f for f in FEATURES if f in flags)
    fields = [info.get("vendor_id", "?"), info.get("model name", "?"), simd,
              mkl_banner(sys.argv[1])]
    ident = hashlib.sha256("\t".join(fields).encode()).hexdigest()[:10]
    print("\t".join([ident] + fields))


if __name__ == "__main__":
    main()
