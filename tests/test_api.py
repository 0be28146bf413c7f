"""The public surface: every name in ``cyberfree.__all__`` resolves; heavy layers load lazily."""

import subprocess
import sys

import cyberfree


def test_every_public_name_resolves():
    for name in cyberfree.__all__:
        assert getattr(cyberfree, name) is not None, name


def test_import_does_not_load_plotting_or_logic_minimisation():
    """Every process imports the package (each CLI command, Dask worker and figure writer):
    plotting, logic minimisation and SciPy's image module load where they are used."""
    code = ("import sys, cyberfree; print(*(m in sys.modules for m in "
            "('matplotlib', 'sympy', 'scipy.ndimage')))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["False", "False", "False"]
