"""The MarkerArray re-read kernel (ros/reread_kernel.py) is compiled with the check kernel, whenever it is imported.

The node imports it before it starts the warm-up; a tool may import it after the check kernel loaded. Either
way it must end up compiled for its one signature, and until then `reread_numbers` must leave the message to
the numpy re-read (True) instead of running the kernel's Python source or blocking on a compilation.
"""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from paci_watchdog.check import jit, kernels
from paci_watchdog.ros import reread_kernel

REPO = Path(__file__).resolve().parents[2]


def test_loading_the_kernels_compiles_the_reread_kernel_for_its_one_signature():
    if not kernels.ready():
        pytest.fail(f"the compiled kernel is unavailable: {kernels.compile_error}")
    dispatcher = jit.compiled(reread_kernel._reread_kernel)
    assert dispatcher is not None and not jit.pending()
    assert len(dispatcher.signatures) == 1


def test_a_reread_kernel_imported_after_the_kernels_loaded_is_compiled_then():
    probe = textwrap.dedent("""
        import numpy as np
        from paci_watchdog.check import jit, kernels
        assert kernels.ready(), kernels.compile_error
        from paci_watchdog.ros import reread_kernel
        assert jit.pending() and jit.compiled(reread_kernel._reread_kernel) is None
        empty = np.zeros(0, dtype=np.int64)
        assert reread_kernel.reread_numbers(b"", empty, empty, empty, empty, 0, 0) is True  # numpy answers
        thread = kernels.start_warm_up()
        assert thread is not None
        thread.join(timeout=300)
        assert not jit.pending() and jit.compiled(reread_kernel._reread_kernel) is not None, kernels.compile_error
        print(len(reread_kernel._reread_kernel.signatures))
    """)
    run = subprocess.run([sys.executable, "-c", probe], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stderr
    assert run.stdout.split() == ["1"]
