# SPDX-License-Identifier: GPL-3.0-or-later
"""Our own fuzz harness (issue: robustness): seeded cases over every public
entry, each run in a subprocess with a timeout (:mod:`.runner`), outputs
checked for silent garbage (:mod:`.checks`), and the written list of inputs
that must be refused (:mod:`.refused`).  CI runs a sample
(tests/fuzz/test_fuzz.py); bench/fuzz.py runs the full harness."""
