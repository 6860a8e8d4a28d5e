"""Which machine and which packages a figure came from.

Same config and seed give the same episode step for step on one installation, but another CPU
(other kernels in torch, MKL, NumPy) or another release of a dependency can round a float
differently in the last bit; a near tie between two goals can then go the other way and the
episode part from there. Eval rows and bench results therefore name their host, and every eval
start or resume adds its environment (host, Python, package versions) to the run directory.
"""

from __future__ import annotations

import datetime
import functools
import json
import os
import platform
import re
from importlib import metadata

AVX512 = {"avx512f", "avx512bw", "avx512vl", "avx512dq"}  # what torch's AVX512 kernels need


@functools.lru_cache(maxsize=1)  # the CPU does not change under a process; read the file once
def _cpuinfo() -> dict[str, str]:
    """The first processor's fields of /proc/cpuinfo (empty where there is none)."""
    fields: dict[str, str] = {}
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as cpuinfo:
            for line in cpuinfo:
                if not line.strip():
                    break
                key, _, value = line.partition(":")
                fields[key.strip()] = value.strip()
    except OSError:
        pass
    return fields


def cpu_model() -> str:
    info = _cpuinfo()
    return info.get("model name") or platform.processor() or platform.machine() or "unknown"


def vector_level() -> str:
    """The widest x86 vector unit the kernels can use (avx512 / avx2 / sse), or the machine name
    where /proc/cpuinfo lists no x86 flags (arm64 has one NEON level)."""
    flags = set(_cpuinfo().get("flags", "").split())
    if not flags:
        return platform.machine() or "unknown"
    if AVX512 <= flags:
        return "avx512"
    if {"avx2", "fma"} <= flags:
        return "avx2"
    return "sse"


def host_label() -> str:
    """One short string for an episodes.csv row, e.g. ``AMD EPYC (avx2)``."""
    return f"{cpu_model()} ({vector_level()})"


def host_record() -> dict:
    """The bench results' ``host`` object."""
    import torch

    return {
        "cpu": cpu_model(),
        "vector_level": vector_level(),
        "cpu_count": os.cpu_count() or 0,
        "torch_cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "torch": torch.__version__,
    }


def package_versions(distribution: str = "ncm") -> dict[str, str]:
    """Installed versions of ``distribution`` and its required packages (extras left out)."""
    try:
        requirements = metadata.requires(distribution) or []
        versions = {distribution: metadata.version(distribution)}
    except metadata.PackageNotFoundError:  # run from a source tree that was never installed
        return {}
    for requirement in requirements:
        if "extra ==" in requirement:
            continue
        name = re.match(r"[A-Za-z0-9][A-Za-z0-9._-]*", requirement)
        if name is None:
            continue
        try:
            versions[name.group(0)] = metadata.version(name.group(0))
        except metadata.PackageNotFoundError:
            versions[name.group(0)] = "not installed"
    return versions


def utc_stamp() -> str:
    """Now, as the run files write it: ``2026-12-17T19:07:16Z``."""
    return datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def environment_line(command: str) -> str:
    """One JSON line for a run directory's ``environment.jsonl``: when, which command line, where,
    with which packages."""
    record = {
        "started_utc": utc_stamp(),
        "command": command,
        "host": host_label(),
        "cpu_count": os.cpu_count() or 0,
        "python": platform.python_version(),
        "platform": platform.platform(),
        "packages": package_versions(),
    }
    return json.dumps(record, sort_keys=False)
