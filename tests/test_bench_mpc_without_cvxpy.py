"""``python benchmarks/bench_mpc.py`` works without cvxpy (an optional extra): it leaves that column out and
says so. Run for a few ticks with cvxpy made unimportable; nothing about its timings is asserted."""

import subprocess
import sys
from pathlib import Path

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_mpc.py"
WITHOUT_CVXPY = (  # an interpreter in which `import cvxpy` fails, installed or not
    "import os, runpy, sys; sys.modules['cvxpy'] = None; sys.argv = sys.argv[1:]; "
    "sys.path.insert(0, os.path.dirname(sys.argv[0])); runpy.run_path(sys.argv[0], run_name='__main__')"
)


def test_bench_mpc_leaves_out_the_cvxpy_column_with_a_note():
    argv = [sys.executable, "-c", WITHOUT_CVXPY, str(SCRIPT), "--ticks", "2", "--warmup", "0", "--skip-drake"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    lines = done.stdout.splitlines()
    note = '# cvxpy is not installed: its column is left out (pip install -e ".[bench]" adds it)'
    assert note in lines
    # the machine lines (header and footer) name the installed versions, cvxpy's among them
    table = [line for line in lines if line != note and not line.startswith("machine:")]
    assert not any("cvxpy" in line for line in table)  # no cvxpy row, column or target
    assert any("GripMPC" in line for line in table)  # the rest still runs
