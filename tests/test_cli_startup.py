"""`spermtrack --help` and argument errors must not import the analysis stack (start-up time)."""
import subprocess
import sys


def test_cli_import_loads_neither_pandas_nor_numpy():
    code = ("import sys, spermtrack.cli; "
            "heavy = [m for m in ('pandas', 'numpy', 'scipy', 'sklearn') if m in sys.modules]; "
            "print(','.join(heavy))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "", f"imported at start-up: {out.stdout.strip()}"
