"""Pieces of modelDescription.xml written from the variable table (fmu_src/variables.py), once:
the unit definitions and the enumeration types, for the native FMUs (FMI 2.0 and 3.0,
native/build.py).
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

from .variables import ENUMERATIONS, UNIT_FACTOR, UNITS

SI_BASE = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def fmt(v) -> str:
    """A number as the XML writes it: repr of a float (round-trips), str of anything else."""
    return repr(float(v)) if isinstance(v, float) else str(v)


def unit_definitions(variables) -> ET.Element:
    """<UnitDefinitions> of the units the variables use (the same element in FMI 2.0 and 3.0)."""
    ud = ET.Element("UnitDefinitions")
    for u in sorted({v.unit for v in variables if v.unit}):
        base, display = UNITS[u]
        e = ET.SubElement(ud, "Unit", name=u)
        attrs = {k: str(base[k]) for k in SI_BASE if k in base}
        if u in UNIT_FACTOR:
            attrs["factor"] = repr(UNIT_FACTOR[u])
        ET.SubElement(e, "BaseUnit", attrs)
        for dname, factor in display.items():
            ET.SubElement(e, "DisplayUnit", name=dname, factor=repr(factor))
    return ud


def type_definitions(variables, fmi_version: int) -> ET.Element | None:
    """<TypeDefinitions> of the enumeration types the variables declare (None if there are none):
    FMI 2.0 ``SimpleType/Enumeration/Item``, FMI 3.0 ``EnumerationType/Item``."""
    types = list(dict.fromkeys(v.declared_type for v in variables if v.declared_type))
    if not types:
        return None
    td = ET.Element("TypeDefinitions")
    for t in types:
        if fmi_version == 2:
            items = ET.SubElement(ET.SubElement(td, "SimpleType", name=t), "Enumeration")
        else:
            items = ET.SubElement(td, "EnumerationType", name=t)
        for value, name, desc in ENUMERATIONS[t]:
            ET.SubElement(items, "Item", name=name, value=str(value), description=desc)
    return td
