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

REPO = Path(__file__).resolve().parents[2]


def _probe(code: str) -> list[str]:
    """code run in a process of its own (the import order is its own, not this test run's): its printed words."""
    run = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=REPO, capture_output=True, text=True,
                         timeout=600)
    assert run.returncode == 0, run.stderr
    return run.stdout.split()


def test_loading_the_kernels_compiles_the_reread_kernel_for_its_one_signature():
    """Imported before the kernels load, as the node imports it. Not in this process: test/check/test_kernels.py
    loads the kernels when it is collected, before this module imports the re-read kernel."""
    assert _probe("""
        from paci_watchdog.ros import reread_kernel
        from paci_watchdog.check import jit, kernels
        assert jit.pending() and jit.compiled(reread_kernel._reread_kernel) is None
        assert kernels.ready(), f"the compiled kernel is unavailable: {kernels.compile_error}"
        dispatcher = jit.compiled(reread_kernel._reread_kernel)
        assert dispatcher is not None and not jit.pending()
        print(len(dispatcher.signatures))
    """) == ["1"]


def test_a_reread_kernel_imported_after_the_kernels_loaded_is_compiled_then():
    probe = """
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
    """
    assert _probe(probe) == ["1"]
