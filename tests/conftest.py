# SPDX-License-Identifier: GPL-3.0-or-later
"""Load the extension root as a package by path (the core and the solvers import no bpy)."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1] / "scripts"))
from extpath import load_extension  # noqa: E402

load_extension()


# Scheduling hint for ``make test`` only (seconds per group, measured serially on the 2-core
# machine, 2026-12-17): the longest groups start first, so neither worker is left with a long
# group at the end (longest-processing-time-first).  A wrong or missing value costs minutes,
# never a result.
HEAVY = {"blender": 660, "bpy_module/test_sim_track.py": 180, "bpy_module/test_rigify.py": 150,
         "bpy_module/test_retarget_blender.py": 130, "bpy_module/test_retarget_targets.py": 150,
         "bpy_module/test_drafting.py": 80, "bpy_module/test_cli_pipelines.py": 80,
         "bpy_module/test_extension.py": 73, "fuzz/test_fuzz.py": 72, "bpy_module/test_full_body.py": 65,
         "bpy_module/test_posed_tools.py": 65, "bpy_module/test_robot_hold.py": 60,
         "bpy_module/test_cli_check.py": 60, "bpy_module/test_mpc_demos.py": 55,
         "bpy_module/test_sim_ops.py": 46, "unit/test_batch.py": 41, "bpy_module/test_design.py": 40}


def pytest_collection_modifyitems(config, items):
    """For ``pytest -n 2 --dist loadgroup --no-loadscope-reorder`` (make
    test): every test module is one group (its module fixtures are built
    once, in one worker), and the whole real-Blender tier is a single group
    (its Blender processes run one at a time: a window test next to another
    Blender misses its timing under load).  The groups are ordered longest
    first (``HEAVY``), the rest in collection order."""
    import pytest
    root = pathlib.Path(__file__).resolve().parent
    groups = {}
    for item in items:
        mark = item.get_closest_marker("xdist_group")
        if mark:
            groups[item] = mark.args[0] if mark.args else mark.kwargs.get("name", "default")
            continue
        path = pathlib.Path(item.path).resolve()
        group = "blender" if root / "blender" in path.parents else path.relative_to(root).as_posix()
        item.add_marker(pytest.mark.xdist_group(group))
        groups[item] = group
    items.sort(key=lambda it: -HEAVY.get(groups[it], 0))       # stable: collection order within a weight
