# SPDX-License-Identifier: GPL-3.0-or-later
"""JUnit XML for CI systems (GitHub Actions, GitLab, Jenkins): one
``<testsuite>`` per .blend file, one ``<testcase>`` per contact set, with a
``<failure>`` for a regression, an ``<error>`` when the set could not be
solved and ``<skipped>`` when it has no stored reference.  No bpy; the
common Ant/Jenkins dialect (``testsuites`` root with totals, times in
seconds)."""
import pathlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field


@dataclass
class Case:
    """One test case: ``failure`` / ``error`` / ``skipped`` hold a one-line
    message (at most one of them set; none = passed), ``details`` the
    longer text inside that element, ``output`` goes to ``<system-out>``;
    ``time`` in seconds."""
    name: str
    classname: str
    time: float = 0.0
    failure: str = None
    error: str = None
    skipped: str = None
    details: str = ""
    output: str = ""


@dataclass
class Suite:
    name: str
    cases: list = field(default_factory=list)
    properties: dict = field(default_factory=dict)

    def count(self, what):
        return sum(getattr(c, what) is not None for c in self.cases)

    @property
    def time(self):
        return sum(c.time for c in self.cases)


def _totals(el, suites):
    el.set("tests", str(sum(len(s.cases) for s in suites)))
    for what in ("failure", "error", "skipped"):
        el.set(f"{what}s" if what != "skipped" else what, str(sum(s.count(what) for s in suites)))
    el.set("time", f"{sum(s.time for s in suites):.3f}")


def to_xml(suites, name="contact_edit check"):
    """An ``ElementTree`` of ``suites`` (list of :class:`Suite`)."""
    root = ET.Element("testsuites", name=name)
    _totals(root, suites)
    for s in suites:
        el = ET.SubElement(root, "testsuite", name=s.name)
        _totals(el, [s])
        if s.properties:
            props = ET.SubElement(el, "properties")
            for k, v in s.properties.items():
                ET.SubElement(props, "property", name=str(k), value=str(v))
        for c in s.cases:
            tc = ET.SubElement(el, "testcase", name=c.name, classname=c.classname, time=f"{c.time:.3f}")
            for what, kind in (("failure", "regression"), ("error", "error"), ("skipped", None)):
                msg = getattr(c, what)
                if msg is not None:
                    sub = ET.SubElement(tc, what, message=msg)
                    if kind:
                        sub.set("type", kind)
                    if c.details:
                        sub.text = c.details
            if c.output:
                ET.SubElement(tc, "system-out").text = c.output
    return ET.ElementTree(root)


def write(suites, path):
    """Write ``suites`` as JUnit XML to ``path`` (folders created); returns the path."""
    p = pathlib.Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tree = to_xml(suites)
    ET.indent(tree)
    tree.write(p, encoding="utf-8", xml_declaration=True)
    return str(p)
