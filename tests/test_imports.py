"""What ``import facerig`` costs: the heavy libraries load where they are used, not with the package."""

import subprocess
import sys


def test_import_facerig_leaves_matplotlib_and_usd_unloaded():
    code = ("import sys, facerig; print(','.join(m for m in ('matplotlib', 'pxr', 'rigs') if m in sys.modules)); "
            "facerig.plot; print('matplotlib' in sys.modules)")
    loaded, plot_loads = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                                        check=True).stdout.splitlines()
    assert loaded == ""
    assert plot_loads == "True"  # facerig.plot still works, on first use
