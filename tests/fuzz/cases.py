# SPDX-License-Identifier: GPL-3.0-or-later
"""The fuzz classes: ``CLASSES[name](seed)`` builds a seeded input, calls one
public entry and returns the list of problems found in its output (empty =
fine; see :mod:`.checks`).  Exceptions are the harness's business
(:mod:`.runner`): ContactEditError = refused, anything else = a raw
exception; :class:`PartialWrite` = an in-place edit that raised after
changing its patch; :class:`AcceptedBad` = a mesh the validator must refuse
was accepted.  The refused-inputs list (:mod:`.refused`) adds one class per
entry of the list.  The classes live in :mod:`.mesh_cases`,
:mod:`.patch_cases` and :mod:`.other_cases`.
"""
from .base import MODELS, AcceptedBad, PartialWrite, atomic  # noqa: F401
from .mesh_cases import mesh_defect, mesh_from_soup, mesh_fuzzed, mesh_real_hand, mesh_repaired
from .other_cases import band, dict_corrupt, grasp_args, grasp_solve, path, trace_case, transport_case
from .patch_cases import (ae_axis, ae_bend, boundary_ring, boundary_scale, cloud_convert, cloud_ops, cloud_spe,
                          make_convert, make_dict, make_group, make_interpolate, make_pack, make_rotate,
                          make_transfer, make_translate, transfer_extreme, transfer_self)

CLASSES = {
    "mesh.defect": mesh_defect, "mesh.from_soup": mesh_from_soup, "mesh.repaired": mesh_repaired,
    "mesh.fuzzed": mesh_fuzzed, "transfer.extreme": transfer_extreme,
    "transfer.self": transfer_self, "mesh.real_hand": mesh_real_hand,
    "ae.bend": ae_bend, "ae.axis": ae_axis, "boundary.scale": boundary_scale,
    "cloud.spe": cloud_spe, "cloud.convert": cloud_convert, "sample_band": band,
    "shortest_path": path, "transport": transport_case, "trace": trace_case,
    "grasp.solve": grasp_solve, "grasp.args": grasp_args, "cloud.ops": cloud_ops,
    "dict.corrupt": dict_corrupt, "boundary.ring": boundary_ring,
}
for _m in MODELS:
    CLASSES[f"{_m}.pack"] = make_pack(_m)
    CLASSES[f"{_m}.dict"] = make_dict(_m)
    CLASSES[f"{_m}.translate"] = make_translate(_m)
    CLASSES[f"{_m}.interpolate"] = make_interpolate(_m)
    if _m != "boundary":
        CLASSES[f"{_m}.rotate"] = make_rotate(_m)
        CLASSES[f"{_m}.group"] = make_group(_m)
        CLASSES[f"{_m}.transfer"] = make_transfer(_m)
    for _n in MODELS:
        if _n != _m:
            CLASSES[f"convert.{_m}->{_n}"] = make_convert(_m, _n)


def _selftest_crash(seed):
    import os
    import signal
    os.kill(os.getpid(), signal.SIGSEGV)


def _selftest_hang(seed):
    import time
    time.sleep(3600)


def _selftest_raw(seed):
    raise KeyError("selftest")


# the harness's own checks (not fuzz classes): a crash, a hang and a raw
# exception must be attributed to their case and the run must go on
SELFTEST = {"selftest.crash": _selftest_crash, "selftest.hang": _selftest_hang,
            "selftest.raw": _selftest_raw, "selftest.ok": lambda seed: []}
