import subprocess
import sys

import pytest
import warp as wp
import zfwarp.config.device  # noqa: F401  (Warp's options, then Warp started without the no-CUDA-driver line)

DEVICES = ["cpu"] + (["cuda"] if wp.is_cuda_available() else [])


@pytest.fixture(params=DEVICES)
def device(request):
    return request.param


@pytest.fixture
def run_module():
    """Run ``python -m <args>`` in a subprocess; returns the CompletedProcess (text)."""
    def run(*args, cwd=None):
        return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True, cwd=cwd, timeout=600)
    return run
