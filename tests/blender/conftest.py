# SPDX-License-Identifier: GPL-3.0-or-later
"""The real-Blender tier's one session fixture: the extension zip, built once
per test session (a fixture imported into several test modules would be a
separate fixture per module, and the zip built again for each)."""
import subprocess
import sys

import pytest

from blenders import ROOT, present


@pytest.fixture(scope="session")
def chroot_zip(tmp_path_factory):
    """One linux zip with wheels for the Pythons of the Blenders present."""
    if not present:
        pytest.skip("no real Blender: set BLENDER=/path/to/blender (see tests/blender/blenders.py)")
    out = tmp_path_factory.mktemp("dist_blender")
    pys = sorted({b.python for b in present.values()})
    subprocess.run([sys.executable, str(ROOT / "scripts" / "build_extension.py"), "--pythons", *pys,
                    "--platforms", "linux-x64", "--out", str(out)], check=True)
    return next(out.glob("contact_edit-*-linux_x64.zip"))
